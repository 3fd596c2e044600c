"""A day at 25 Hz through runtime_ref's streaming path (a benchmark script, not a test).

``python -m smartposer.validation.soak [--frames 2160000]`` pushes frames from a repeating simulated recording (so
the stream looks like motion) and reports resident memory at the start and the end, the wall time, and
whether the pose at every sampled step is identical to a fresh prediction of the same 125-frame window
(no state drift). Exits non-zero on a mismatch or on memory growth beyond ``--max-growth-mib``.
"""

from __future__ import annotations

import argparse
import logging
import resource
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from smartposer.runtime_ref import SmartPoserRuntime, StreamingPoser, layout

logger = logging.getLogger(__name__)


def rss_mib() -> float:
    """Current resident set size (Linux /proc; elsewhere the peak from getrusage)."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
        return pages * resource.getpagesize() / 2**20
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def soak(
    runtime: SmartPoserRuntime, frames: np.ndarray, n: int, sample_every: int, log: Callable[[str], None] = logger.info
) -> dict:
    stream = StreamingPoser(runtime, layout.REPORT_ARM_SPAN_M)
    W = layout.WINDOW
    mismatches, checked = 0, 0
    start_rss = rss_mib()
    t0 = time.perf_counter()
    T = len(frames)
    for k in range(n):
        out = stream.push(frames[k % T], timestamp=k / layout.RATE_HZ)
        if k >= W - 1 and k % sample_every == 0:
            idx = np.arange(k - W + 1, k + 1) % T
            j, d = runtime.predict_at_output(frames[idx][None])  # fresh prediction, same window
            checked += 1
            if not (np.array_equal(out.joints_span, j[0]) and out.frame_index == k - layout.OUTPUT_LAG):
                mismatches += 1
        if k and k % (n // 10 or 1) == 0:
            log(f"  {k:>9,} frames, {time.perf_counter() - t0:7.1f} s, RSS {rss_mib():.1f} MiB")
    return {
        "frames": n,
        "seconds": time.perf_counter() - t0,
        "rss_start_mib": start_rss,
        "rss_end_mib": rss_mib(),
        "checked": checked,
        "mismatches": mismatches,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m smartposer.validation.soak", description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=int(24 * 3600 * layout.RATE_HZ))
    p.add_argument("--sample-every", type=int, default=10_000)
    p.add_argument("--max-growth-mib", type=float, default=20.0)
    p.add_argument(
        "--checkpoint", type=Path, default=None, help="checkpoint for the numpy runtime (default: the shipped one)"
    )
    p.add_argument(
        "--export",
        type=Path,
        default=None,
        help="an export folder: run its runtime (verified) instead of a checkpoint's",
    )
    p.add_argument(
        "--backend",
        choices=["numpy", "onnxruntime"],
        default="numpy",
        help="with --export: runtime_ref's numpy reference or its onnxruntime backend (about 10x faster steps)",
    )
    args = p.parse_args(argv)
    from smartposer.export.checkpoint import load_runtime
    from smartposer.runtime_ref.recording_pipeline import process_recording
    from smartposer.training.simulator.procedural import simulate_session

    if args.backend != "numpy" and args.export is None:
        p.error("--backend onnxruntime needs --export DIR")
    runtime = (
        SmartPoserRuntime.from_export(args.export, backend=args.backend)
        if args.export
        else load_runtime(args.checkpoint)
    )
    frames = process_recording(simulate_session(5000, 120.0)).features
    print(
        f"soak: {args.frames:,} frames ({args.frames / layout.RATE_HZ / 3600:.2f} h at 25 Hz) on the {args.backend} "
        f"backend, "
        f"checking every {args.sample_every:,}"
    )
    r = soak(runtime, frames, args.frames, args.sample_every)
    growth = r["rss_end_mib"] - r["rss_start_mib"]
    print(
        f"wall {r['seconds']:.0f} s ({r['seconds'] / r['frames'] * 1e3:.3f} ms/frame, "
        f"{r['frames'] / r['seconds'] / layout.RATE_HZ:.1f}x real time); "
        f"RSS {r['rss_start_mib']:.1f} -> {r['rss_end_mib']:.1f} MiB ({growth:+.1f}); "
        f"{r['checked']} sampled steps, {r['mismatches']} differ from a fresh window prediction"
    )
    return 1 if r["mismatches"] or growth > args.max_growth_mib else 0


if __name__ == "__main__":
    raise SystemExit(main())
