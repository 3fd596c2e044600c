"""Live sessions that hold under load and attack (issue 28), each defect through the command line: the token
honoured, a finished session that frees its slot, no lock-out by idle or garbage connections, the HTTP cap
at accept, every line counted, calibration that survives an outlier and a failed phase, real time with a
slowed model (counts, never deadlines), IPv6, and the token from the environment."""

from __future__ import annotations

import json
import socket
import struct
import threading

import numpy as np
import pytest

from smartposer.runtime_ref import SmartPoserRuntime
from smartposer.runtime_ref.live_session import MAX_PENDING

TOKEN = "the-phone's-token-1234"


def _connect(served) -> socket.socket:
    return socket.create_connection((served.host, served.port), timeout=30)


def _closed(sock: socket.socket) -> bool:
    """True once the receiver has closed ``sock`` (EOF or reset); waits at most the socket's timeout."""
    try:
        while sock.recv(4096):
            pass
        return True
    except ConnectionResetError:
        return True
    except TimeoutError:
        return False


def _replay(cli, served, recording, speed: float = 20.0, **env):
    return cli(
        "replay",
        str(recording),
        "--to",
        served.to,
        "--speed",
        str(speed),
        env={"SMARTPOSER_TOKEN": served.token, **env},
    )


def _sent(res) -> int:
    assert res.returncode == 0, res.stderr
    return int(res.stdout.split()[1])


def _ended(n: int | None = None):
    """A /stats condition: the session has read ``n`` lines (if given) and made its last prediction."""

    def cond(st: dict) -> bool:
        s = st["session"]
        return bool(s) and (n is None or s["lines"] == n) and not s["predicting"]

    return cond


def _balanced(session: dict) -> bool:
    return session["lines"] == session["hello"] + session["accepted"] + session["dropped_total"]


def test_serve_honours_the_token_option_and_the_environment(cli, serve, recording_file, hello):
    served = serve("--token", TOKEN)
    assert served.token == TOKEN
    out = "\n".join(served.printed)
    assert "SMARTPOSER_TOKEN=" in out and "replay --token" not in out  # the hint prefers the environment
    s = _connect(served)
    s.sendall(hello(TOKEN))
    stats = served.wait_for(lambda st: st["session"] and st["session"]["hello"] == 1, "the phone's hello accepted")
    assert stats["refused"] == {}
    s.close()

    env_served = serve(env={"SMARTPOSER_TOKEN": TOKEN + "-env"})
    assert env_served.token == TOKEN + "-env"
    n = _sent(_replay(cli, env_served, recording_file))
    stats = env_served.wait_for(lambda st: st["session"] and not st["session"]["predicting"], "the session ends")
    assert stats["session"]["lines"] == n and stats["session"]["hello"] == 1 and stats["refused"] == {}
    short = serve("--token", "T")
    assert short.token == "T" and any(ln.startswith("note:") for ln in short.printed)


def test_a_made_token_never_reads_as_an_option():
    # a token that begins with '-' cannot follow --token on the command line (argparse reads it as an option);
    # URL-safe base64 began with '-' once in 64 and failed CI so
    from smartposer.live.receiver import new_token

    tokens = [new_token() for _ in range(2000)]
    assert not [t for t in tokens if t.startswith("-")]
    assert len(set(tokens)) == len(tokens) and all(len(t) == 32 for t in tokens)


def test_replay_takes_the_token_from_the_environment_and_discourages_the_option(cli, serve, recording_file):
    served = serve()
    res = cli("replay", str(recording_file), "--to", served.to, "--speed", "40", "--token", served.token)
    assert res.returncode == 0 and "SMARTPOSER_TOKEN" in res.stderr and "ps" in res.stderr, res.stderr
    res = cli("replay", str(recording_file), "--to", served.to, env={"SMARTPOSER_TOKEN": ""})
    assert res.returncode == 2 and "set SMARTPOSER_TOKEN" in res.stderr and "--token" not in res.stderr


def test_a_finished_session_frees_its_slot_even_while_the_model_is_behind(cli, serve, recording_file, hello):
    served = serve(slowed=True)  # no prediction finishes until the gate opens
    s = _connect(served)
    s.sendall(hello(served.token))
    served.wait_for(lambda st: st["session"] and st["session"]["hello"] == 1, "hello taken")
    s.close()
    served.wait_for(lambda st: not st["session"]["active"], "the session ends when its sender disconnects")
    n = _sent(_replay(cli, served, recording_file, speed=50))  # a sender whose model work is far behind...
    first = served.wait_for(lambda st: st["session"]["lines"] == n and not st["session"]["active"], "the replay ends")
    assert first["session"]["predicting"]  # ...the model still stuck on its first window
    n2 = _sent(_replay(cli, served, recording_file, speed=50))  # ...does not block the next one
    stats = served.wait_for(lambda st: st["session"]["lines"] == n2 and not st["session"]["active"], "the second ends")
    assert stats["refused"].get("busy", 0) == 0, stats
    served.open_gate()
    stats = served.wait_for(lambda st: not st["session"]["predicting"], "predictions drained")
    assert _balanced(stats["session"])


