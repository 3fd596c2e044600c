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


def test_the_hellos_bone_lengths_are_in_the_log_header(runtime, tmp_path):
    """Issue 43: `serve --record` dropped the hello's upper_arm / forearm from the log header."""
    from smartposer.live.receiver import LiveServer
    from smartposer.live.recorder import SessionRecorder

    recorder = SessionRecorder(tmp_path / "rec")
    srv = LiveServer(runtime, "127.0.0.1", 0, http_port=0, recorder=recorder).start()
    try:
        before = srv.current
        with socket.create_connection(("127.0.0.1", srv.port), timeout=5) as s:
            hello = {"type": "hello", "arm_span": 1.8, "upper_arm": 0.31, "forearm": 0.27, "token": srv.token}
            s.sendall(json.dumps(hello).encode() + b"\n")
            for line in _lines(12):
                s.sendall(line + b"\n")
        deadline = time.monotonic() + 60  # a hang guard only
        while (srv.current is None or srv.current is before or not srv.current.done.is_set()) and (
            time.monotonic() < deadline
        ):
            time.sleep(0.02)
    finally:
        srv.stop()
        recorder.close()
    (path,) = recorder.written
    header = read_session_log(path).header
    assert header["upper_arm"] == 0.31 and header["forearm"] == 0.27


def test_an_interrupted_serve_record_names_its_logs(serve, tmp_path, hello):
    """Issue 43: `serve --record` said "nothing was written" after listing the logs it had written."""
    rec = tmp_path / "rec"
    served = serve("--record", str(rec))
    with socket.create_connection(("127.0.0.1", served.port), timeout=30) as s:
        s.sendall(hello(served.token))
        for line in _lines(12):
            s.sendall(line + b"\n")
    served.wait_for(
        lambda st: (st.get("session") or {}).get("accepted", 0) >= 12 and not st["session"]["active"],
        "the session ended",
    )
    out = served.stop()
    (log,) = rec.glob("*.jsonl")
    assert "nothing was written" not in out and log.name in out.split("recorded", 1)[-1], out
    assert served.proc.returncode == 130


def test_serve_notes_tell_the_truth_about_the_token(serve):
    """Issue 43: serve's note said "22 random characters" for a 32-hex token; `serve --token T` left T in the
    process list without the note replay prints."""
    from smartposer.cli.live_cmds import DEFAULT_TOKEN_CHARS
    from smartposer.live.receiver import new_token

    assert len(new_token()) == DEFAULT_TOKEN_CHARS
    out = serve("--token", "short").stop()
    assert f"{DEFAULT_TOKEN_CHARS} random hexadecimal characters" in out and "22 random" not in out
    assert "--token is visible to every user" in out
