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


# -- issue 43: `export --force` replaces only a folder holding nothing but the export's own files --------------
@pytest.fixture(scope="module")
def onnx_export(tmp_path_factory, small_checkpoint) -> Path:
    out = tmp_path_factory.mktemp("exp") / "exp"
    assert _main("export", "--checkpoint", str(small_checkpoint), "--out", str(out), "--targets", "onnx") == 0
    return out


def _copy_tree(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


def test_force_keeps_an_export_the_user_added_files_to(tmp_path, onnx_export, small_checkpoint, capsys):
    """`export --out EXP --force` deleted, with the folder, a file the user had put beside the export; `verify`
    even advised `export --force`."""
    exp = _copy_tree(onnx_export, tmp_path / "exp")
    (exp / "notes.txt").write_text("my field notes")
    before = sorted(p.name for p in exp.iterdir())
    assert _main("verify", str(exp)) == 1
    out = capsys.readouterr().out
    assert "notes.txt" in out and "export --force` to rebuild" not in out and "new --out" in out
    args = ("export", "--checkpoint", str(small_checkpoint), "--out", str(exp), "--targets", "onnx", "--force")
    assert _main(*args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "notes.txt" in err, err
    assert (exp / "notes.txt").read_text() == "my field notes" and sorted(p.name for p in exp.iterdir()) == before
    (exp / "notes.txt").unlink()  # nothing but the export's own files: replaced
    assert _main(*args) == 0 and (exp / "manifest.json").is_file()


def test_force_keeps_a_folder_a_genuine_manifest_was_copied_into(tmp_path, onnx_export, small_checkpoint, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("chapter 1")
    (mine / "manifest.json").write_bytes((onnx_export / "manifest.json").read_bytes())
    args = ("export", "--checkpoint", str(small_checkpoint), "--out", str(mine), "--targets", "onnx", "--force")
    assert _main(*args) == 2
    assert "thesis.tex" in capsys.readouterr().err
    assert (mine / "thesis.tex").read_text() == "chapter 1"


def test_force_keeps_an_export_whose_file_the_user_edited(tmp_path, onnx_export, small_checkpoint, capsys):
    exp = _copy_tree(onnx_export, tmp_path / "exp")
    (exp / "weights.npz").write_bytes(b"my own weights")
    args = ("export", "--checkpoint", str(small_checkpoint), "--out", str(exp), "--targets", "onnx", "--force")
    assert _main(*args) == 2 and "weights.npz" in capsys.readouterr().err
    assert (exp / "weights.npz").read_bytes() == b"my own weights"


def test_force_rebuilds_an_export_with_a_missing_file(tmp_path, onnx_export, small_checkpoint, capsys):
    exp = _copy_tree(onnx_export, tmp_path / "exp")
    (exp / "weights.npz").unlink()
    assert _main("verify", str(exp)) == 1 and "export --force` to rebuild" in capsys.readouterr().out
    args = ("export", "--checkpoint", str(small_checkpoint), "--out", str(exp), "--targets", "onnx", "--force")
    assert _main(*args) == 0 and _main("verify", str(exp)) == 0


def test_out_in_a_symlink_loop_or_with_a_long_name_is_one_line_exit_2(tmp_path, small_checkpoint, cli):
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    for out in (tmp_path / "a" / "exp", tmp_path / ("x" * 300)):
        res = cli("export", "--checkpoint", str(small_checkpoint), "--out", str(out), "--targets", "onnx")
        assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
        assert len(res.stderr.strip().splitlines()) == 1


def test_a_manifest_naming_a_file_over_255_bytes_is_a_manifest_error(tmp_path, onnx_export, capsys):
    exp = _copy_tree(onnx_export, tmp_path / "exp")
    manifest = json.loads((exp / "manifest.json").read_text())
    manifest["artifacts"][0]["file"] = "m" * 300 + ".onnx"
    (exp / "manifest.json").write_text(json.dumps(manifest))
    code = _main("verify", str(exp))
    captured = capsys.readouterr()
    assert code in (1, 3) and "Traceback" not in captured.err, captured
    assert _main("validate", str(exp)) == 3
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_bench_refuses_a_wrong_export_folder_before_timing(tmp_path, capsys, forbid):
    """`bench NOT_AN_EXPORT` timed for minutes before it read the folder."""
    forbid("smartposer.validation.bench.bench_runtime_ref", "smartposer.export.checkpoint.load_checkpoint")
    assert _main("bench", str(tmp_path / "nowhere"), "--out", str(tmp_path / "b")) == 3
    assert "not a folder" in capsys.readouterr().err


def test_a_crafted_weights_npz_whose_hashes_match_is_exit_3(tmp_path, onnx_export, capsys):
    """Issue 43: `validate` on an export whose weights.npz (hashes updated in the manifest) has
    `__format_version__` "one", or integer weights, exited 70; `from_export` raised a raw ValueError."""
    import io

    import numpy as np

    from smartposer.runtime_ref import SmartPoserRuntime
    from smartposer.runtime_ref.bundle import weights_digest
    from smartposer.runtime_ref.errors import BundleError
    from smartposer.runtime_ref.files import sha256_file

    for case in ("version", "int_weights"):
        exp = _copy_tree(onnx_export, tmp_path / case)
        with np.load(exp / "weights.npz", allow_pickle=False) as npz:
            fields = {k: npz[k] for k in npz.files}
        if case == "version":
            fields["__format_version__"] = np.array("one")
        else:
            name = next(k for k in fields if not k.startswith("__"))
            fields[name] = (fields[name] * 100).astype(np.int32)
            arrays = {k: v for k, v in fields.items() if not k.startswith("__")}
            fields["__weights_digest__"] = np.array(weights_digest(arrays))
        buf = io.BytesIO()
        np.savez(buf, **fields)
        (exp / "weights.npz").write_bytes(buf.getvalue())
        manifest = json.loads((exp / "manifest.json").read_text())
        manifest["weights"].update(sha256=sha256_file(exp / "weights.npz"), size_bytes=len(buf.getvalue()))
        (exp / "manifest.json").write_text(json.dumps(manifest))
        assert _main("verify", str(exp)) == 0  # the hashes match: only the reader can tell
        capsys.readouterr()
        assert _main("validate", str(exp)) == 3, case
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "weights.npz" in err, err
        with pytest.raises(BundleError):
            SmartPoserRuntime.from_export(exp)


def test_a_checkpoint_whose_meta_is_nested_1500_deep_is_exit_3(tmp_path, small_checkpoint, capsys):
    """Issue 43: a checkpoint `meta` nested 1500 deep was a RecursionError in every command that loads one."""
    import sys

    obj = torch.load(small_checkpoint, weights_only=True)
    deep: object = "leaf"
    for _ in range(1500):
        deep = {"k": deep}
    obj["meta"] = {"deep": deep}
    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(20_000)  # torch.save pickles recursively; the attacker's tool need not
    try:
        torch.save(obj, tmp_path / "deep.pt")
    finally:
        sys.setrecursionlimit(limit)
    for args in (
        ("bundle", str(tmp_path / "deep.pt"), str(tmp_path / "w.npz")),
        ("export", "--checkpoint", str(tmp_path / "deep.pt"), "--out", str(tmp_path / "e"), "--targets", "onnx"),
    ):
        assert _main(*args) == 3
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "nested deeper" in err, err
    assert not (tmp_path / "w.npz").exists() and not (tmp_path / "e").exists()
