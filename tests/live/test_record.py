"""``smartposer serve --record DIR``: every sample a session accepted, as it arrived, in a new session log per
session (header, samples with the receiver's arrival time, end line); lines the receiver dropped are not in it."""

from __future__ import annotations

import json
import socket
import time

import pytest

from smartposer.runtime_ref import SmartPoserRuntime
from smartposer.runtime_ref.session_log import read_session_log


@pytest.fixture(scope="module")
def runtime() -> SmartPoserRuntime:
    return SmartPoserRuntime.from_bundle()


def _lines(n: int) -> list[bytes]:
    out = []
    for k in range(n):
        t = 10.0 + 0.04 * k
        phase = "still" if k < 10 else "tpose" if k < 20 else "live"
        out.append(json.dumps({"type": "phone", "t": t, "q": [0, 0, 0, 1], "a": [0, 0, 0.01], "phase": phase}).encode())
        out.append(
            json.dumps({"type": "watch", "t": t + 0.01, "q": [0, 0, 0, 1], "a": [0.01, 0, 0], "phase": phase}).encode()
        )
        if k % 5 == 0:
            out.append(json.dumps({"type": "uwb", "t": t, "d": None if k % 10 else 0.5, "phase": phase}).encode())
    return out


def _session(srv, lines: list[bytes]) -> None:
    before = srv.current
    with socket.create_connection(("127.0.0.1", srv.port), timeout=5) as s:
        s.sendall(json.dumps({"type": "hello", "arm_span": 1.8, "token": srv.token}).encode() + b"\n")
        for line in lines:
            s.sendall(line + b"\n")
    deadline = time.monotonic() + 60  # a hang guard: the loop ends as soon as this session's connection is done
    while (
        srv.current is None or srv.current is before or not srv.current.done.is_set()
    ) and time.monotonic() < deadline:
        time.sleep(0.02)


def test_each_session_is_recorded_to_a_new_log(runtime, tmp_path):
    from smartposer.live.receiver import LiveServer
    from smartposer.live.recorder import SessionRecorder

    recorder = SessionRecorder(tmp_path / "rec")
    srv = LiveServer(runtime, "127.0.0.1", 0, http_port=0, recorder=recorder).start()
    try:
        samples = _lines(40)
        _session(srv, samples[:30] + [b"not json", b'{"type": "phone"}'] + samples[30:])
        _session(srv, samples[:12])
    finally:
        srv.stop()
        recorder.close()
    assert len(recorder.written) == 2 and len(set(recorder.written)) == 2
    first, second = (read_session_log(p) for p in recorder.written)
    assert first.complete and first.header["arm_span"] == 1.8 and first.header["recorder"] == "smartposer serve"
    assert first.samples == len(samples) and not first.dropped  # the two bad lines were dropped by the receiver
    assert first.phone.t.tolist() == [10.0 + 0.04 * k for k in range(40)]
    assert (first.phone.rx[1:] >= first.phone.rx[:-1]).all() and first.uwb.distance_m[0] == 0.5
    assert second.complete and second.samples == 12


def test_record_must_be_a_folder(cli, tmp_path):
    f = tmp_path / "file"
    f.write_text("mine")
    r = cli("serve", "--record", str(f), "--port", "9")
    assert r.returncode == 2 and "not a folder" in r.stderr and f.read_text() == "mine"
