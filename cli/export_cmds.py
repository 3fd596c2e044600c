"""``smartposer export``, ``bundle`` and ``verify``: parse, call ``smartposer.export``, print."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from smartposer.runtime_ref.errors import EXIT_OK, EXIT_PARITY
from smartposer.runtime_ref.layout import REPORT_ARM_SPAN_M

from .output import printable, say

TRUST_HELP = "allow a checkpoint that needs full unpickling; this RUNS CODE from the file"


def register(sub, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "export",
        parents=[common],
        help="checkpoint -> Core ML, ONNX, .ort artifacts, parity-checked, with a manifest",
        description="Convert a checkpoint to every artifact, check each against runtime_ref, and write "
        "the folder only once all pass.",
    )
    p.add_argument("--checkpoint", type=Path, default=None, help="checkpoint (default: the shipped one)")
    p.add_argument("--out", type=Path, default=Path("artifacts"), help="output folder (default: ./artifacts)")
    p.add_argument("--targets", default="coreml,onnx,ort", help="comma-separated: coreml,onnx,ort (default: all)")
    p.add_argument(
        "--precision",
        default="mixed",
        help="Core ML precision: mixed (default) or fp32; on this model both make fp32 programs (docs/export.md)",
    )
    p.add_argument("--force", action="store_true", help="replace an existing output folder (only once all checks pass)")
    p.add_argument("--trust-checkpoint-code", action="store_true", help=TRUST_HELP)
    p.add_argument(
        "--json", action="store_true", help="print one machine-readable summary on stdout instead of the tables"
    )
    p.add_argument(
        "--author", default=None, help="author written into every artifact's metadata (default: SmartPoser Deploy)"
    )
    p.add_argument("--license", default=None, help="license written into every artifact's metadata (default: MIT)")
    p.add_argument(
        "--model-version", default=None, help="your model's version, MAJOR[.MINOR[.PATCH]] (default: the toolkit's)"
    )
    p.set_defaults(func=run_export_cmd)

    p = sub.add_parser(
        "bundle",
        parents=[common],
        help="checkpoint -> .npz weights bundle for runtime_ref (no torch needed to load it)",
    )
    p.add_argument("checkpoint", type=Path, help="the checkpoint to read")
    p.add_argument("out", type=Path, help="the .npz bundle to write")
    p.add_argument("--trust-checkpoint-code", action="store_true", help=TRUST_HELP)
    p.add_argument("--force", action="store_true", help="replace an existing weights bundle at OUT (nothing else)")
    p.set_defaults(func=run_bundle_cmd)

    p = sub.add_parser(
        "verify", parents=[common], help="check an export folder's files against its manifest (sizes, sha256)"
    )
    p.add_argument("dir", type=Path, help="an export folder (the output of `smartposer export`)")
    p.add_argument("--json", action="store_true", help="print one machine-readable summary on stdout")
    p.set_defaults(func=run_verify_cmd)


def run_export_cmd(args) -> int:
    from smartposer.export.config import DEFAULT_IDENTITY, ArtifactIdentity
    from smartposer.export.pipeline import parse_targets, run_export

    identity = ArtifactIdentity(
        author=args.author or DEFAULT_IDENTITY.author,
        license=args.license or DEFAULT_IDENTITY.license,
        model_version=args.model_version or DEFAULT_IDENTITY.model_version,
    )

    result = run_export(
        out=args.out,
        checkpoint=args.checkpoint,
        targets=parse_targets(args.targets),
        precision=args.precision,
        force=args.force,
        trust_code=args.trust_checkpoint_code,
        log=(lambda s: None) if args.json else print,
        identity=identity,
    )
    if args.json:
        arts = []
        for r in result.artifacts:
            joints = [c for c in r.comparisons if c.output == "joints"]
            arts.append(
                {
                    "file": r.spec.filename,
                    "size_bytes": r.size_bytes,
                    "passed": r.passed,
                    "max_joint_error_mm": max(c.max_mm for c in joints),
                    "min_psnr_db": min(c.psnr_db for c in joints),
                }
            )
        say(
            json.dumps(
                {
                    "out": str(result.out),
                    "seconds": round(result.seconds, 1),
                    "coreml_checked_by": result.coreml_checked_by,
                    "artifacts": arts,
                }
            )
        )
        return EXIT_OK
    say()
    say(f"{'artifact':<40} {'size KiB':>9} {'max err mm':>11} {'PSNR dB':>8}  result")
    for r in result.artifacts:
        joints = [c for c in r.comparisons if c.output == "joints"]
        worst = max(joints, key=lambda c: c.max_mm)
        psnr = min(c.psnr_db for c in joints)
        say(
            f"{r.spec.filename:<40} {r.size_bytes / 1024:9.1f} {worst.max_mm:11.5f} {psnr:8.1f}  "
            f"{'pass' if r.passed else 'FAIL'}"
        )
    say(
        f"(max joint error vs runtime_ref in mm on a {REPORT_ARM_SPAN_M} m arm span, over every backend and input; "
        f"Core ML checked by: {result.coreml_checked_by})"
    )
    say(f"wrote {result.out} in {result.seconds:.1f} s")
    return EXIT_OK


def run_bundle_cmd(args) -> int:
    from smartposer.export.checkpoint import write_bundle

    say(f"wrote {write_bundle(args.checkpoint, args.out, trust_code=args.trust_checkpoint_code, force=args.force)}")
    return EXIT_OK


def run_verify_cmd(args) -> int:
    from smartposer.runtime_ref.manifest import Manifest, rebuild_advice, verify

    manifest = Manifest.read(args.dir)
    problems = verify(args.dir, manifest)
    n = len(manifest.entries)
    if args.json:
        say(
            json.dumps(
                {
                    "dir": str(args.dir),
                    "files": n,
                    "ok": not problems,
                    "problems": [{"file": p.file, "problem": p.problem} for p in problems],
                }
            )
        )
        return EXIT_PARITY if problems else EXIT_OK
    for p in problems:
        say(printable(f"FAIL {p}"))
    if problems:
        say(printable(f"{args.dir}: {len(problems)} problem(s) in {n} files; {rebuild_advice(args.dir, problems)}"))
        return EXIT_PARITY
    say(printable(f"{args.dir}: all {n} files match the manifest"))
    return EXIT_OK
