"""Issue 27, the exporter's half: `export --force` replaces only an export of ours (by its manifest's content),
a folder that appears during the build is never replaced, every malformed checkpoint is a one-line exit 3,
and a full or read-only disk a one-line exit 2. Fuzzed checkpoints end in the documented error."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smartposer.runtime_ref.errors import SmartPoserError, UsageError

torch = pytest.importorskip("torch")


def _main(*args: str) -> int:
    from smartposer.cli import main

    return main(list(args))


def test_force_keeps_a_browser_extension_folder(cli, tmp_path, small_checkpoint):
    """`export --out webext --force` deleted a browser extension's src/ and README.txt: it has a manifest.json."""
    ext = tmp_path / "webext"
    (ext / "src").mkdir(parents=True)
    (ext / "src" / "background.js").write_text("chrome.runtime.onInstalled.addListener(() => {});")
    (ext / "README.txt").write_text("my extension")
    (ext / "manifest.json").write_text(json.dumps({"manifest_version": 3, "name": "mine", "version": "1.0"}))
    res = cli(
        "export", "--checkpoint", str(small_checkpoint), "--out", str(ext), "--targets", "onnx", "--force", cwd=tmp_path
    )
    assert res.returncode == 2 and "not a SmartPoser export" in res.stderr and "Traceback" not in res.stderr
    assert sorted(p.name for p in ext.rglob("*")) == ["README.txt", "background.js", "manifest.json", "src"]


def test_a_folder_made_during_the_export_is_kept(tmp_path, small_checkpoint, monkeypatch):
    """`export --out race1` (no --force) deleted a folder the user created at race1 while the build ran."""
    from smartposer.export import pipeline

    out = tmp_path / "race1"

    def convert_all(specs, ckpt, precision, folder, log, identity):
        out.mkdir()  # the user, while the artifacts convert
        (out / "notes.txt").write_text("mine")
        return []

    monkeypatch.setattr(pipeline, "convert_all", convert_all)
    monkeypatch.setattr(pipeline, "check_parity", lambda *a, **k: None)
    monkeypatch.setattr(pipeline, "write_manifest", lambda *a, **k: None)
    with pytest.raises(UsageError, match="appeared while"):
        pipeline.run_export(out, small_checkpoint, ["onnx"], log=lambda s: None)
    assert (out / "notes.txt").read_text() == "mine" and sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert not list(tmp_path.glob(".tmp-race1-*"))


def _checkpoint_cases(small_checkpoint: Path) -> dict:
    from smartposer.export.checkpoint import CHECKPOINT_FORMAT

    base = torch.load(small_checkpoint, weights_only=True)
    sd = base["state_dict"]
    k0 = next(iter(sd))

    def ck(**changes):
        return {**base, **changes}

    return {
        "meta=[1,2]": ck(meta=[1, 2]),
        "meta='ab'": ck(meta="ab"),
        "config int keys": ck(config={1: 0, "x": 0}),
        "state key 0": ck(state_dict={**sd, 0: torch.zeros(1)}),
        "state key zz": ck(state_dict={**sd, "zz": torch.zeros(1)}),
        "meta device": ck(state_dict={**sd, k0: torch.zeros(sd[k0].shape, device="meta")}),
        "sparse": ck(state_dict={**sd, k0: sd[k0].to_sparse()}),
        "tensor in meta": ck(meta={"a": torch.zeros(2)}),
        "plain state_dict int key": {**sd, 5: torch.zeros(1)},
        "format only": {"format": CHECKPOINT_FORMAT},
    }


