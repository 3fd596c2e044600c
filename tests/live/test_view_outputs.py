"""Issue 27, `view` and `demo`: a page replaces only an earlier page (never the recording, never someone's
file), says when it truncates, is UTF-8 whatever the locale; replay's --speed is bounded."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from smartposer.live.viewer import PAGE_HEAD


def _main(*args: str) -> int:
    from smartposer.cli import main

    return main(list(args))


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    from smartposer.training.simulator.procedural import simulate_session

    return simulate_session(5, 20.0).save(tmp_path_factory.mktemp("view") / "rec.npz")


def test_view_never_replaces_the_recording_or_a_file_that_is_not_a_page(recording, tmp_path, capsys):
    """`view rec.npz --out rec.npz` replaced the recording with HTML; `--out thesis.txt` replaced the thesis;
    `view rec_as.html` overwrote its own input as the default output."""
    before = recording.read_bytes()
    assert _main("view", str(recording), "--out", str(recording)) == 2
    assert "is the recording itself" in capsys.readouterr().err and recording.read_bytes() == before
    thesis = tmp_path / "thesis.txt"
    thesis.write_text("chapter one")
    assert _main("view", str(recording), "--out", str(thesis)) == 2
    assert "not a viewer page" in capsys.readouterr().err and thesis.read_text() == "chapter one"
    as_html = tmp_path / "rec_as.html"
    as_html.write_bytes(before)
    assert _main("view", str(as_html)) == 2
    assert "is the recording itself" in capsys.readouterr().err and as_html.read_bytes() == before
    page = tmp_path / "page.html"
    assert _main("view", str(recording), "--out", str(page)) == 0
    assert page.read_text(encoding="utf-8").startswith(PAGE_HEAD)
    assert _main("view", str(recording), "--out", str(page)) == 0  # an earlier page of ours is replaced


def test_view_says_when_it_truncates(tmp_path, capsys, monkeypatch):
    """`view` kept the first 3000 frames of a 200 s recording without a word. The limit is lowered to 500
    frames here so that the recording past it is 30 s, not over 2 minutes."""
    from smartposer.training.simulator.procedural import simulate_session

    monkeypatch.setattr("smartposer.live.viewer.MAX_PAGE_FRAMES", 500)
    long = simulate_session(6, 30.0).save(tmp_path / "long.npz")
    assert _main("view", str(long), "--out", str(tmp_path / "long.html")) == 0
    out = capsys.readouterr().out
    assert "the first 500 of" in out and "shows the first 500" in out
    # the cut page predicts only what it shows: the same frames as the whole recording's prediction
    from smartposer.export.checkpoint import load_runtime
    from smartposer.live.viewer import page_data

    rt = load_runtime(None)
    whole, real, seen = page_data(long, rt, max_frames=10**6), rt.predict_recording, []
    monkeypatch.setattr(rt, "predict_recording", lambda frames: (seen.append(len(frames)), real(frames))[1])
    cut = page_data(long, rt)
    assert seen == [500 + rt.config.lag]  # the shown frames and the lag, no more
    assert cut["truncated"] and not whole["truncated"] and cut["frames_total"] == whole["frames_total"] > 500
    assert len(cut["pred"]) == 500 and cut["t"] == whole["t"][:500]
    # to the page's rounding (0.1 mm, 0.01 cm): the batches differ in size, so BLAS may differ in the last bit
    for key, atol in (("pred", 2e-4), ("err", 2e-2)):
        assert np.allclose(cut[key], whole[key][:500], rtol=0, atol=atol), key
    assert np.allclose(cut["dist"]["corrected"], whole["dist"]["corrected"][:500], rtol=0, atol=2e-4)
    assert '"truncated": true' in (tmp_path / "long.html").read_text(encoding="utf-8")


def test_view_of_a_non_ascii_name_under_the_c_locale(recording, tmp_path):
    """Under LC_ALL=C PYTHONUTF8=0, `view` of a non-ASCII file name exited 70 (the page in the locale's encoding)."""
    name = tmp_path / "séance_日本.npz"
    name.write_bytes(recording.read_bytes())
    env = {**os.environ, "LC_ALL": "C", "LANG": "C", "PYTHONUTF8": "0", "PYTHONCOERCECLOCALE": "0"}
    res = subprocess.run(
        [sys.executable, "-m", "smartposer.cli", "view", str(name)],
        capture_output=True,
        text=True,
        env=env,
        timeout=180,
    )
    assert res.returncode == 0, res.stderr
    page = name.with_suffix(".html").read_text(encoding="utf-8")
    assert "séance_日本.npz" in page


def test_view_on_a_full_disk_is_one_line_exit_2(recording, tmp_path, capsys, monkeypatch):
    def refuse(src, dst):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(dst))

    monkeypatch.setattr("smartposer.runtime_ref.files._rename_noreplace", refuse)
    assert _main("view", str(recording), "--out", str(tmp_path / "p.html")) == 2
    line = capsys.readouterr().err.strip()
    assert len(line.splitlines()) == 1 and "p.html" in line and "No space left" in line


def test_demo_keeps_a_user_file_of_its_names(tmp_path, capsys):
    """`demo --out DIR` overwrote same-named user files."""
    out = tmp_path / "demo"
    out.mkdir()
    (out / "demo.html").write_text("my page")
    assert _main("demo", "--out", str(out), "--no-open", "--seconds", "15") == 2
    assert (out / "demo.html").read_text() == "my page" and "not a viewer page" in capsys.readouterr().err
    assert not (out / "demo_session.npz").exists()


@pytest.mark.parametrize("speed", ["1e-20", "inf", "0", "1e9"])
def test_replay_speed_is_bounded(tmp_path, capsys, speed):
    assert _main("replay", str(tmp_path / "r.npz"), "--to", "127.0.0.1:9", "--speed", speed, "--token", "t") == 2
    assert "--speed" in capsys.readouterr().err
