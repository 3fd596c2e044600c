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


def _add_simulate(sub) -> None:
    p = sub.add_parser("simulate", help="write simulated recordings (.npz, the documented recording format)")
    p.add_argument("--out", type=Path, required=True, help="folder for the recordings")
    p.add_argument("--wearers", type=int, default=4)
    p.add_argument("--seconds", type=float, default=120.0, help="length of each session")
    p.add_argument("--seed", type=int, default=0, help="first wearer's seed (each wearer gets seed + k)")
    p.set_defaults(func=_cmd_simulate)


def _cmd_simulate(args) -> int:
    import time

    from training.simulator import simulate_session

    args.out.mkdir(parents=True, exist_ok=True)
    t0, frames = time.perf_counter(), 0
    for k in range(args.wearers):
        rec = simulate_session(args.seed + k, args.seconds)
        rec.save(args.out / f"wearer_{args.seed + k:05d}.npz")
        frames += len(rec.phone_t)
    dt = time.perf_counter() - t0
    print(f"wrote {args.wearers} recordings to {args.out}: {frames} frames in {dt:.1f} s ({frames / dt:,.0f} frames/s incl. writing)")
    return EXIT_OK


def _add_train(sub) -> None:
    p = sub.add_parser("train", help="train end to end (corrector MSE + pose MPJPE, Adam 3e-4) with early stopping")
    p.add_argument("--data", type=Path, default=None, help="folder of recordings (default: the simulated training wearers)")
    p.add_argument("--out", type=Path, default=Path("smartposer.pt"), help="checkpoint to write")
    p.add_argument("--epochs", type=int, default=200)
    p.add_argument("--patience", type=int, default=25, help="early stopping: epochs without validation improvement")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--imu-only", action="store_true", help="the paper's ablation: no distance input, no corrector loss")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    p.set_defaults(func=_cmd_train)


def _cmd_train(args) -> int:
    import time

    import torch

    from training.data import SESSION_S, TRAIN_SEEDS, VAL_SEEDS, load_dir, processed, simulated, split_by_wearer
    from training.train import save_trained, train

    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    if args.data:
        train_recs, val_recs = split_by_wearer(load_dir(args.data), 0.2, args.seed)
        data_note = f"recordings in {args.data} (validation: 20% of wearers, seed {args.seed})"
    else:
        train_recs, val_recs = simulated(TRAIN_SEEDS), simulated(VAL_SEEDS)
        data_note = (f"simulated wearers seeds {TRAIN_SEEDS.start}-{TRAIN_SEEDS.stop - 1} (train), "
                     f"{VAL_SEEDS.start}-{VAL_SEEDS.stop - 1} (validation), {SESSION_S:.0f} s each")
    tr, va = processed(train_recs), processed(val_recs)
    n_frames = sum(len(r.t) for r in tr)
    print(f"data: {len(tr)} training and {len(va)} validation sessions, {n_frames} training frames, "
          f"prepared in {time.perf_counter() - t0:.1f} s")
    result = train(tr, va, epochs=args.epochs, seed=args.seed, patience=args.patience, imu_only=args.imu_only)
    command = "smartposer train " + " ".join(
        x for x in [f"--data {args.data}" if args.data else "", f"--epochs {args.epochs}", f"--patience {args.patience}",
                    f"--seed {args.seed}", "--imu-only" if args.imu_only else ""] if x)
    save_trained(result, args.out, {"command": command, "seed": args.seed, "data": data_note,
                                    "imu_only": bool(args.imu_only), "train_seconds": round(time.perf_counter() - t0, 1)})
    print(f"{result.epochs} epochs, {result.seconds_per_epoch:.2f} s per epoch; best validation MPJPE "
          f"{result.best_val_mpjpe_span * 170:.2f} cm (1.7 m span) at epoch {result.best_epoch}; wrote {args.out}")
    return EXIT_OK


def _add_evaluate(sub) -> None:
    p = sub.add_parser("evaluate", help="the paper's accuracy table on held-out wearers (streaming protocol)")
    p.add_argument("--checkpoint", type=Path, default=None, help="default: the shipped checkpoint")
    p.add_argument("--ablation-checkpoint", type=Path, default=None, help="IMU-only model (default: the shipped one)")
    p.add_argument("--data", type=Path, default=None, help="folder of recordings (default: the simulated test wearers)")
    p.add_argument("--plots", type=Path, default=Path("evaluation"), help="folder for the PNG plots and evaluation.json")
    p.set_defaults(func=_cmd_evaluate)