def test_malformed_checkpoints_are_one_line_exit_3(tmp_path, small_checkpoint, capsys):
    """All exited 70 in `bundle`; a tensor inside meta failed `export` at the manifest stage after 13 s."""
    for name, obj in _checkpoint_cases(small_checkpoint).items():
        path = tmp_path / "bad.pt"
        torch.save(obj, path)
        code = _main("bundle", str(path), str(tmp_path / "out.npz"))
        err = capsys.readouterr().err
        assert code == 3, (name, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err and str(path) in err, (name, err)
        assert not (tmp_path / "out.npz").exists()
    torch.save(_checkpoint_cases(small_checkpoint)["tensor in meta"], tmp_path / "meta.pt")
    code = _main(
        "export", "--checkpoint", str(tmp_path / "meta.pt"), "--out", str(tmp_path / "exp"), "--targets", "onnx"
    )
    assert code == 3 and "'meta'" in capsys.readouterr().err and not (tmp_path / "exp").exists()


@pytest.mark.parametrize("err", [errno.ENOSPC, errno.EROFS])
def test_bundle_on_a_full_or_read_only_disk_is_one_line_exit_2(tmp_path, small_checkpoint, capsys, monkeypatch, err):
    """`bundle` exited 70 on a read-only file system or a full disk."""
    real = os.replace

    def replace(src, dst):
        if str(dst).endswith("out.npz"):
            raise OSError(err, os.strerror(err), str(dst))
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    monkeypatch.setattr("smartposer.runtime_ref.files._rename_noreplace", replace)
    code = _main("bundle", str(small_checkpoint), str(tmp_path / "out.npz"))
    line = capsys.readouterr().err.strip()
    assert code == 2 and len(line.splitlines()) == 1 and "out.npz" in line and os.strerror(err) in line
    assert not list(tmp_path.glob(".tmp-*")) and not (tmp_path / "out.npz").exists()


def test_export_on_a_full_disk_is_one_line_exit_2(tmp_path, small_checkpoint, capsys, monkeypatch):
    """`export` said it well only for a read-only folder; a full disk during the build exited 70."""
    from smartposer.export import pipeline

    def convert_all(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "smartposer.onnx")

    monkeypatch.setattr(pipeline, "convert_all", convert_all)
    code = _main("export", "--checkpoint", str(small_checkpoint), "--out", str(tmp_path / "exp"), "--targets", "onnx")
    line = capsys.readouterr().err.strip()
    assert code == 2 and len(line.splitlines()) == 1 and "No space left" in line and "exp" in line
    assert not (tmp_path / "exp").exists() and not list(tmp_path.glob(".tmp-exp-*"))


def test_bundle_force_replaces_only_a_bundle(tmp_path, small_checkpoint, capsys):
    thesis = tmp_path / "thesis.npz"
    thesis.write_text("chapter one")
    assert _main("bundle", str(small_checkpoint), str(thesis), "--force") == 2
    assert thesis.read_text() == "chapter one" and "not a weights bundle" in capsys.readouterr().err


# -- fuzzed checkpoints --------------------------------------------------------------------------------------
VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.floats()
    | st.text(max_size=5)
    | st.just(torch.zeros(2))
    | st.just(torch.zeros(0, dtype=torch.int8)),
    lambda inner: (
        st.lists(inner, max_size=3)
        | st.dictionaries(st.one_of(st.text(max_size=4), st.integers(0, 3)), inner, max_size=3)
    ),
    max_leaves=8,
)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_fuzzed_checkpoints_load_or_raise_checkpoint_errors(tmp_path, small_checkpoint, data):
    from smartposer.export.checkpoint import load_checkpoint

    base = torch.load(small_checkpoint, weights_only=True)
    field = data.draw(st.sampled_from(["meta", "config", "state_dict", "format_version", "extra", "top"]))
    value = data.draw(VALUES)
    if field == "top":
        obj = value
    elif field == "state_dict" and isinstance(value, dict):
        obj = {**base, "state_dict": {**base["state_dict"], **value}}
    else:
        obj = {**base, field: value}
    path = tmp_path / "fuzz.pt"
    torch.save(obj, path)
    try:
        load_checkpoint(path)
    except SmartPoserError:
        pass
