"""``smartposer validate`` and ``bench``: parse, call ``smartposer.validation``, print."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from smartposer.runtime_ref.errors import EXIT_OK, EXIT_PARITY

from .output import say

#: bench's largest offline run (an hour at 25 Hz, ~18 MB of features) and timed-step count
MAX_RECORDING_FRAMES = 90_000
MAX_STEPS = 1_000_000


def register(sub, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "validate",
        parents=[common],
        help="every artifact of an export vs runtime_ref on every backend; writes parity.json",
        description="Check an export folder: hashes first, then every artifact on every backend that can "
        "run it, against runtime_ref; parity.json and parity.md go beside the artifacts.",
    )
    p.add_argument("dir", type=Path, help="an export folder (the output of `smartposer export`)")
    p.add_argument("--json", action="store_true", help="print one machine-readable summary on stdout")
    p.set_defaults(func=run_validate_cmd)

    p = sub.add_parser(
        "bench",
        parents=[common],
        help="latency benchmark per backend vs the 40 ms budget (prints figures; never fails for a slow machine)",
    )
    p.add_argument(
        "dir",
        type=Path,
        nargs="?",
        default=None,
        help="an export folder whose ONNX / .ort artifacts to time (default: only runtime_ref and torch)",
    )
    p.add_argument(
        "--checkpoint", type=Path, default=None, help="checkpoint for runtime_ref and torch (default: the shipped one)"
    )
    p.add_argument("--steps", type=int, default=2000, help="timed streaming steps per backend (default 2000)")
    p.add_argument("--warmup", type=int, default=200, help="untimed steps before timing starts (default 200)")
    p.add_argument(
        "--out", type=Path, default=None, help="folder for bench.json and bench.png (default: ./smartposer-bench)"
    )
    p.add_argument(
        "--recording-frames",
        type=int,
        default=1500,
        help="frames of the offline predict_recording run per backend, pruned vs full network (default 1500; 0 skips)",
    )
    p.add_argument(
        "--throughput-seconds",
        type=float,
        default=1.5,
        help="seconds each window-throughput figure is measured over (default 1.5)",
    )
    p.add_argument("--json", action="store_true", help="print the bench.json report on stdout instead of the tables")
    p.set_defaults(func=run_bench_cmd)


def run_validate_cmd(args) -> int:
    from smartposer.export.parity import format_comparisons
    from smartposer.validation.validate import run_validate, summary_table

    rows, out = run_validate(args.dir, log=(lambda s: None) if args.json else say)
    failed = [r for r in rows if not r.passed]
    if args.json:
        say(
            json.dumps(
                {
                    "dir": str(args.dir),
                    "comparisons": len(rows),
                    "failed": len(failed),
                    "report": str(out),
                    "failures": [r.to_dict() for r in failed],
                }
            )
        )
        return EXIT_PARITY if failed else EXIT_OK
    say(summary_table(rows))
    say(f"{len(rows)} comparisons, {len(failed)} failed; report: {out} and {out.with_suffix('.md')}")
    if failed:
        say(format_comparisons(failed))
        return EXIT_PARITY
    return EXIT_OK


def run_bench_cmd(args) -> int:
    from smartposer.runtime_ref.errors import UsageError
    from smartposer.validation.bench import run

    if args.steps < 1 or args.warmup < 0:
        raise UsageError(f"--steps {args.steps} --warmup {args.warmup}: need steps >= 1 and warmup >= 0")
    if not 0 < args.throughput_seconds <= 600:
        raise UsageError(f"--throughput-seconds {args.throughput_seconds}: between 0 and 600 s")
    if args.recording_frames != 0 and not 10 <= args.recording_frames <= MAX_RECORDING_FRAMES:
        raise UsageError(
            f"--recording-frames {args.recording_frames}: 0 (skip) or 10 to {MAX_RECORDING_FRAMES:,} frames"
        )
    if args.steps > MAX_STEPS or args.warmup > MAX_STEPS:
        raise UsageError(f"--steps {args.steps} --warmup {args.warmup}: at most {MAX_STEPS:,} each")
    if args.json:
        report = run(
            args.dir,
            args.checkpoint,
            args.steps,
            args.warmup,
            args.out,
            args.recording_frames,
            args.throughput_seconds,
            log=lambda s: None,
        )
        say(json.dumps(report))
        return EXIT_OK
    run(args.dir, args.checkpoint, args.steps, args.warmup, args.out, args.recording_frames, args.throughput_seconds)
    return EXIT_OK
