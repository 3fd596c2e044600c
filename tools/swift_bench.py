"""The Swift reference model next to runtime_ref, in the same run, on the same fixture frames.

``python tools/swift_bench.py FIXTURES_DIR [--steps N]`` (a maintainer's script: it builds the checkout's Swift
package; ``smartposer fixtures FIXTURES_DIR`` writes the fixtures) builds the release benchmark (``swift build -c
release``), times runtime_ref's streaming step on ``stream.json``'s frames, then runs the ``SmartPoserBench``
executable on the same fixtures and prints both p50/p99 and their ratio. A benchmark: it prints figures and never
fails for speed.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python tools/swift_bench.py", description=__doc__.splitlines()[0])
    p.add_argument("fixtures", type=Path)
    p.add_argument("--steps", type=int, default=2000)
    args = p.parse_args(argv)
    if not (args.fixtures / "stream.json").is_file():
        print(
            f"error: {args.fixtures / 'stream.json'}: not found; run smartposer fixtures {args.fixtures}",
            file=sys.stderr,
        )
        return 3
    from smartposer.export.checkpoint import load_runtime
    from smartposer.runtime_ref import StreamingPoser, layout
    from smartposer.validation.timing import time_calls

    build = subprocess.run(
        ["swift", "build", "-c", "release", "--product", "SmartPoserBench"], cwd=REPO, capture_output=True, text=True
    )
    if build.returncode != 0:
        print(f"error: swift build failed: {build.stderr.strip().splitlines()[-1:]}", file=sys.stderr)
        return 4
    frames = np.array(json.loads((args.fixtures / "stream.json").read_text())["frames"])
    runtime = load_runtime()
    stream = StreamingPoser(runtime, layout.REPORT_ARM_SPAN_M)
    seq = [frames[k % len(frames)] for k in range(args.steps + 200)]
    lat = time_calls("runtime_ref", stream.push, seq, warmup=200)
    print(f"runtime_ref streaming step: p50 {lat.p50:.3f} ms, p99 {lat.p99:.3f} ms over {lat.samples_ms.size} steps")
    res = subprocess.run(
        [str(REPO / ".build" / "release" / "SmartPoserBench"), str(args.fixtures), str(args.steps)],
        capture_output=True,
        text=True,
    )
    print(res.stdout.strip() or res.stderr.strip())
    try:
        swift_p50 = float(res.stdout.split("p50 ")[1].split(" ms")[0])
        print(f"Swift / runtime_ref p50 time ratio: {swift_p50 / lat.p50:.2f} (below 1 means Swift is faster)")
    except (IndexError, ValueError):
        pass
    return res.returncode


if __name__ == "__main__":
    raise SystemExit(main())
