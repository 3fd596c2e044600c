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
