"""Issue 27: `fixtures DIR` overwrote same-named user files without --force; it now replaces only a fixture it
wrote before (a JSON object with that fixture's fields), all checked before the first is written."""

from __future__ import annotations

import json


def test_fixtures_keep_a_user_file_of_a_fixture_name(tmp_path, capsys):
    from smartposer.cli import main

    out = tmp_path / "fx"
    out.mkdir()
    (out / "layout.json").write_text(json.dumps({"my": "own layout notes"}))
    assert main(["fixtures", str(out), "--no-coreml"]) == 2
    assert "not a fixture layout.json" in capsys.readouterr().err
    assert json.loads((out / "layout.json").read_text()) == {"my": "own layout notes"}
    assert sorted(p.name for p in out.iterdir()) == ["layout.json"]  # nothing else written either
    (out / "layout.json").unlink()
    assert main(["fixtures", str(out), "--no-coreml"]) == 0
    assert main(["fixtures", str(out), "--no-coreml"]) == 0  # its own earlier fixtures are replaced


def test_fixtures_check_every_name_before_any_work(tmp_path, capsys, forbid):
    """Issue 43: `fixtures` checked session_log.jsonl and session_log.json only after writing the others."""
    forbid("smartposer.export.checkpoint.load_checkpoint")
    for name in ("session_log.jsonl", "session_log.json"):
        out = tmp_path / name.replace(".", "_")
        out.mkdir()
        (out / name).write_text("my own log")
        assert main_(["fixtures", str(out), "--no-coreml"]) == 2
        assert f"fixture {name}" in capsys.readouterr().err
        assert sorted(p.name for p in out.iterdir()) == [name] and (out / name).read_text() == "my own log"


def test_fixtures_coreml_keeps_a_package_holding_a_user_file(tmp_path, capsys, forbid):
    """Issue 43: `fixtures OUT --coreml` deleted any SmartPoserStreaming*.mlpackage with a Manifest.json in it,
    user files included, and before converting."""
    forbid("smartposer.export.checkpoint.load_checkpoint")
    out = tmp_path / "fx"
    pkg = out / "SmartPoserStreaming.mlpackage"
    pkg.mkdir(parents=True)
    (pkg / "Manifest.json").write_text(json.dumps({"itemInfoEntries": {}}))
    (pkg / "my_notes.txt").write_text("precious")
    assert main_(["fixtures", str(out), "--coreml"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "my_notes.txt" in err, err
    assert (pkg / "my_notes.txt").read_text() == "precious"
    assert sorted(p.name for p in out.iterdir()) == ["SmartPoserStreaming.mlpackage"]


def test_a_package_of_ours_is_recognised_and_replaced_only_whole(tmp_path):
    """What `fixtures --coreml` accepts to replace is exactly what coremltools writes; a SIGTERM during the
    build keeps the old package (the new one is built beside it and swapped in at the end)."""
    import pytest

    from smartposer.ios_bridge.fixtures import check_our_mlpackage
    from smartposer.runtime_ref.errors import UsageError
    from smartposer.runtime_ref.files import atomic_dir

    pkg = tmp_path / "SmartPoserStreaming.mlpackage"
    (pkg / "Data" / "com.apple.CoreML" / "weights").mkdir(parents=True)
    (pkg / "Manifest.json").write_text(json.dumps({"fileFormatVersion": "1.0.0", "itemInfoEntries": {}}))
    (pkg / "Data" / "com.apple.CoreML" / "model.mlmodel").write_bytes(b"model")
    (pkg / "Data" / "com.apple.CoreML" / "weights" / "weight.bin").write_bytes(b"w")
    check_our_mlpackage(pkg)

    def interrupted(tmp):
        (tmp / "Manifest.json").write_text("{}")
        raise KeyboardInterrupt("terminated (SIGTERM)")

    with pytest.raises(KeyboardInterrupt):
        atomic_dir(pkg, interrupted, force=True, replaces=check_our_mlpackage)
    assert (pkg / "Data" / "com.apple.CoreML" / "model.mlmodel").read_bytes() == b"model"
    assert sorted(p.name for p in tmp_path.iterdir()) == [pkg.name]
    (pkg / "Manifest.json").write_text(json.dumps({"name": "not a package manifest"}))
    with pytest.raises(UsageError, match="Manifest.json"):
        check_our_mlpackage(pkg)


def main_(argv):
    from smartposer.cli import main

    return main(argv)
