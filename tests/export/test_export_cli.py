"""`smartposer export` as a user meets it without the suite's export: refusals, failures that write nothing,
one-line errors with their exit codes, the entry points, a team's own identity. Apart from test_export.py
so the two files run on separate workers (each builds only what it needs)."""

from __future__ import annotations

import json
import subprocess
import sys

import onnx
import pytest

from smartposer.export.checkpoint import DEFAULT_CHECKPOINT
from smartposer.export.pipeline import run_export
from smartposer.runtime_ref.errors import ParityError, UsageError
from smartposer.runtime_ref.manifest import MANIFEST_FILENAME, Manifest


def test_existing_output_kept_and_failures_write_nothing(tmp_path, monkeypatch, small_checkpoint):
    out = tmp_path / "out"
    ck = small_checkpoint
    run_export(out, checkpoint=ck, targets=["onnx"], log=lambda s: None)
    before = (out / MANIFEST_FILENAME).read_text()
    with pytest.raises(UsageError, match="already exists"):
        run_export(out, checkpoint=ck, targets=["onnx"], log=lambda s: None)
    from smartposer.export import pipeline

    def failing(name):
        real = getattr(pipeline, name)

        def stage(*args, **kwargs):
            real(*args, **kwargs)
            raise RuntimeError(f"forced failure after {name}")

        return stage

    # after the first stage that writes artifacts, and after the last one (everything written, only the rename
    # left); a failure inside the parity stage is the real one below
    for stage in ("convert_all", "write_manifest"):
        with monkeypatch.context() as m:
            m.setattr(pipeline, stage, failing(stage))
            with pytest.raises(RuntimeError, match="forced"):
                run_export(out, checkpoint=ck, targets=["onnx"], force=True, log=lambda s: None)
        assert (out / MANIFEST_FILENAME).read_text() == before, f"previous output changed by failure at {stage}"
        assert sorted(p.name for p in tmp_path.iterdir()) == ["out"], f"partial folder left after failure at {stage}"
    # a real parity failure: tighten every tolerance to zero
    import smartposer.export.parity as parity

    monkeypatch.setattr(parity, "tolerance", lambda *a: 0.0)
    with pytest.raises(ParityError, match="parity check\\(s\\) failed"):
        run_export(tmp_path / "new", checkpoint=ck, targets=["onnx"], log=lambda s: None)
    assert not (tmp_path / "new").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def _cli_here(capsys, *args) -> tuple[int, str]:
    """The CLI's ``main`` in this process (what the entry point calls; one import of torch for all cases
    instead of one per subprocess): exit code and stderr."""
    from smartposer.cli import main

    capsys.readouterr()
    try:
        code = main(list(args))
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code
    return code, capsys.readouterr().err


def test_cli_errors_are_one_line_with_exit_codes(cli, tmp_path, capsys):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    cases = [
        (["export", "--out", str(tmp_path / "o"), "--precision", "int4"], 2, "unknown precision 'int4'"),
        (["export", "--out", str(tmp_path / "o"), "--targets", "tflite"], 2, "unknown target(s) ['tflite']"),
        (["export", "--out", str(a_file)], 2, "exists and is not a folder"),
        (
            ["export", "--out", str(tmp_path / "o"), "--checkpoint", str(tmp_path / "none.pt")],
            3,
            "checkpoint file not found",
        ),
        (["export", "--out", str(tmp_path / "o"), "--checkpoint", str(a_file)], 3, "not a readable torch checkpoint"),
        (["verify", str(tmp_path)], 3, "no manifest.json"),
        (["bundle", str(tmp_path / "none.pt"), str(tmp_path / "w.npz")], 3, "checkpoint file not found"),
        (["bundle", str(DEFAULT_CHECKPOINT), str(a_file)], 2, "already exists; pass --force"),
        (
            ["bundle", str(DEFAULT_CHECKPOINT), str(a_file), "--force"],
            2,
            "not a weights bundle, refusing to replace it",
        ),
        (["view", str(tmp_path / "none.npz")], 3, "recording not found"),
        (["view", str(a_file)], 3, "not an .npz archive"),
        (["evaluate", "--data", str(tmp_path / "none")], 3, "data folder not found"),
        (["train", "--data", str(tmp_path), "--epochs", "1"], 3, "no .npz recordings"),
        (["train", "--data", str(tmp_path), "--out", str(a_file)], 2, "already exists; pass --force"),
        (
            ["train", "--data", str(tmp_path), "--out", str(a_file), "--force"],
            2,
            "not a checkpoint, refusing to replace it",
        ),
        (
            ["train", "--data", str(tmp_path), "--val-clips", "run", "--out", str(tmp_path / "v.pt")],
            2,
            "--val-clips chooses among",
        ),
        (
            ["train", "--val-clips", "walk", "--out", str(tmp_path / "v.pt")],
            2,
            "--val-clips walk: a held-out test clip",
        ),
        (
            ["train", "--val-clips", "run, nope", "--out", str(tmp_path / "v.pt")],
            2,
            "--val-clips nope: no such DeepMimic clip",
        ),
        (
            ["train", "--val-clips", "run", "--procedural-only", "--out", str(tmp_path / "v.pt")],
            2,
            "drop --procedural-only",
        ),
        (["replay", str(a_file), "--to", "nowhere"], 2, "expected HOST:PORT"),
        (["validate", str(a_file)], 3, "not a folder"),
    ]
    for argv, code, text in cases:
        got, stderr = _cli_here(capsys, *argv)
        assert got == code, (argv, got, stderr)
        err_lines = [ln for ln in stderr.splitlines() if ln.startswith("error:")]
        assert len(err_lines) == 1 and text in err_lines[0], (argv, stderr)
        assert "Traceback" not in stderr
    assert not (tmp_path / "o").exists() and a_file.read_text() == "x"
    bundle = tmp_path / "w.npz"  # an earlier bundle is replaced with --force only
    assert _cli_here(capsys, "bundle", str(DEFAULT_CHECKPOINT), str(bundle))[0] == 0
    assert _cli_here(capsys, "bundle", str(DEFAULT_CHECKPOINT), str(bundle))[0] == 2
    assert _cli_here(capsys, "bundle", str(DEFAULT_CHECKPOINT), str(bundle), "--force")[0] == 0
    res = cli(*cases[0][0])  # and once through the installed entry point, as a shell runs it
    assert res.returncode == 2 and "unknown precision 'int4'" in res.stderr and "Traceback" not in res.stderr


