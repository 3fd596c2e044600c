"""`smartposer export`: every artifact, its metadata, the manifest, parity as a gate, nothing half-written."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import pytest

from smartposer.export.config import ARTIFACTS, ONNX_OPSET, WEIGHTS_FILENAME
from smartposer.export.pipeline import run_export
from smartposer.runtime_ref import SmartPoserRuntime, layout, load_bundle
from smartposer.runtime_ref.manifest import MANIFEST_FILENAME, Manifest, ManifestError, verified_path, verify
from smartposer.runtime_ref.synthetic import random_windows

pytestmark = [pytest.mark.slow]


@pytest.fixture(scope="module")
def export_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("export") / "artifacts"
    run_export(out, log=lambda s: None)
    return out


def test_every_artifact_written_and_listed(export_dir):
    manifest = Manifest.read(export_dir).to_dict()
    files = {a["file"] for a in manifest["artifacts"]}
    assert files == {a.filename for a in ARTIFACTS}
    for f in files | {WEIGHTS_FILENAME, MANIFEST_FILENAME}:
        assert (export_dir / f).exists(), f
    assert verify(export_dir) == []
    assert not list(export_dir.parent.glob(".tmp-*")), "temporary folder left behind"
    for a in manifest["artifacts"]:
        assert a["parity"], f"{a['file']}: no parity figures recorded"
        assert all(c["passed"] for c in a["parity"])
        outputs = {c["output"] for c in a["parity"]}
        assert outputs == {o["name"] for o in a["outputs"]}, f"{a['file']}: not every output was validated"
    backends = {c["backend"] for a in manifest["artifacts"] for c in a["parity"]}
    assert {"onnxruntime (onnx)", "onnxruntime (ort)", "onnx.reference", "coreml interpreter"} <= backends


def test_onnx_artifacts(export_dir):
    for name in ("smartposer.onnx", "smartposer_streaming.onnx"):
        model = onnx.load(export_dir / name)
        onnx.checker.check_model(model, full_check=True)
        assert max(o.version for o in model.opset_import if o.domain in ("", "ai.onnx")) >= ONNX_OPSET
        ops = [n.op_type for n in model.graph.node]
        assert "LSTM" in ops and "Loop" not in ops and "Scan" not in ops
        assert "Constant" not in ops, f"{name}: constants not folded"
        unnamed = [i.name for i in model.graph.initializer if i.name.startswith("onnx::")]
        assert not unnamed, f"{name}: exporter-named initializers {unnamed[:3]}"
        lstm_weights = {i for n in model.graph.node if n.op_type == "LSTM" for i in n.input[1:4]}
        assert all(w.split(".")[-1] in ("W", "R", "B") and ".l" in w for w in lstm_weights), sorted(lstm_weights)
        meta = {p.key: p.value for p in model.metadata_props}
        assert meta["com.smartposer.window"] == "125" and meta["com.smartposer.output_lag"] == "5"
        assert meta["com.smartposer.rate_hz"] == "25" and meta["com.smartposer.layout_version"] == str(
            layout.LAYOUT_VERSION
        )
        assert meta["author"] and meta["license"]
        for value in list(model.graph.input) + list(model.graph.output):
            dims = value.type.tensor_type.shape.dim
            assert dims[0].dim_param == "batch", f"{name}:{value.name} has no dynamic batch axis"


def test_ort_files_keep_their_required_operators(export_dir):
    manifest = Manifest.read(export_dir)
    for ort_file in ("smartposer.ort", "smartposer_streaming.ort"):
        entry = manifest.companion(ort_file, "ort_required_operators")
        assert entry is not None, f"{ort_file}: no required_operators.config listed"
        text = verified_path(export_dir, entry.file).read_text()
        assert f"# - {ort_file}" in text and "/tmp" not in text
        ops = {op for line in text.splitlines() if not line.startswith("#") for op in line.split(";")[2].split(",")}
        graph_ops = {n.op_type for n in onnx.load(export_dir / ort_file.replace(".ort", ".onnx")).graph.node}
        assert "LSTM" in ops and ops <= graph_ops | {"Split"}, ops - graph_ops  # ORT's fusions may add Split


def test_onnx_dynamic_batch_serves_many_wearers(export_dir):
    from smartposer.export.backends import ort_session

    runtime = SmartPoserRuntime(load_bundle(export_dir / WEIGHTS_FILENAME))
    s = ort_session(export_dir / "smartposer_streaming.onnx")
    rng = np.random.default_rng(5)
    frames = random_windows(rng, 1)[0][:30]
    frames_b = random_windows(rng, 1)[0][:30]
    win = np.zeros((2, 125, 25), np.float32)
    from smartposer.runtime_ref import StreamingPoser

    a, b = StreamingPoser(runtime, 1.7), StreamingPoser(runtime, 1.7)
    for fa, fb in zip(frames, frames_b):
        j, d, win = s.run(None, {"frame": np.stack([fa, fb]).astype(np.float32), "window_in": win})
        ra, rb = a.push(fa), b.push(fb)
        if ra is not None:
            assert np.abs(j[0] - ra.joints_span.ravel()).max() < 1e-5
            assert np.abs(j[1] - rb.joints_span.ravel()).max() < 1e-5


def test_coreml_artifacts_metadata_and_targets(export_dir):
    import coremltools as ct

    want_spec = {
        "SmartPoser.mlpackage": 7,
        "SmartPoserStreamingStateless.mlpackage": 7,
        "SmartPoserStreaming.mlpackage": 9,
    }
    for name, spec_version in want_spec.items():
        model = ct.models.MLModel(str(export_dir / name), skip_model_load=True)
        spec = model.get_spec()
        assert spec.WhichOneof("Type") == "mlProgram"
        assert spec.specificationVersion == spec_version, name  # 7 = iOS 16, 9 = iOS 18
        meta = dict(spec.description.metadata.userDefined)
        assert meta["com.smartposer.window"] == "125" and meta["com.smartposer.output_index"] == "119"
        assert meta["com.smartposer.precision"] == "mixed"
        assert spec.description.metadata.author and spec.description.metadata.license
        for f in list(spec.description.input) + list(spec.description.output):
            assert f.shortDescription, f"{name}:{f.name} has no description"
    stateful = ct.models.MLModel(str(export_dir / "SmartPoserStreaming.mlpackage"), skip_model_load=True).get_spec()
    window, low = stateful.description.state
    assert window.name == "window" and "rolling window" in window.shortDescription
    assert low.name == "window_low" and "lost" in low.shortDescription


def test_mixed_precision_is_fp32_where_rounding_is_amplified(export_dir):
    """mixed keeps the window, the LSTMs, the heads and the projection in fp32 (every fp16 choice moved the pose);
    only the stateful model's two window states are fp16 (Core ML's rule), with the casts to and from them."""
    from smartposer.export.coreml_interpreter import CoreMLProgram

    for name in ("SmartPoser.mlpackage", "SmartPoserStreaming.mlpackage", "SmartPoserStreamingStateless.mlpackage"):
        types = CoreMLProgram(export_dir / name).op_types()
        for op in ("lstm", "linear", "sqrt", "real_div", "slice_by_index", "concat"):
            assert types[op] == {"float32"}, (name, op, types[op])
        fp16 = {op for op, dtypes in types.items() if "float16" in dtypes}
        assert fp16 <= (
            {"read_state", "cast", "coreml_update_state", "slice_update"}
            if name == "SmartPoserStreaming.mlpackage"
            else set()
        ), (name, fp16)


def test_verify_detects_altered_truncated_missing(repo, export_dir, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(export_dir, copy)
    data = bytearray((copy / "smartposer.onnx").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (copy / "smartposer.onnx").write_bytes(bytes(data))
    raw = (copy / "smartposer.ort").read_bytes()
    (copy / "smartposer.ort").write_bytes(raw[:-10])
    shutil.rmtree(copy / "SmartPoserStreaming.mlpackage")
    problems = {p.file: p.problem for p in verify(copy)}
    assert "altered" in problems["smartposer.onnx"]
    assert "truncated" in problems["smartposer.ort"]
    assert problems["SmartPoserStreaming.mlpackage"] == "missing"
    with pytest.raises(ManifestError, match="does not match"):
        verified_path(copy, "smartposer.onnx")
    res = subprocess.run(
        [sys.executable, "-m", "smartposer.cli", "verify", str(copy)], capture_output=True, text=True, cwd=repo
    )
    assert res.returncode == 1 and "3 problem(s)" in res.stdout
    with pytest.raises(ManifestError, match="no manifest.json"):
        verify(tmp_path)


def test_validate_every_backend_on_the_export(export_dir, monkeypatch):
    import collections

    from smartposer.runtime_ref import manifest as manifest_module
    from smartposer.validation.validate import run_validate

    hashed: collections.Counter = collections.Counter()
    real_hash = manifest_module.tree_sha256

    def counting(path):
        hashed[Path(path).name] += 1
        return real_hash(path)

    monkeypatch.setattr(manifest_module, "tree_sha256", counting)
    rows, report = run_validate(export_dir, log=lambda s: None)
    listed = {e.file for e in Manifest.read(export_dir).entries}
    assert set(hashed) == listed and set(hashed.values()) == {1}, f"every file hashed once: {dict(hashed)}"
    monkeypatch.undo()
    assert all(r.passed for r in rows)
    data = json.loads(report.read_text())
    assert data["passed"] is True
    backends = {(r.artifact, r.backend) for r in rows}
    for a in ARTIFACTS:
        assert any(art == a.filename for art, _ in backends), f"{a.filename} not validated"
    assert ("checkpoint (torch)", "torch") in backends
    inputs = {r.inputs for r in rows}
    assert {"random windows", "random stream", "simulated stream", "held-out recording"} <= inputs
    assert verify(export_dir) == [], "validate must not disturb the export"


def test_validate_refuses_bad_folders(cli, export_dir, tmp_path):
    import shutil

    from smartposer.validation.validate import run_validate

    with pytest.raises(ManifestError, match="no manifest.json"):
        run_validate(tmp_path)
    copy = tmp_path / "copy"
    shutil.copytree(export_dir, copy)
    m = json.loads((copy / MANIFEST_FILENAME).read_text())
    m["metadata"]["com.smartposer.layout_version"] = "2"
    (copy / MANIFEST_FILENAME).write_text(json.dumps(m))
    with pytest.raises(ManifestError, match="layout_version' is '2'"):
        run_validate(copy)
    shutil.rmtree(copy)
    shutil.copytree(export_dir, copy)
    (copy / "weights.npz").write_bytes((copy / "weights.npz").read_bytes()[:-5] + b"xxxxx")
    with pytest.raises(ManifestError, match="weights.npz: sha256"):
        run_validate(copy)
    res = cli("validate", str(copy))
    assert res.returncode == 3 and "do not match the manifest" in res.stderr


def test_bench_and_soak_commands_run(cli, repo, export_dir, tmp_path):
    """The benchmark scripts work end to end (figures printed, JSON and PNG written); no timing is asserted."""
    res = cli(
        "bench",
        str(export_dir),
        "--steps",
        "40",
        "--warmup",
        "5",
        "--recording-frames",
        "60",
        "--throughput-seconds",
        "0.05",
        "--out",
        str(tmp_path / "bench"),
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert "onnxruntime smartposer_streaming.onnx, 1 thread" in res.stdout and "p99/40ms" in res.stdout
    report = json.loads((tmp_path / "bench" / "bench.json").read_text())
    assert set(report["offline_recording"]) == {"runtime_ref numpy float64", "runtime_ref onnxruntime backend"}
    assert all(r["frames"] == 60 and r["predict_recording_fps"] > 0 for r in report["offline_recording"].values())
    assert report["artifact_sha256"]["smartposer.onnx"] and (tmp_path / "bench" / "bench.png").stat().st_size > 5_000
    assert verify(export_dir) == [] and not (export_dir / "bench.json").exists()  # never written into the export
    soak = cli("bench", "--soak", "--frames", "400", "--sample-every", "100")
    assert soak.returncode == 0, soak.stderr[-2000:]
    assert "0 differ from a fresh window prediction" in soak.stdout
    soak = cli(
        "bench", "--soak", str(export_dir), "--frames", "400", "--sample-every", "100", "--backend", "onnxruntime"
    )
    assert soak.returncode == 0 and "onnxruntime backend" in soak.stdout and "0 differ" in soak.stdout, soak.stderr[
        -2000:
    ]


def test_onnxruntime_backend_behind_runtime_ref_api_matches_numpy_on_every_path(export_dir):
    """SmartPoserRuntime.from_export(DIR, backend="onnxruntime") serves the same calls, StreamingPoser included."""
    from smartposer.runtime_ref import StreamingPoser
    from smartposer.runtime_ref.recording_pipeline import process_recording
    from smartposer.runtime_ref.synthetic import random_frames
    from smartposer.training.simulator.procedural import simulate_session

    ref = SmartPoserRuntime.from_export(export_dir)
    ort_rt = SmartPoserRuntime.from_export(export_dir, backend="onnxruntime")
    rng = np.random.default_rng(9)
    w = random_windows(rng, 4)
    for a, b in zip(ref.predict_windows(w), ort_rt.predict_windows(w)):
        assert np.abs(a - b).max() < 1e-5
    for a, b in zip(ref.predict_at_output(w), ort_rt.predict_at_output(w)):
        assert np.abs(a - b).max() < 1e-5
    feats = process_recording(simulate_session(3, 20.0)).features
    for a, b in zip(ref.predict_recording(feats), ort_rt.predict_recording(feats)):
        assert a.shape == b.shape and np.abs(a - b).max() < 1e-5
    s_ref, s_ort = StreamingPoser(ref, 1.7), StreamingPoser(ort_rt, 1.7)
    outs = [
        (s_ref.push(f, timestamp=k / 25), s_ort.push(f, timestamp=k / 25))
        for k, f in enumerate(random_frames(rng, 140))
    ]
    pairs = [(a, b) for a, b in outs if a is not None]
    assert len(pairs) == 135 and all((b is not None) and np.abs(a.joints_m - b.joints_m).max() < 2e-5 for a, b in pairs)
    with pytest.raises(Exception, match="backend"):
        SmartPoserRuntime.from_export(export_dir, backend="tpu")


def _converted_export(export_dir, folder, model, specs, fields, checkpoint_sha256: str = "0" * 64) -> dict:
    """``folder``: ``export_dir``'s weights and ``model`` converted to each Core ML spec of ``specs``, listed in a
    manifest (``export_dir``'s entries with the new hashes and ``fields(entry)``) that ``verify`` accepts, so
    only parity can tell it from a real export. Returns the manifest written."""
    import shutil

    from smartposer.export.coreml_export import convert_coreml, save_coreml
    from smartposer.runtime_ref.files import tree_sha256, tree_size

    folder.mkdir()
    shutil.copy(export_dir / WEIGHTS_FILENAME, folder / WEIGHTS_FILENAME)
    manifest = Manifest.read(export_dir).to_dict()
    entries = []
    for spec in specs:
        path = save_coreml(convert_coreml(model, spec, "mixed", checkpoint_sha256), folder / spec.filename)
        entry = next(a for a in manifest["artifacts"] if a["file"] == spec.filename)
        entries.append(entry | {"sha256": tree_sha256(path), "size_bytes": tree_size(path)} | fields(entry))
    manifest["artifacts"] = entries
    manifest.pop("companions", None)
    (folder / MANIFEST_FILENAME).write_text(json.dumps(manifest))
    return manifest


def test_validate_fails_a_2_mm_error_in_a_converted_model(cli, export_dir, tmp_path):
    """A conversion that moves every joint by 2 mm (at a 1.7 m span) fails `smartposer validate`: the export's
    weights, with the pose head's x biases raised by 2 mm (a pure translation of the arm), converted to Core ML
    and listed in a manifest whose hashes match and whose recorded bounds are loosened to a whole arm span, so
    only the toolkit's own parity bounds can catch it."""

    import torch

    from smartposer.export.config import COREML_MAX_BOUND, COREML_STATEFUL, COREML_WINDOW, REPORT_ARM_SPAN_M
    from smartposer.export.model import SmartPoser

    bundle = load_bundle(export_dir / WEIGHTS_FILENAME)
    model = SmartPoser(bundle.config)
    model.load_state_dict({k: torch.as_tensor(v) for k, v in bundle.arrays.items()})
    shift = 2e-3 / REPORT_ARM_SPAN_M
    assert shift >= COREML_MAX_BOUND
    with torch.no_grad():
        model.pose.head.bias[[0, 3, 6]] += shift  # shoulder, elbow and wrist x: the projected arm moves by `shift`
    folder = tmp_path / "shifted"
    loose = {"joints": 1.0, "distance": 1.0}  # a manifest's own bounds cannot loosen the toolkit's gate
    _converted_export(
        export_dir,
        folder,
        model.eval(),
        (COREML_WINDOW, COREML_STATEFUL),
        lambda e: {"tolerance": loose, "tolerance_p99": loose},
    )
    assert verify(folder) == []
    res = cli("validate", str(folder), timeout=600)
    assert res.returncode != 0, res.stdout[-2000:]
    rows = json.loads((folder / "parity.json").read_text())["comparisons"]
    for spec in (COREML_WINDOW, COREML_STATEFUL):
        joints = [r for r in rows if r["artifact"] == spec.filename and r["output"] == "joints"]
        assert joints and not any(r["passed"] for r in joints), spec.filename
        assert max(r["max_mm"] for r in joints) > 1.9, spec.filename
    assert all(r["passed"] for r in rows if r["artifact"] == "checkpoint (torch)")


def test_stateful_model_holds_its_window_in_two_fp16_states_and_fp16_is_refused(cli, export_dir, tmp_path):
    """The stateful model keeps its window as two fp16 states (high and low halves), so it meets the fp32 bound
    (0.017 mm) that one fp16 state (0.67 mm) cannot; `--precision fp16` (fp16 LSTMs, 2.3 mm) is refused."""
    import coremltools as ct

    from smartposer.export.config import FP32_TOLERANCE

    spec = ct.models.MLModel(str(export_dir / "SmartPoserStreaming.mlpackage"), skip_model_load=True).get_spec()
    assert [s.name for s in spec.description.state] == ["window", "window_low"]
    assert all(
        s.type.stateType.arrayType.dataType == ct.proto.FeatureTypes_pb2.ArrayFeatureType.FLOAT16
        for s in spec.description.state
    )
    entry = next(a for a in Manifest.read(export_dir).artifacts if a.file == "SmartPoserStreaming.mlpackage")
    assert [s["name"] for s in entry.fields["states"]] == ["window", "window_low"]
    assert entry.fields["tolerance"]["joints"] == FP32_TOLERANCE
    for res in entry.fields["parity"]:
        assert res["passed"] and res["max_abs"] <= FP32_TOLERANCE, res
    res = cli("export", "--targets", "coreml", "--precision", "fp16", "--out", str(tmp_path / "fp16"))
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and "2 mm" in res.stderr
    assert not (tmp_path / "fp16").exists()


def test_validate_checks_a_0_2_0_stateful_model_by_its_one_state_bound(cli, export_dir, tmp_path):
    """An export of 0.2.0 (the stateful window in one fp16 state, 0.67 mm) still validates, against the bound
    measured for that form; a manifest saying fp16 (0.2.0's fp16 LSTMs) is refused in one line, exit 3."""
    from smartposer.export.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint
    from smartposer.export.config import COREML_STATEFUL

    spec = COREML_STATEFUL.with_one_window_state()
    folder = tmp_path / "old"
    old = {  # one state, and the bounds 0.2.0 recorded for it
        "tolerance": {"joints": 7.8e-4, "distance": 2.5e-4},
        "tolerance_p99": {"joints": 1.4e-4, "distance": 2.0e-4},
    }
    ck = load_checkpoint(DEFAULT_CHECKPOINT)
    one_state = lambda e: old | {"states": e["states"][:1]}  # noqa: E731
    manifest = _converted_export(export_dir, folder, ck.model, (spec,), one_state, ck.sha256)
    (entry,) = manifest["artifacts"]
    res = cli("validate", str(folder), timeout=600)
    assert res.returncode == 0, res.stdout[-2000:]
    rows = [
        r for r in json.loads((folder / "parity.json").read_text())["comparisons"] if r["artifact"] == spec.filename
    ]
    joints = [r for r in rows if r["output"] == "joints"]
    assert joints and all(r["tolerance"] == 7.8e-4 for r in joints)
    assert max(r["max_mm"] for r in joints) > 0.05  # one fp16 state rounds: this is the old form, not the new
    (folder / MANIFEST_FILENAME).write_text(json.dumps(manifest | {"artifacts": [entry | {"precision": "fp16"}]}))
    res = cli("validate", str(folder))
    assert res.returncode == 3 and len(res.stderr.strip().splitlines()) == 1 and "fp16" in res.stderr, res.stderr
