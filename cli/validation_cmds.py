"""``smartposer validate`` and ``bench``: parse, call ``smartposer.validation``, print."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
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
    p.add_argument(
        "dir", type=Path, nargs="?", default=None, help="an export folder (the output of `smartposer export`)"
    )
    p.add_argument("--json", action="store_true", help="print one machine-readable summary on stdout")
    study = p.add_argument_group(
        "precision (--precision)",
        "instead of an export folder: convert a checkpoint to every Core ML variant at fp32 and mixed and print "
        "each one's error against runtime_ref (mm at a 1.7 m span) beside export's bounds and its weight size",
    )
    study.add_argument("--precision", action="store_true", help="measure the Core ML precisions of a checkpoint")
    study.add_argument("--checkpoint", type=Path, default=None, help="with --precision (default: the shipped one)")
    study.add_argument(
        "--choices", action="store_true", help="with --precision: also each fp16 choice alone (one op group fp16)"
    )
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
    soak = p.add_argument_group(
        "soak (--soak)",
        "a day of frames through the streaming path: memory growth and drift from a fresh window's pose; DIR "
        "(optional) is then the export whose runtime runs; the timing options above do not apply",
    )
    soak.add_argument("--soak", action="store_true", help="run the soak instead of the latency benchmark")
    soak.add_argument("--frames", type=int, default=None, help="frames to push (default 2,160,000: a day at 25 Hz)")
    soak.add_argument("--sample-every", type=int, default=None, help="compare every Nth step (default 10,000)")
    soak.add_argument("--max-growth-mib", type=float, default=None, help="fail above this RSS growth (default 20)")
    soak.add_argument(
        "--backend",
        choices=["numpy", "onnxruntime"],
        default=None,
        help="with DIR: runtime_ref's numpy reference (default) or its onnxruntime backend",
    )
    p.set_defaults(func=run_bench_cmd)


def run_validate_cmd(args) -> int:
    from smartposer.export.parity import format_comparisons
    from smartposer.runtime_ref.errors import UsageError
    from smartposer.validation.validate import run_validate, summary_table

    if args.precision:
        return run_precision_cmd(args)
    if args.checkpoint is not None or args.choices:
        raise UsageError(f"{'--checkpoint' if args.checkpoint is not None else '--choices'} goes with --precision")
    if args.dir is None:
        raise UsageError("validate: give an export folder (DIR), or --precision to measure a checkpoint's Core ML")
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


#: bench's timing options and their defaults: refused with --soak when changed (the soak does not use them)
BENCH_TIMING = {"steps": 2000, "warmup": 200, "out": None, "recording_frames": 1500, "throughput_seconds": 1.5}
OUTPUTS = ("joints", "distance")
SOAK_OPTIONS = ("frames", "sample_every", "max_growth_mib", "backend")


def run_bench_cmd(args) -> int:
    from smartposer.runtime_ref.errors import UsageError
    from smartposer.validation.bench import run

    if args.soak:
        return run_soak_cmd(args)
    given = [name for name in SOAK_OPTIONS if getattr(args, name) is not None]
    if given:
        raise UsageError(f"--{given[0].replace('_', '-')} is a --soak option; add --soak")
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


def run_soak_cmd(args) -> int:
    import math

    from smartposer.runtime_ref import layout
    from smartposer.runtime_ref.errors import UsageError
    from smartposer.validation.soak import DAY_FRAMES, run_soak

    changed = [name for name, default in BENCH_TIMING.items() if getattr(args, name) != default]
    if changed:
        raise UsageError(f"--{changed[0].replace('_', '-')}: a latency benchmark option; --soak does not use it")
    frames = DAY_FRAMES if args.frames is None else args.frames
    sample_every = 10_000 if args.sample_every is None else args.sample_every
    max_growth = 20.0 if args.max_growth_mib is None else args.max_growth_mib
    if not (math.isfinite(max_growth) and max_growth >= 0):
        raise UsageError(f"--max-growth-mib {args.max_growth_mib}: a finite number of MiB, 0 or more")
    backend = args.backend or "numpy"
    if not args.json:
        say(
            f"soak: {frames:,} frames ({frames / layout.RATE_HZ / 3600:.2f} h at 25 Hz) on the {backend} backend, "
            f"checking every {sample_every:,}"
        )
    r = run_soak(frames, sample_every, args.checkpoint, args.dir, backend, log=(lambda s: None) if args.json else say)
    if args.json:
        say(json.dumps(dataclasses.asdict(r) | {"growth_mib": r.growth_mib, "max_growth_mib": max_growth}))
    else:
        say(
            f"wall {r.seconds:.0f} s ({r.seconds / r.frames * 1e3:.3f} ms/frame, "
            f"{r.frames / r.seconds / layout.RATE_HZ:.1f}x real time); "
            f"RSS {r.rss_start_mib:.1f} -> {r.rss_end_mib:.1f} MiB ({r.growth_mib:+.1f}); "
            f"{r.checked} sampled steps, {r.mismatches} differ from a fresh window prediction"
        )
    if r.failed(max_growth):
        print(
            f"soak failed: {r.mismatches} of {r.checked} sampled poses differ from a fresh window prediction; "
            f"RSS grew {r.growth_mib:+.1f} MiB (allowed {max_growth:g})",
            file=sys.stderr,
        )
        return EXIT_PARITY
    return EXIT_OK


def run_precision_cmd(args) -> int:
    from smartposer.runtime_ref.errors import UsageError
    from smartposer.validation.precision import precision_rows

    if args.dir is not None:
        raise UsageError(f"{args.dir}: --precision converts a checkpoint (--checkpoint), not an export folder")
    rows = precision_rows(args.checkpoint, args.choices)
    if args.json:
        say(json.dumps([dataclasses.asdict(r) for r in rows]))
        return EXIT_OK
    say("Core ML program interpreter vs runtime_ref; mm at a 1.7 m span; bounds (max/p99) from export/config.py")
    say(
        f"{'artifact':<38} {'precision':<17} {'lstm dtype':<15} {'KiB':>6} {'joints max':>10} {'p99':>6} {'bound':>11} "
        f"{'dist max':>8} {'p99':>6} {'bound':>11}"
    )
    for r in rows:
        bounds = {out: "" if r.bounds_mm is None else "{:.3f}/{:.3f}".format(*r.bounds_mm[out]) for out in OUTPUTS}
        say(
            f"{r.artifact:<38} {r.precision:<17} {r.lstm_dtype:<15} {r.weights_kib:6.1f} "
            f"{r.joints_max_mm:10.3f} {r.joints_p99_mm:6.3f} {bounds['joints']:>11} "
            f"{r.distance_max_mm:8.3f} {r.distance_p99_mm:6.3f} {bounds['distance']:>11}",
            flush=True,
        )
    return EXIT_OK
