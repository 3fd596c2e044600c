"""Issue 27, `validate` and `bench` outputs: their fixed names (parity.json/md, bench.json/png) are never written
through a link or over a file that is not an earlier report, and that is known before any work."""

from __future__ import annotations

import json

import pytest


def _main(*args: str) -> int:
    from smartposer.cli import main

    return main(list(args))


def test_validate_refuses_a_linked_or_foreign_report_before_any_work(tiny_export, tmp_path, capsys, forbid):
    """`verify` passed an export whose parity.md was a symlink; `validate` then failed late."""
    forbid(  # the checks' first step
        "smartposer.validation.validate.load_bundle", why="validate loaded the weights before refusing the report"
    )
    victim = tmp_path / "victim.md"
    victim.write_text("precious")
    (tiny_export / "parity.md").symlink_to(victim)
    assert _main("validate", str(tiny_export)) == 3
    assert "parity.md" in capsys.readouterr().err and victim.read_text() == "precious"
    (tiny_export / "parity.md").unlink()
    (tiny_export / "parity.json").write_text(json.dumps({"my": "notes"}))
    assert _main("validate", str(tiny_export)) == 2
    assert "not a parity report" in capsys.readouterr().err
    assert json.loads((tiny_export / "parity.json").read_text()) == {"my": "notes"}


def test_bench_refuses_a_link_at_bench_json_before_timing(tmp_path, capsys):
    """`bench` wrote bench.json through a symlink planted there, onto the link's target."""
    victim = tmp_path / "victim"
    victim.write_text("precious")
    out = tmp_path / "b"
    out.mkdir()
    (out / "bench.json").symlink_to(victim)
    assert _main("bench", "--out", str(out), "--steps", "1", "--warmup", "0", "--recording-frames", "0") == 2
    assert "symbolic link" in capsys.readouterr().err and victim.read_text() == "precious"


@pytest.mark.parametrize("args", [("--recording-frames", "100000000000"), ("--steps", "10000000000")])
def test_bench_numbers_are_bounded(capsys, args):
    assert _main("bench", *args) == 2
    assert args[0] in capsys.readouterr().err
