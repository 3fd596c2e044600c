"""The viewer page in a real headless Chromium, and the live receiver fed over loopback."""

from __future__ import annotations

import re
import subprocess
import urllib.request

import numpy as np
import pytest

from smartposer.runtime_ref.recording import load_recording
from smartposer.runtime_ref.recording_pipeline import calibration_of, live_frames
from smartposer.training.simulator.procedural import simulate_session


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return simulate_session(3004, 30.0).save(tmp_path_factory.mktemp("rec") / "session.npz")


@pytest.mark.browser
@pytest.mark.slow
def test_viewer_plays_in_headless_chromium(chromium, repo, recording, shipped_runtime, tmp_path):
    from smartposer.live.viewer import page_data, write_page

    page = write_page(page_data(recording, shipped_runtime), tmp_path / "view.html")
    html = page.read_text()
    assert "http://" not in html and "https://" not in html, "the page must not reach the network"
    flags = ["--headless=new", "--no-sandbox", "--disable-gpu", "--enable-logging=stderr", "--v=0"]
    res = subprocess.run(
        [chromium, *flags, "--virtual-time-budget=4000", "--dump-dom", f"file://{page}#selftest"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    body = re.search(r"<body([^>]*)>", res.stdout)
    assert body, res.stderr[-2000:]
    attrs = dict(re.findall(r'data-([a-z-]+)="([^"]*)"', body.group(1)))
    assert "error" not in attrs, attrs
    assert attrs.get("status") == "ok", attrs
    assert int(attrs["played"]) > 0 and float(attrs["wrist-moved-px"]) > 1
    console_errors = [ln for ln in res.stderr.splitlines() if "CONSOLE" in ln and ("Uncaught" in ln or "Error" in ln)]
    assert not console_errors, console_errors
    artefacts = repo / ".build" / "test-artifacts"
    artefacts.mkdir(parents=True, exist_ok=True)
    shot = artefacts / "viewer.png"
    subprocess.run(
        [
            chromium,
            *flags[:3],
            "--window-size=960,660",
            "--virtual-time-budget=1500",
            f"--screenshot={shot}",
            f"file://{page}#frame=300",
        ],
        capture_output=True,
        timeout=120,
    )
    assert shot.exists() and shot.stat().st_size > 10_000


def test_live_receiver_over_loopback(recording, shipped_runtime):
    from smartposer.live.receiver import LiveServer
    from smartposer.live.replay import replay

    server = LiveServer(shipped_runtime, "127.0.0.1", 0, http_port=0).start()  # port + 1 may be a client's
    try:
        garbage = [
            b"not json\n",
            b'{"type": "phone", "t": "soon"}\n',
            b'{"type": "teleport"}\n',
            b"[1, 2]\n",
            b'{"type": "phone", "t": 0.0, "q": [0, 0, 0, 1], "a": [0, 0, 0], "phase": "live"}\n',  # backwards
            b"x" * 10_000 + b"\n",
        ]
        sent = replay(recording, "127.0.0.1", server.port, speed=200.0, token=server.token, extra_lines=garbage)
        assert server.session.drained.wait(600), "the receiver hung"  # a hang guard, not a deadline
        stats = server.session.stats()
        q = f"?token={server.token}"
        page = urllib.request.urlopen(f"http://127.0.0.1:{server.http_port}/{q}", timeout=60).read().decode()
        pose = urllib.request.urlopen(f"http://127.0.0.1:{server.http_port}/pose{q}", timeout=60).read().decode()
    finally:
        server.stop()
    assert "SmartPoser live" in page and '"joints_m"' in pose
    assert (
        stats["dropped"]["malformed"] == 4 and stats["dropped"]["oversized"] == 1 and stats["dropped"]["refused"] >= 1
    ), stats
    assert stats["lines"] == sent == stats["hello"] + stats["accepted"] + stats["dropped_total"], stats
    # the published poses are runtime_ref's offline result for the same frames; at 200 x real time the
    # receiver predicts the newest window and skips the stale ones (how many depends on the machine's load)
    rec = load_recording(recording)
    used, feats = live_frames(rec, calibration_of(rec), float(rec.calib_tpose[1]) + 1e-9)
    from smartposer.runtime_ref import StreamingPoser

    ref = StreamingPoser(shipped_runtime, rec.arm_span_m)
    want = {o.frame_index: o for o in (ref.push(f, timestamp=u.t) for f, u in zip(feats, used)) if o is not None}
    got = list(server.session.session.poses)
    assert stats["windows_due"] == len(want) > 500 and stats["poses"] + stats["skipped_windows"] == len(want), stats
    assert got and len(got) == min(stats["poses"], server.session.session.poses.maxlen)
    assert max(np.abs(g.joints_m - want[g.frame_index].joints_m).max() for g in got) < 1e-9
    assert all(g.timestamp == want[g.frame_index].timestamp for g in got)
    assert got[-1].frame_index == max(want)  # the newest window is always predicted