def _cmd_evaluate(args) -> int:
    import json

    from training.data import TEST_SEEDS, load_dir, processed, simulated
    from validation.evaluate import evaluate, format_report, plots

    from .checkpoint import IMU_ONLY_CHECKPOINT, load_runtime

    recs = processed(load_dir(args.data) if args.data else simulated(TEST_SEEDS))
    full = evaluate(load_runtime(args.checkpoint), recs, "UWB+IMU")
    ablation = None
    abl_path = args.ablation_checkpoint or (IMU_ONLY_CHECKPOINT if IMU_ONLY_CHECKPOINT.exists() else None)
    if abl_path:
        ablation = evaluate(load_runtime(abl_path), recs, "IMU only", imu_only=True)
    print(format_report(full, ablation))
    paths = plots(full, ablation, args.plots)
    summary = {"full": full.summary(), "imu_only": ablation.summary() if ablation else None}
    (args.plots / "evaluation.json").write_text(json.dumps(summary, indent=2))
    print(f"plots: {', '.join(str(p) for p in paths)}")
    return EXIT_OK


def _add_validate(sub) -> None:
    p = sub.add_parser("validate", help="every artifact of an export vs runtime_ref on every backend; writes parity.json")
    p.add_argument("dir", type=Path)
    p.set_defaults(func=_cmd_validate)


def _cmd_validate(args) -> int:
    from validation.validate import run_validate, summary_table

    rows, out = run_validate(args.dir)
    print(summary_table(rows))
    failed = [r for r in rows if not r.passed]
    print(f"{len(rows)} comparisons, {len(failed)} failed; report: {out} and {out.with_suffix('.md')}")
    if failed:
        from validation.parity import format_comparisons

        print(format_comparisons(failed))
        return EXIT_PARITY
    return EXIT_OK


def _add_fixtures(sub) -> None:
    p = sub.add_parser("fixtures", help="write the Swift package's golden fixtures (same as python -m ios_bridge.fixtures)")
    p.add_argument("out", type=Path)
    p.add_argument("--checkpoint", type=Path, default=None)
    p.set_defaults(func=_cmd_fixtures)


def _cmd_fixtures(args) -> int:
    from ios_bridge.fixtures import main as fixtures_main

    return fixtures_main([str(args.out)] + (["--checkpoint", str(args.checkpoint)] if args.checkpoint else []))


def _add_view(sub) -> None:
    p = sub.add_parser("view", help="a self-contained HTML page that plays a recording's predicted (and true) arm")
    p.add_argument("recording", type=Path)
    p.add_argument("--checkpoint", type=Path, default=None)
    p.add_argument("--out", type=Path, default=None, help="default: RECORDING with .html")
    p.set_defaults(func=_cmd_view)


def _cmd_view(args) -> int:
    from validation.viewer import page_data, write_page

    from .checkpoint import load_runtime

    runtime = load_runtime(args.checkpoint)
    out = args.out or args.recording.with_suffix(".html")
    data = page_data(args.recording, runtime)
    write_page(data, out)
    print(f"wrote {out} ({len(data['t'])} frames); open it in a browser (no network needed)")
    return EXIT_OK


def _add_serve(sub) -> None:
    p = sub.add_parser("serve", help="live receiver: samples in over TCP JSON lines, the arm on a live page")
    p.add_argument("--port", type=int, default=9000, help="TCP port for samples (the page is on PORT+1)")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--checkpoint", type=Path, default=None)
    p.set_defaults(func=_cmd_serve)


def _cmd_serve(args) -> int:
    import time

    from validation.live import LiveServer

    from .checkpoint import load_runtime

    server = LiveServer(load_runtime(args.checkpoint), args.host, args.port).start()
    print(f"samples: tcp://{args.host}:{server.port} (JSON lines, see validation/live.py); page: http://{args.host}:{server.http_port}/")
    try:
        while True:
            time.sleep(5)
            print(f"stats: {server.session.stats.__dict__}")
    finally:
        server.stop()


def _add_replay(sub) -> None:
    p = sub.add_parser("replay", help="stream a recording to a receiver at real speed, as a phone would")
    p.add_argument("recording", type=Path)
    p.add_argument("--to", required=True, help="HOST:PORT of `smartposer serve`")
    p.add_argument("--speed", type=float, default=1.0, help="times real time (default 1)")
    p.set_defaults(func=_cmd_replay)


def _cmd_replay(args) -> int:
    from validation.live import replay

    host, _, port = args.to.rpartition(":")
    if not host or not port.isdigit():
        from .pipeline import ExportUsageError

        raise ExportUsageError(f"--to {args.to!r}: expected HOST:PORT")
    n = replay(args.recording, host, int(port), args.speed)
    print(f"sent {n} lines to {args.to}")
    return EXIT_OK


COMMANDS: list[Callable] = [_add_serve, _add_replay, _add_view, _add_fixtures, _add_validate, _add_export, _add_bundle, _add_verify, _add_bench, _add_simulate, _add_train, _add_evaluate]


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