def test_python_m_export_is_the_export_command(repo, tmp_path):
    res = subprocess.run(
        [sys.executable, "-m", "smartposer.export", "--out", str(tmp_path / "o"), "--precision", "x"],
        capture_output=True,
        text=True,
        cwd=repo,
    )
    assert res.returncode == 2 and "unknown precision" in res.stderr


def test_cli_unwritable_output_and_missing_dependency(cli, repo, tmp_path):
    res = cli("export", "--out", "/proc/smartposer-out", "--targets", "onnx")
    assert res.returncode == 2 and "cannot write in /proc" in res.stderr and "Traceback" not in res.stderr
    # coremltools missing: one line naming the package and how to install it, exit code 5
    blocker = (
        "import sys, importlib.abc\n"
        "class B(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] == 'coremltools': raise ModuleNotFoundError(\"No module named 'coremltools'\", "
        "name='coremltools')\n"
        "sys.meta_path.insert(0, B())\n"
        "from smartposer.cli import main\n"
        f"raise SystemExit(main(['export', '--out', {str(tmp_path / 'o')!r}, '--targets', 'coreml']))\n"
    )
    res = subprocess.run([sys.executable, "-c", blocker], capture_output=True, text=True, cwd=repo)
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert res.returncode == 5, res.stderr[-1500:]
    assert len(lines) == 1 and "coremltools" in lines[0] and "pip install" in lines[0] and "Traceback" not in res.stderr
    assert not (tmp_path / "o").exists()


def test_converter_failure_is_one_error_and_writes_nothing(tmp_path, monkeypatch):
    import coremltools as ct

    from smartposer.runtime_ref.errors import EXIT_CONVERSION, ConversionError
    from smartposer.runtime_ref.errors import exit_code_of as _exit_code

    def broken(*args, **kwargs):
        raise RuntimeError("simulated converter crash")

    monkeypatch.setattr(ct, "convert", broken)
    with pytest.raises(
        ConversionError,
        match="SmartPoser.mlpackage: coremltools conversion failed: RuntimeError: simulated converter crash",
    ) as err:
        run_export(tmp_path / "out", targets=["coreml"], log=lambda s: None)
    assert _exit_code(err.value) == EXIT_CONVERSION
    assert list(tmp_path.iterdir()) == []


def test_a_team_ships_the_export_as_its_own(cli, tmp_path, small_checkpoint):
    """--author / --license / --model-version reach the artifacts; ONNX names the toolkit as its producer."""
    res = cli(
        "export",
        "--out",
        str(tmp_path / "ours"),
        "--checkpoint",
        str(small_checkpoint),
        "--targets",
        "onnx",
        "--author",
        "Lab X",
        "--license",
        "Apache-2.0",
        "--model-version",
        "2.1.3",
        "--json",
    )
    assert res.returncode == 0, res.stderr[-2000:]
    summary = json.loads(res.stdout)
    assert {a["file"] for a in summary["artifacts"]} == {"smartposer.onnx", "smartposer_streaming.onnx"}
    from smartposer.export import __version__

    for name in ("smartposer.onnx", "smartposer_streaming.onnx"):
        model = onnx.load(tmp_path / "ours" / name)
        meta = {p.key: p.value for p in model.metadata_props}
        assert meta["author"] == "Lab X" and meta["license"] == "Apache-2.0" and meta["model_version"] == "2.1.3"
        assert model.producer_name == "smartposer-deploy" and model.producer_version == __version__
        assert model.model_version == 2_001_003 and "iOS" not in model.doc_string
    assert Manifest.read(tmp_path / "ours")["identity"]["author"] == "Lab X"
    bad = cli("export", "--out", str(tmp_path / "x"), "--targets", "onnx", "--model-version", "v2!")
    assert bad.returncode == 2 and "--model-version" in bad.stderr