def test_idle_and_garbage_connections_never_keep_the_phone_out(cli, serve, recording_file):
    from smartposer.live.receiver import MAX_CONNECTIONS

    served = serve()
    silent = [_connect(served) for _ in range(MAX_CONNECTIONS)]
    blank = [_connect(served) for _ in range(MAX_CONNECTIONS)]
    for s in blank:
        s.sendall(b"\n")
    drip = _connect(served)
    drip.sendall(b'{"type": "hel')  # a hello that never ends
    garbage = _connect(served)
    garbage.sendall(bytes(range(256)) * 40 + b"\n")
    for s in blank + [garbage]:
        assert _closed(s), "a connection without a hello as its first line is closed at once"
    n = _sent(_replay(cli, served, recording_file, speed=40))  # the phone gets in at once
    stats = served.wait_for(_ended(n), "the phone's session")
    assert stats["session"]["hello"] == 1 and stats["session"]["lines"] == n and "busy" not in stats["refused"], stats
    for s in silent + [drip]:  # no slot held: evicted by newer ones, or closed at the hello deadline
        s.settimeout(120)
        assert _closed(s)
    refused = served.stats()["refused"]  # each intruder counted once, by the reason it was closed
    assert sum(refused.get(k, 0) for k in ("no_hello", "evicted", "hello_timeout")) == 2 * MAX_CONNECTIONS + 2, refused
    assert refused["no_hello"] >= 1 and set(refused) <= {"no_hello", "evicted", "hello_timeout"}, refused


def test_http_connections_are_capped_at_accept_and_early_hang_ups_print_nothing(serve):
    from smartposer.live.receiver import MAX_THREADS

    served = serve()
    before = served.threads()
    slow = []
    for _ in range(300):  # slow clients: a request line, then nothing
        s = socket.create_connection((served.host, served.http_port), timeout=30)
        s.sendall(b"GET /stats HTTP/1.1\r\n")
        slow.append(s)
    assert served.stats()["session"] is None  # the page still answers
    assert served.threads() <= before + MAX_THREADS + 2, served.threads()
    refused = served.stats()["refused"]
    assert refused.get("http_evicted", 0) + refused.get("http_too_many_connections", 0) >= 300 - MAX_THREADS, refused
    for s in slow:
        s.close()
    for _ in range(20):  # hang up before the answer (a reset): the receiver's write fails
        s = socket.create_connection((served.host, served.http_port), timeout=30)
        s.sendall(f"GET /?token={served.token} HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n".encode())
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        s.close()
    assert served.get("/")[0] == 200
    out = served.stop()
    assert "Traceback" not in out and "BrokenPipe" not in out and "ConnectionReset" not in out, out[-3000:]


def test_every_line_is_counted_once_whatever_its_encoding(serve, hello):
    served = serve()
    lone = json.dumps({"type": "hello", "arm_span": 1.7, "token": "\ud800"}).encode() + b"\n"  # ASCII "\\ud800"
    s = _connect(served)
    s.sendall(lone)
    assert _closed(s)
    assert served.stats()["refused"] == {"no_hello": 1}
    s = _connect(served)
    lines = [
        hello(served.token),
        lone,
        b"\n",
        b"\r\n",
        b"\xff\xfe\n",
        b'{"type": "phone", "t": "\xed\xa0\x80"}\n',
        b'{"type": "uwb", "t": 1.0, "d": 0.5, "phase": "still"}\n',
    ]
    s.sendall(b"".join(lines))
    stats = served.wait_for(lambda st: st["session"] and st["session"]["lines"] == len(lines), "every line read")
    session = stats["session"]
    assert _balanced(session) and session["dropped"] == {"malformed": 3, "blank": 2}, session
    s.close()
    assert "Traceback" not in served.stop()


