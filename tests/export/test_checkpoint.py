"""Checkpoint I/O and weights bundles: three input kinds, untrusted files refused, mismatches listed."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import torch

from smartposer.export.checkpoint import TRUST_FLAG, load_checkpoint, save_checkpoint, to_bundle, write_bundle
from smartposer.export.model import SmartPoser
from smartposer.runtime_ref import BundleError, CheckpointError, ModelConfig, SmartPoserRuntime, load_bundle


def _same_weights(a: SmartPoser, b: SmartPoser) -> None:
    sa, sb = a.state_dict(), b.state_dict()
    assert sa.keys() == sb.keys()
    for k in sa:
        torch.testing.assert_close(sa[k], sb[k], rtol=0, atol=0)


def test_own_format_roundtrip(model, tmp_path):
    path = save_checkpoint(model, tmp_path / "m.pt", meta={"note": "test"})
    loaded = load_checkpoint(path)
    assert loaded.kind == "smartposer" and loaded.meta == {"note": "test"}
    assert loaded.config == model.config and len(loaded.sha256) == 64
    _same_weights(model, loaded.model)
    assert not list(tmp_path.glob(".tmp-*")), "temporary file left behind"


def test_plain_state_dict(model, tmp_path):
    torch.save(model.state_dict(), tmp_path / "sd.pt")
    loaded = load_checkpoint(tmp_path / "sd.pt")
    assert loaded.kind == "state_dict"
    _same_weights(model, loaded.model)


def test_lightning_ckpt_without_lightning(model, tmp_path):
    state = {f"model.{k}": v for k, v in model.state_dict().items()}
    state["criterion.pos_weight"] = torch.ones(3)  # a LightningModule's own buffers are not ours
    ckpt = {
        "epoch": 12,
        "global_step": 3400,
        "pytorch-lightning_version": "2.3.0",
        "state_dict": state,
        "optimizer_states": [{"state": {}, "param_groups": [{"lr": 3e-4}]}],
        "hyper_parameters": {"lr": 3e-4},
    }
    torch.save(ckpt, tmp_path / "epoch=12.ckpt")
    loaded = load_checkpoint(tmp_path / "epoch=12.ckpt")
    assert loaded.kind == "lightning"
    _same_weights(model, loaded.model)


class _Evil:
    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_code_running_pickle_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    torch.save({"state_dict": _Evil(str(marker))}, tmp_path / "evil.pt")
    with pytest.raises(CheckpointError, match=f"refused: loading this file would run code.*{TRUST_FLAG}"):
        load_checkpoint(tmp_path / "evil.pt")
    assert not marker.exists(), "the payload ran"


def test_shape_mismatch_lists_keys(model, tmp_path):
    state = dict(model.state_dict())
    del state["pose.head.bias"]
    state["pose.extra"] = torch.zeros(2)
    state["corrector.head.weight"] = torch.zeros(1, 20)
    torch.save(state, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError) as err:
        load_checkpoint(tmp_path / "bad.pt")
    msg = str(err.value)
    assert "missing keys ['pose.head.bias']" in msg
    assert "unexpected keys ['pose.extra']" in msg
    assert "corrector.head.weight: expected (1, 16), got (1, 20)" in msg


def test_other_architecture_in_our_format(tmp_path):
    other = SmartPoser(ModelConfig(pose_hidden=16))
    save_checkpoint(other, tmp_path / "small.pt")
    loaded = load_checkpoint(tmp_path / "small.pt")  # its own config travels with it
    assert loaded.config.pose_hidden == 16
    torch.save(other.state_dict(), tmp_path / "small_sd.pt")
    with pytest.raises(CheckpointError, match="mis-shaped keys"):
        load_checkpoint(tmp_path / "small_sd.pt")  # a bare state_dict is read against the default config


def test_missing_truncated_and_wrong_files(model, tmp_path):
    with pytest.raises(CheckpointError, match="checkpoint file not found"):
        load_checkpoint(tmp_path / "nope.pt")
    with pytest.raises(CheckpointError, match="not a file"):
        load_checkpoint(tmp_path)
    path = save_checkpoint(model, tmp_path / "m.pt")
    data = path.read_bytes()
    (tmp_path / "cut.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="not a readable torch checkpoint"):
        load_checkpoint(tmp_path / "cut.pt")
    (tmp_path / "text.pt").write_text("hello")
    with pytest.raises(CheckpointError):
        load_checkpoint(tmp_path / "text.pt")
    torch.save([1, 2, 3], tmp_path / "list.pt")
    with pytest.raises(CheckpointError, match="not a SmartPoser checkpoint"):
        load_checkpoint(tmp_path / "list.pt")


def test_layout_version_refused(model, tmp_path):
    path = save_checkpoint(model, tmp_path / "m.pt")
    obj = torch.load(path, weights_only=True)
    obj["config"]["layout_version"] = 99
    torch.save(obj, tmp_path / "v99.pt")
    with pytest.raises(CheckpointError, match="feature layout version 99"):
        load_checkpoint(tmp_path / "v99.pt")


def test_bundle_roundtrip_and_runtime(model, tmp_path, windows):
    ckpt = save_checkpoint(model, tmp_path / "m.pt")
    bundle_path = write_bundle(ckpt, tmp_path / "w.npz")
    bundle = load_bundle(bundle_path)
    assert bundle.source_sha256 == load_checkpoint(ckpt).sha256
    assert bundle.config == model.config
    rt = SmartPoserRuntime(bundle)
    with torch.no_grad():
        tj, _ = model(torch.as_tensor(windows, dtype=torch.float32))
    j, _ = rt.predict_windows(windows)
    assert np.abs(j.reshape(tj.shape) - tj.numpy()).max() <= 1e-5


def test_tampered_and_truncated_bundle(model, tmp_path):
    ckpt = load_checkpoint(save_checkpoint(model, tmp_path / "m.pt"))
    path = to_bundle(ckpt).save(tmp_path / "w.npz")
    with np.load(path) as npz:
        data = {k: npz[k] for k in npz.files}
    data["pose.head.bias"] = data["pose.head.bias"] + 1e-3
    np.savez(tmp_path / "altered.npz", **data)
    with pytest.raises(BundleError, match="weights digest mismatch"):
        load_bundle(tmp_path / "altered.npz")
    raw = path.read_bytes()
    (tmp_path / "cut.npz").write_bytes(raw[: len(raw) - 100])
    with pytest.raises(BundleError, match="cut.npz"):
        load_bundle(tmp_path / "cut.npz")
    with pytest.raises(BundleError, match="not found"):
        load_bundle(tmp_path / "none.npz")


def test_runtime_ref_imports_and_runs_without_torch(repo, model, tmp_path):
    """runtime_ref in a process where `import torch` (and onnx, coremltools) is made to fail."""
    bundle = to_bundle(load_checkpoint(save_checkpoint(model, tmp_path / "m.pt"))).save(tmp_path / "w.npz")
    script = textwrap.dedent(
        f"""
        import sys, importlib.abc
        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split('.')[0] in ('torch', 'onnx', 'onnxruntime', 'coremltools', 'scipy'):
                    raise ImportError('blocked: ' + name)
        sys.meta_path.insert(0, Block())
        import numpy as np
        from smartposer import runtime_ref
        from smartposer.runtime_ref.synthetic import random_frames
        rt = runtime_ref.SmartPoserRuntime.from_bundle({str(bundle)!r})
        s = runtime_ref.StreamingPoser(rt, 1.7)
        outs = [s.push(f) for f in random_frames(np.random.default_rng(0), 130)]
        assert outs[-1].ready and np.isfinite(outs[-1].joints_m).all()
        assert not any(m.split('.')[0] == 'torch' for m in sys.modules)
        print('ok')
        """
    )
    res = subprocess.run([sys.executable, "-c", script], cwd=repo, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok"


def test_every_coreml_bound_is_within_2_mm_and_gates_p99():
    """Every Core ML bound, at every precision offered (mixed, fp32), and the one validate keeps for 0.2.0's
    one-state stateful model, is under 2 mm at a 1.7 m span; p99 bounds never looser than max bounds."""
    from smartposer.export.config import (
        COREML_MAX_BOUND,
        COREML_STATEFUL,
        COREML_TOLERANCES,
        PRECISIONS,
        TARGETS,
        tolerance,
        tolerance_p99,
    )

    for precision in PRECISIONS:
        for spec in (*TARGETS["coreml"], COREML_STATEFUL.with_one_window_state()):
            for out in ("joints", "distance"):
                assert tolerance(spec, precision, out) < COREML_MAX_BOUND, (precision, spec.filename, out)
                assert tolerance_p99(spec, precision, out) <= tolerance(spec, precision, out)
    assert set(COREML_TOLERANCES) == set(PRECISIONS) == {"fp32", "mixed"}
