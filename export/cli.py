"""The ``smartposer`` command (also ``python -m export`` for the export subcommand).

Exit codes (also in the README):

====  ===========================================================================
0     success
1     a parity check failed (nothing written), or ``verify`` found a problem
2     usage: unknown option, target or precision; output folder exists / is a file / not writable
3     bad input: checkpoint, bundle, recording or manifest missing, corrupt or unsafe
4     a converter failed (coremltools, torch.onnx, onnxruntime's .ort tool)
5     a dependency is missing (e.g. coremltools not installed)
====  ===========================================================================

Errors print one line saying what and how to fix it; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from pathlib import Path
from typing import Callable

EXIT_OK, EXIT_PARITY, EXIT_USAGE, EXIT_INPUT, EXIT_CONVERSION, EXIT_DEPENDENCY = 0, 1, 2, 3, 4, 5


def _add_export(sub) -> None:
    p = sub.add_parser("export", help="checkpoint -> Core ML, ONNX, .ort artifacts with parity checks and a manifest")
    p.add_argument("--checkpoint", type=Path, default=None, help="checkpoint (default: the shipped one)")
    p.add_argument("--out", type=Path, default=Path("artifacts"), help="output folder (default: ./artifacts)")
    p.add_argument("--targets", default="coreml,onnx,ort", help="comma-separated: coreml,onnx,ort (default: all)")
    p.add_argument("--precision", default="mixed", help="Core ML precision: mixed (default), fp16 or fp32")
    p.add_argument("--force", action="store_true", help="replace an existing output folder (only once all checks pass)")
    p.add_argument("--trust-checkpoint-code", action="store_true",
                   help="allow a checkpoint that needs full unpickling; this RUNS CODE from the file")
    p.set_defaults(func=_cmd_export)


def _cmd_export(args) -> int:
    from .pipeline import parse_targets, run_export

    result = run_export(
        out=args.out, checkpoint=args.checkpoint, targets=parse_targets(args.targets), precision=args.precision,
        force=args.force, trust_code=args.trust_checkpoint_code,
    )
    print()
    print(f"{'artifact':<40} {'size KiB':>9} {'max err mm':>11} {'PSNR dB':>8}  result")
    for r in result.artifacts:
        joints = [c for c in r.comparisons if c.output == "joints"]
        worst = max(joints, key=lambda c: c.max_mm)
        psnr = min(c.psnr_db for c in joints)
        print(f"{r.spec.filename:<40} {r.size_bytes / 1024:9.1f} {worst.max_mm:11.5f} {psnr:8.1f}  {'pass' if r.passed else 'FAIL'}")
    print(f"(max joint error vs runtime_ref in mm on a 1.7 m arm span, over every backend and input; "
          f"Core ML checked by: {result.coreml_checked_by})")
    print(f"wrote {result.out} in {result.seconds:.1f} s")
    return EXIT_OK


def _add_bundle(sub) -> None:
    p = sub.add_parser("bundle", help="checkpoint -> .npz weights bundle for runtime_ref (no torch needed to load it)")
    p.add_argument("checkpoint", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--trust-checkpoint-code", action="store_true", help="allow full unpickling; this RUNS CODE from the file")
    p.set_defaults(func=_cmd_bundle)


def _cmd_bundle(args) -> int:
    from .checkpoint import write_bundle

    path = write_bundle(args.checkpoint, args.out, trust_code=args.trust_checkpoint_code)
    print(f"wrote {path}")
    return EXIT_OK


def _add_verify(sub) -> None:
    p = sub.add_parser("verify", help="check an export folder's files against its manifest (sizes, sha256)")
    p.add_argument("dir", type=Path)
    p.set_defaults(func=_cmd_verify)


def _cmd_verify(args) -> int:
    from runtime_ref.manifest import read_manifest, verify

    problems = verify(args.dir)
    n = len(read_manifest(args.dir)["artifacts"]) + 1
    for p in problems:
        print(f"FAIL {p}")
    if problems:
        print(f"{args.dir}: {len(problems)} problem(s) in {n} files; re-run `smartposer export --force` to rebuild")
        return EXIT_PARITY
    print(f"{args.dir}: all {n} files match the manifest")
    return EXIT_OK


def _add_bench(sub) -> None:
    p = sub.add_parser("bench", help="latency benchmark (prints figures; never fails for a slow machine)")
    p.add_argument("dir", type=Path, nargs="?", default=None, help="an export folder (default: only runtime_ref and torch)")
    p.add_argument("--checkpoint", type=Path, default=None)
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--warmup", type=int, default=200)
    p.set_defaults(func=_cmd_bench)


def _cmd_bench(args) -> int:
    from validation.bench import main as bench_main

    argv = ["--steps", str(args.steps), "--warmup", str(args.warmup)]
    if args.checkpoint:
        argv += ["--checkpoint", str(args.checkpoint)]
    if args.dir:
        argv += ["--dir", str(args.dir)]
    return bench_main(argv)


COMMANDS: list[Callable] = [_add_export, _add_bundle, _add_verify, _add_bench]


def build_parser(prog: str = "smartposer") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description="SmartPoser Deploy: export, validate and benchmark SmartPoser models")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in COMMANDS:
        add(sub)
    return parser


def _exit_code(exc: BaseException) -> int:
    from runtime_ref.errors import SmartPoserError

    from .onnx_export import ConversionError
    from .pipeline import ExportUsageError, ParityError

    if isinstance(exc, ParityError):
        return EXIT_PARITY
    if isinstance(exc, (ExportUsageError, FileExistsError, PermissionError)):
        return EXIT_USAGE
    if isinstance(exc, ConversionError):
        return EXIT_CONVERSION
    if isinstance(exc, ModuleNotFoundError):
        return EXIT_DEPENDENCY
    if isinstance(exc, (SmartPoserError, FileNotFoundError, IsADirectoryError, NotADirectoryError)):
        return EXIT_INPUT
    return -1


def main(argv: list[str] | None = None, prog: str = "smartposer") -> int:
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("interrupted; nothing was written", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the one place that turns errors into a line and an exit code
        code = _exit_code(exc)
        if args.debug or code < 0:
            traceback.print_exc()
        if code < 0:
            print(f"error: unexpected {type(exc).__name__}: {exc} (a bug: please report it with --debug output)", file=sys.stderr)
            return 70
        hint = ""
        if isinstance(exc, ModuleNotFoundError):
            hint = f"; install it: python3 -m pip install -c constraints.txt {exc.name}"
        print(f"error: {exc}{hint}", file=sys.stderr)
        return code


if __name__ == "__main__":
    raise SystemExit(main())