def _outlier_recording(recording_file, tmp_path):
    data = dict(np.load(recording_file))
    still = np.flatnonzero((data["phone_t"] >= data["calib_still"][0]) & (data["phone_t"] <= data["calib_still"][1]))
    q = data["phone_quat"].copy()
    q[still[len(still) // 2]] = [np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)]  # 90 degrees off, a valid quaternion
    data["phone_quat"] = q
    path = tmp_path / "outlier.npz"
    np.savez(path, **data)
    return path


def test_one_still_phase_outlier_does_not_stop_the_session(cli, serve, recording_file, tmp_path):
    served = serve()
    n = _sent(_replay(cli, served, _outlier_recording(recording_file, tmp_path), speed=10))
    stats = served.wait_for(_ended(n), "the session ends")
    session = stats["session"]
    assert session["calibrations_failed"] == 0 and session["calibration_outliers"] == {"still_phone": 1}, session
    assert session["poses"] > 0 and _balanced(session)


def test_a_failed_calibration_phase_can_be_repeated(serve, recording_file, hello):
    from smartposer.live.wire import event_line
    from smartposer.runtime_ref.recording import load_recording
    from smartposer.runtime_ref.recording_pipeline import recording_events

    events = recording_events(load_recording(recording_file))
    calib = [e for e in events if e.phase in ("still", "tpose")]
    live = [e for e in events if e.phase == "live"]
    rng = np.random.default_rng(0)

    def moved(e):  # the still phase, but the phone was shaken: every sample somewhere else
        if e.phase != "still" or e.kind != "phone":
            return event_line(e)
        q = rng.normal(size=4)
        msg = {"type": "phone", "t": e.t, "q": (q / np.linalg.norm(q)).tolist(), "a": [0, 0, 0], "phase": "still"}
        return json.dumps(msg).encode() + b"\n"

    served = serve()
    s = _connect(served)
    s.sendall(hello(served.token) + b"".join(moved(e) for e in calib) + b"".join(event_line(e) for e in live[:150]))
    first_lines = 1 + len(calib) + 150
    stats = served.wait_for(lambda st: st["session"] and st["session"]["lines"] == first_lines, "the first try")
    first = stats["session"]
    assert first["calibrations_failed"] == 1 and "side-by-side" in first["calibration_error"] and first["poses"] == 0
    s.sendall(b"".join(event_line(e) for e in calib) + b"".join(event_line(e) for e in live[150:]))  # the phases again
    s.close()
    total = 1 + 2 * len(calib) + len(live)
    stats = served.wait_for(_ended(total), "the second try")
    session = stats["session"]
    assert session["calibrations_failed"] == 1 and session["calibration_error"] is None, session
    assert session["poses"] > 0, session
    assert _balanced(session)


def test_a_slowed_model_predicts_the_newest_window_and_counts_the_skipped(cli, serve, recording_file):
    served = serve(slowed=True)
    n = _sent(_replay(cli, served, recording_file, speed=50))
    served.wait_for(lambda st: st["session"]["lines"] == n and not st["session"]["active"], "every line read")
    served.open_gate()
    session = served.wait_for(lambda st: not st["session"]["predicting"], "predictions drained")["session"]
    # the model was stuck on one batch while the rest came in: it then predicts only the newest (a batch holds
    # at most MAX_PENDING windows, all fresh when it was taken)
    assert session["windows_due"] > 300 and session["poses"] <= 2 * MAX_PENDING, session
    assert session["windows_due"] == session["poses"] + session["skipped_windows"], session
    latency = session["latency"]
    assert latency["n"] == session["poses"] and latency["p99_s"] >= latency["p50_s"] > 0
    pose = json.loads(served.get("/pose")[1])["pose"]
    assert pose["t"] >= float(np.load(recording_file)["phone_t"][-1]) - 0.5  # the newest frame, not a stale one


def test_ipv6_works_and_an_empty_host_is_refused(cli, serve, recording_file):
    res = cli("serve", "--host", "")
    assert res.returncode == 2 and "0.0.0.0" in res.stderr and "Traceback" not in res.stderr
    res = cli("replay", str(recording_file), "--to", "::1:9000", env={"SMARTPOSER_TOKEN": "x"})
    assert res.returncode == 2 and "brackets" in res.stderr
    res = cli("serve", "--host", "192.0.2.1", "--port", "9")  # TEST-NET-1: not an address of this machine
    assert res.returncode == 2 and "cannot listen" in res.stderr and "Traceback" not in res.stderr
    try:
        socket.socket(socket.AF_INET6).bind(("::1", 0))
    except OSError:
        pytest.skip("no IPv6 loopback here")
    served = serve(host="::1")
    assert any(ln.startswith(f"samples: tcp://[::1]:{served.port}") for ln in served.printed), served.printed
    assert f"http://[::1]:{served.http_port}/" in served.printed[-1]
    n = _sent(_replay(cli, served, recording_file, speed=40))
    stats = served.wait_for(_ended(n), "v6 session")
    assert stats["session"]["poses"] > 0


# -- the classes' side of the same rules, where the CLI cannot reach ----------------------------------------
class GatedRuntime:
    """A deliberately slowed model: each prediction waits for ``gate``, and records its window's index."""

    def __init__(self, runtime, gate: threading.Event) -> None:
        self.inner, self.gate, self.config = runtime, gate, runtime.config
        self.started = threading.Event()

    def predict_at_output(self, windows, check=True):
        self.started.set()
        assert self.gate.wait(120)
        return self.inner.predict_at_output(windows, check=check)


def test_realtime_session_predicts_only_the_newest_window_with_an_injected_clock(recording_file):
    from smartposer.runtime_ref.live_session import SmartPoserSession
    from smartposer.runtime_ref.recording import load_recording
    from smartposer.runtime_ref.recording_pipeline import recording_events

    rec = load_recording(recording_file)
    now = [0.0]
    gate = threading.Event()
    rt = GatedRuntime(SmartPoserRuntime.from_bundle(), gate)
    sess = SmartPoserSession(rt, rec.arm_span_m, realtime=True, clock=lambda: now[0])
    sync = SmartPoserSession(SmartPoserRuntime.from_bundle(), rec.arm_span_m)
    poses: list = []
    worker = None
    for e in recording_events(rec):
        now[0] += 0.01
        assert sess.push(e.kind, e.t, e.quat, e.acc_g, e.distance_m, e.phase) == []  # never runs the model
        sync.push(e.kind, e.t, e.quat, e.acc_g, e.distance_m, e.phase)
        if worker is None and sess.has_pending:
            worker = threading.Thread(target=lambda: poses.append(sess.predict_pending()))
            worker.start()
            assert rt.started.wait(60)  # stuck on the first window while everything else arrives
    sess.finish()
    sync.finish()
    now[0] += 0.5
    gate.set()
    worker.join(60)
    poses.append(sess.predict_pending())
    assert sess.predict_pending() is None
    s = sess.stats
    assert s.windows_due == sync.stats.poses == s.poses + s.skipped_windows and s.poses == 2
    assert poses[-1].frame_index == sync.poses[-1].frame_index  # the newest window
    np.testing.assert_allclose(poses[-1].joints_m, sync.poses[-1].joints_m, atol=1e-12)
    assert s.latency()["n"] == 2 and s.latency()["p99_s"] > 0.5  # arrival to pose, on the injected clock


def test_calibration_rejects_outliers_and_fails_only_when_the_device_moved():
    from smartposer.runtime_ref.calibration import calibrate
    from smartposer.runtime_ref.errors import CalibrationError

    n = 40
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    clean = calibrate(q, np.zeros((n, 3)), q, np.zeros((n, 3)), q, q)
    bad_q, bad_a = q.copy(), np.zeros((n, 3))
    bad_q[3] = [np.sqrt(0.5), 0, 0, np.sqrt(0.5)]
    bad_a[7] = [3.0, 0, 0]
    outliers: dict = {}
    got = calibrate(bad_q, bad_a, q, np.zeros((n, 3)), bad_q, q, outliers=outliers)
    assert outliers == {"still_phone": 2, "still_watch": 0, "tpose_phone": 1, "tpose_watch": 0}
    for k in clean.__dataclass_fields__:
        np.testing.assert_allclose(getattr(got, k), getattr(clean, k), atol=1e-12, err_msg=k)
    shaken = bad_q.copy()
    shaken[: n // 3] = [np.sqrt(0.5), 0, 0, np.sqrt(0.5)]
    with pytest.raises(CalibrationError, match="moved during the side-by-side") as info:
        calibrate(shaken, np.zeros((n, 3)), q, np.zeros((n, 3)), q, q)
    assert info.value.phase == "still"


#: a connect flood as an unauthenticated peer on the same machine makes one: non-blocking connects as fast as
#: one process can (tens of thousands a second), to the sample port and the page's, never sending a byte;
#: at most ``window`` of its own sockets open at once. Self-stopping: when its stdin closes (the test ends,
#: or dies), or after ``guard`` seconds whatever happens. Prints its count of connects when it stops.
FLOODER = """
import os, socket, sys, threading, time
host, ports, window, guard = sys.argv[1], [int(p) for p in sys.argv[2].split(",")], 4000, float(sys.argv[3])
stop = threading.Event()
threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
print("flooding", flush=True)
opened, n, end = [], 0, time.monotonic() + guard
while not stop.is_set() and time.monotonic() < end:
    for port in ports:
        s = socket.socket()
        s.setblocking(False)
        s.connect_ex((host, port))
        opened.append(s)
        n += 1
    if len(opened) > window:
        for s in opened[:1000]:
            s.close()
        del opened[:1000]
print(n, flush=True)
"""


def test_a_connect_flood_does_not_keep_the_phone_or_the_page_out(serve, recording_file, cli, repo):
    """Issue 43: a connect flood (about 30k/s) from a peer without the token timed out 3 of 5 phone connections
    and 3 of 4 page polls. Silent connections now wait thread-less in the accept loop and a connection is
    admitted the moment its hello arrives: a session replayed at 25 Hz under the flood gets at least 90 % of
    the poses the same session gets alone (counted, never timed)."""
    import subprocess
    import sys

    from smartposer.runtime_ref.live_session import SmartPoserSession
    from smartposer.runtime_ref.recording import load_recording
    from smartposer.runtime_ref.recording_pipeline import recording_events

    rec = load_recording(recording_file)
    alone = SmartPoserSession(SmartPoserRuntime.from_bundle(dtype="float32"), rec.arm_span_m)
    for e in recording_events(rec):
        alone.push(e.kind, e.t, e.quat, e.acc_g, e.distance_m, e.phase)
    alone.finish()
    expected = alone.stats.poses
    assert expected > 200

    served = serve()
    flood = subprocess.Popen(
        [sys.executable, "-c", FLOODER, served.host, f"{served.port},{served.http_port}", "300"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert flood.stdout.readline().strip() == "flooding"
        polls: list[int] = []

        def poll_page() -> None:  # the page's polls, while the phone streams
            for _ in range(4):
                polls.append(served.get("/pose")[0])

        poller = threading.Thread(target=poll_page)
        poller.start()
        res = _replay(cli, served, recording_file, speed=1.0)  # real time: 25 Hz
        poller.join()
        n = _sent(res)
        stats = served.wait_for(_ended(n), "the phone's session under the flood")
    finally:
        flood.stdin.close()  # the flooder stops
        connects = int(flood.stdout.read().split()[-1])
        flood.wait(60)
    session = stats["session"]
    print(f"flood: {connects} connects; {session['poses']} poses of {expected} alone; refused {stats['refused']}")
    assert connects > 10_000, connects  # a flood indeed
    assert session["hello"] == 1 and session["lines"] == n, session
    assert session["poses"] >= 0.9 * expected, (session["poses"], expected, stats["refused"])
    assert polls == [200] * 4, polls
    refused = stats["refused"]
    assert sum(refused.get(k, 0) for k in ("evicted", "http_evicted", "no_hello")) > 0, refused  # the flood's
    assert "bad_token" not in refused and "busy" not in refused, refused  # ...each counted once, by its reason


def test_an_evicted_page_client_is_counted_once_and_the_page_runs_only_its_own_script(tmp_path):
    """Issue 43: each evicted HTTP client was counted twice (`http_evicted` and `bad_token`); the page's CSP was
    `script-src 'unsafe-inline'` where the docs say only its own script."""
    import base64
    import hashlib
    import urllib.request

    from smartposer.live import receiver
    from smartposer.live.receiver import LIVE_PAGE, LiveServer

    srv = LiveServer(SmartPoserRuntime.from_bundle(), "127.0.0.1", 0, http_port=0)
    pairs = [socket.socketpair() for _ in range(receiver.MAX_CONNECTIONS + 1)]
    try:
        oldest, peer = pairs[0]
        peer.sendall(b"GET /pose?token=wrong HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")  # read after its eviction
        for a, _ in pairs:
            assert srv.http_slots.admit(a)
        assert srv.http_slots.evicted(oldest) and srv.refused["http_evicted"] == 1
        srv.http.RequestHandlerClass(oldest, ("127.0.0.1", 1), srv.http)
        assert dict(srv.refused) == {"http_evicted": 1}
    finally:
        for a, b in pairs:
            a.close()
            b.close()
        srv.http.server_close()
        srv.tcp.server_close()
    srv = LiveServer(SmartPoserRuntime.from_bundle(), "127.0.0.1", 0, http_port=0).start()
    try:
        with urllib.request.urlopen(srv.page_url, timeout=30) as r:
            csp, page = r.headers["Content-Security-Policy"], r.read().decode()
    finally:
        srv.stop()
    script = page.split("<script>", 1)[1].split("</script>", 1)[0]
    digest = base64.b64encode(hashlib.sha256(script.encode()).digest()).decode()
    policy = dict(part.strip().split(" ", 1) for part in csp.split(";"))
    assert policy["script-src"] == f"'sha256-{digest}'" and page == LIVE_PAGE, csp