def test_bench_soak_options_are_checked_before_anything_runs(capsys, tmp_path):
    """``smartposer bench --soak``'s options: each wrong one a usage error naming it (exit 2), nothing loaded."""
    cases = [
        (["bench", "--frames", "10"], "--frames is a --soak option"),
        (["bench", "--backend", "numpy"], "--backend is a --soak option"),
        (["bench", "--soak", "--steps", "5"], "--steps: a latency benchmark option"),
        (["bench", "--soak", "--frames", "0"], "--frames 0: 1 to 15,120,000"),
        (["bench", "--soak", "--sample-every", "0"], "--sample-every 0: needs to be at least 1"),
        (["bench", "--soak", "--max-growth-mib", "nan"], "--max-growth-mib nan: a finite number"),
        (["bench", "--soak", "--backend", "onnxruntime"], "give the export folder (DIR)"),
        (["bench", "--soak", str(tmp_path), "--checkpoint", str(tmp_path / "c.pt")], "not both"),
    ]
    for argv, text in cases:
        got, stderr = _cli_here(capsys, *argv)
        assert got == 2 and "Traceback" not in stderr, (argv, got, stderr)
        err_lines = [ln for ln in stderr.splitlines() if ln.startswith("error:")]
        assert len(err_lines) == 1 and text in err_lines[0], (argv, stderr)


def test_validate_precision_options_and_its_table(capsys, monkeypatch, tmp_path):
    """``smartposer validate --precision``: a checkpoint's study, not an export's check (each mix-up one usage
    line); its table prints each row as the study yields it, a choice alone without bounds."""
    from dataclasses import replace

    from smartposer.cli import main
    from smartposer.validation import precision

    cases = [
        (["validate"], "give an export folder (DIR), or --precision"),
        (["validate", str(tmp_path), "--precision"], "not an export folder"),
        (["validate", str(tmp_path), "--choices"], "--choices goes with --precision"),
        (["validate", str(tmp_path), "--checkpoint", str(tmp_path / "c.pt")], "--checkpoint goes with --precision"),
    ]
    for argv, text in cases:
        got, stderr = _cli_here(capsys, *argv)
        err_lines = [ln for ln in stderr.splitlines() if ln.startswith("error:")]
        assert got == 2 and len(err_lines) == 1 and text in err_lines[0], (argv, stderr)
    bounds = {"joints": (0.017, 0.005), "distance": (0.0102, 0.003)}
    row = precision.PrecisionRow("SmartPoser.mlpackage", "mixed", "fp32", 96.5, 0.0041, 0.0012, 0.0023, 0.0004, bounds)
    asked = []
    monkeypatch.setattr(
        precision,
        "precision_rows",
        lambda checkpoint, choices: (
            asked.append((checkpoint, choices)) or iter([row, replace(row, precision="fp16 heads", bounds_mm=None)])
        ),
    )
    capsys.readouterr()
    assert main(["validate", "--precision", "--choices", "--checkpoint", str(tmp_path / "c.pt")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert asked == [(tmp_path / "c.pt", True)] and len(lines) == 4
    mixed = "SmartPoser.mlpackage mixed fp32 96.5 0.004 0.001 0.017/0.005 0.002 0.000 0.010/0.003"
    assert lines[2].split() == mixed.split()
    assert lines[3].split() == "SmartPoser.mlpackage fp16 heads fp32 96.5 0.004 0.001 0.002 0.000".split()


@pytest.mark.parametrize("version", ["0.1000.0", "1.0.1000", "\u0661.\u0662", "１.２.３", "1.2.3.4"])
def test_a_model_version_that_onnx_cannot_tell_apart_is_refused(version):
    """Issue 43: ONNX's model_version collided ("0.1000.0" and "1.0.0" both 1000000) and non-ASCII digits were
    accepted."""
    from smartposer.export.config import ArtifactIdentity
    from smartposer.runtime_ref.errors import UsageError

    with pytest.raises(UsageError, match="--model-version"):
        ArtifactIdentity(model_version=version)
    assert (
        ArtifactIdentity(model_version="0.999.999").onnx_model_version
        < ArtifactIdentity(model_version="1.0.0").onnx_model_version
    )
