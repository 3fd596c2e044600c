"""Hostile and careless input: nothing lost, nothing read outside an export, no exit 70, a live session no one
can crash or take over. Each test names the finding it guards (the hostile-input issue's numbering)."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import urllib.error
import urllib.request
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smartposer.runtime_ref.errors import ManifestError, RecordingError, UsageError
from smartposer.runtime_ref.files import OWNER_FILE, atomic_dir
from smartposer.runtime_ref.manifest import MANIFEST_FILENAME, verified_path, verify


def _rewrite(folder: Path, change) -> None:
    data = json.loads((folder / MANIFEST_FILENAME).read_text())
    change(data)
    (folder / MANIFEST_FILENAME).write_text(json.dumps(data))


# -- 1, 2: --force and interrupted exports --------------------------------------------------------------
def test_force_replaces_only_an_empty_folder_or_an_export(cli, tmp_path, monkeypatch):
    from smartposer.export.pipeline import check_output

    mine = tmp_path / "u"
    (mine / "sub").mkdir(parents=True)
    (mine / "thesis.txt").write_text("x")
    with pytest.raises(UsageError, match="not a SmartPoser export"):
        check_output(mine, force=True)
    assert (mine / "thesis.txt").read_text() == "x" and (mine / "sub").is_dir()
    monkeypatch.chdir(mine)
    with pytest.raises(UsageError, match="working directory"):
        check_output(Path("."), force=True)
    with pytest.raises(UsageError, match="working directory"):
        check_output(Path(".."), force=True)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert check_output(empty, force=True) == empty
    res = cli("export", "--out", str(mine), "--targets", "onnx", "--force", cwd=tmp_path)
    assert res.returncode == 2 and "not a SmartPoser export" in res.stderr and "Traceback" not in res.stderr
    assert (mine / "thesis.txt").exists()


def test_sigterm_cleans_up_and_a_killed_runs_leftovers_are_removed(tmp_path):
    out = tmp_path / "out"
    code = (
        "import time, sys; from pathlib import Path; from smartposer.runtime_ref.files import atomic_dir\n"
        "def build(folder):\n    (folder / 'part').write_text('x'); print('building', flush=True); time.sleep(60)\n"
        f"atomic_dir(Path({str(out)!r}), build)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "building"
    assert list(tmp_path.glob(".tmp-out-*")), "the build folder exists while building"
    proc.send_signal(signal.SIGTERM)
    proc.wait(30)
    assert proc.returncode != 0 and not list(tmp_path.glob(".tmp-out-*")) and not out.exists()
    # a SIGKILLed run's folder carries its (dead) pid: the next build to the same place removes it
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / ".tmp-out-stale"
    stale.mkdir()
    (stale / OWNER_FILE).write_text(str(dead.pid))
    foreign = tmp_path / ".tmp-out-notours"  # no owner file: never touched
    foreign.mkdir()
    atomic_dir(out, lambda f: (f / "a").write_text("ok"))
    assert (out / "a").read_text() == "ok" and not stale.exists() and foreign.exists()


# -- 3, 4: reads outside the export, emptied manifests ----------------------------------------------------
def test_manifest_entries_must_be_regular_files_inside_the_folder(tiny_export, tmp_path):
    outside = tmp_path / "outside.bin"
    outside.write_bytes(b"secret")
    from smartposer.runtime_ref.files import tree_sha256

    for name in (str(outside), "../outside.bin", "sub/x", ".hidden"):
        _rewrite(
            tiny_export, lambda d, n=name: d["artifacts"][0].update(file=n, sha256=tree_sha256(outside), size_bytes=6)
        )
        assert any("plain file name" in p.problem for p in verify(tiny_export)), name
        with pytest.raises(ManifestError, match="plain file name"):
            verified_path(tiny_export, name)
    # weights.npz replaced by a symlink to another file, size and hash "fixed" in the manifest
    other = tmp_path / "other.npz"
    other.write_bytes((tiny_export / "weights.npz").read_bytes())
    (tiny_export / "weights.npz").unlink()
    (tiny_export / "weights.npz").symlink_to(other)
    problems = {p.file: p.problem for p in verify(tiny_export)}
    assert "symbolic link" in problems["weights.npz"]
    with pytest.raises(ManifestError, match="symbolic link"):
        verified_path(tiny_export, "weights.npz")


def test_a_manifest_that_names_no_model_is_invalid_and_unlisted_files_are_reported(cli, tiny_export):
    (tiny_export / "notes.txt").write_text("left here")
    assert {p.file: p.problem for p in verify(tiny_export)}[
        "notes.txt"
    ] == "in the folder but not listed in the manifest"
    _rewrite(tiny_export, lambda d: d.update(artifacts=[], weights=None))
    with pytest.raises(ManifestError, match="at least one model file"):
        verify(tiny_export)
    res = cli("verify", str(tiny_export))
    assert res.returncode == 3 and "at least one model file" in res.stderr


# -- 5, 6: small files that force huge memory; exit 70 from user input -----------------------------------
def test_a_small_npz_declaring_a_huge_array_is_refused_before_loading(cli, tmp_path):
    path = tmp_path / "bomb.npz"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:  # level 1: 2 s, not 7
        with zf.open("phone_t.npy", "w", force_zip64=True) as fh:
            np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False, "shape": (1100 * 2**17,)})
            chunk = bytes(1 << 20)
            for _ in range(1100):  # 1.1 GiB of zeros, ~1 MB compressed
                fh.write(chunk)
    assert path.stat().st_size < 20_000_000
    from smartposer.runtime_ref.recording import load_recording

    with pytest.raises(RecordingError, match="declares .* bytes uncompressed"):  # the header's size, not a read
        load_recording(path)
    res = cli("view", str(path))
    assert res.returncode == 3 and "declares" in res.stderr and "Traceback" not in res.stderr


def test_checkpoint_configs_outside_their_documented_ranges_are_refused_before_allocating(cli, tmp_path):
    import torch

    for hidden in (4000, 10**6):
        path = tmp_path / f"big{hidden}.pt"
        from smartposer.export.checkpoint import CHECKPOINT_FORMAT, CHECKPOINT_FORMAT_VERSION

        torch.save(
            {
                "format": CHECKPOINT_FORMAT,
                "format_version": CHECKPOINT_FORMAT_VERSION,
                "config": {"pose_hidden": hidden},
                "state_dict": {},
            },
            path,
        )
        res = cli("bundle", str(path), str(tmp_path / "b.npz"))  # a model of that size would take minutes or GiB
        assert res.returncode == 3 and "pose_hidden" in res.stderr and "1..256" in res.stderr, res.stderr


def test_malformed_user_input_is_one_line_with_its_exit_code(cli, tiny_export, tmp_path):
    cases = []
    _rewrite(tiny_export, lambda d: d.update(artifacts=[1]))
    cases.append((("verify", str(tiny_export)), 3, "expected an object"))
    deep = tmp_path / "deep"
    deep.mkdir()
    (deep / MANIFEST_FILENAME).write_text("[" * 100_000 + "]" * 100_000)
    cases.append((("verify", str(deep)), 3, "nested deeper"))
    from smartposer.training.simulator.procedural import simulate_session

    rec = simulate_session(5, 12.0)
    path = rec.save(tmp_path / "r.npz")
    data = dict(np.load(path))
    data["format_version"] = np.array("x")
    np.savez(tmp_path / "badver.npz", **data)
    cases.append((("view", str(tmp_path / "badver.npz")), 3, "format version"))
    for speed in ("0", "-1", "nan"):
        cases.append((("replay", str(path), "--to", "127.0.0.1:9", "--speed", speed, "--token", "x"), 2, "--speed"))
    cases.append((("replay", str(path), "--to", "127.0.0.1:99999", "--token", "x"), 2, "1-65535"))
    cases.append((("serve", "--port", "70000"), 2, "--port"))
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    cases.append((("serve", "--port", str(busy.getsockname()[1])), 2, "cannot listen"))
    try:
        for args, code, text in cases:
            res = cli(*args)
            assert res.returncode == code, (args, res.returncode, res.stderr[-500:])
            assert text in res.stderr and "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1, (
                args,
                res.stderr,
            )
    finally:
        busy.close()


# -- 7: the viewer ----------------------------------------------------------------------------------------
def test_viewer_escapes_a_hostile_file_name_in_chromium(chromium, shipped_runtime, tmp_path):

    from smartposer.live.viewer import page_data, write_page
    from smartposer.training.simulator.procedural import simulate_session

    name = 'a<img src=x onerror="document.body.dataset.pwned=1">__DATA__.npz'
    path = simulate_session(8, 14.0).save(tmp_path / name)
    page = write_page(page_data(path, shipped_runtime), tmp_path / "hostile.html")
    text = page.read_text()
    assert "<img" not in text and "Content-Security-Policy" in text and "connect-src" not in text
    res = subprocess.run(
        [
            chromium,
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--virtual-time-budget=3000",
            "--dump-dom",
            page.as_uri() + "#selftest",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert 'data-status="ok"' in res.stdout and "data-pwned" not in res.stdout, res.stdout[-2000:]
    assert "&lt;img" in res.stdout  # shown as text


# -- 8-13: the live receiver --------------------------------------------------------------------------------
@pytest.fixture
def server(shipped_runtime):
    from smartposer.live.receiver import LiveServer

    srv = LiveServer(shipped_runtime, "127.0.0.1", 0, http_port=0).start()
    yield srv
    srv.stop()


def _get(srv, path: str, token: str | None, host: str | None = None) -> tuple[int, bytes]:
    url = f"http://127.0.0.1:{srv.http_port}{path}" + (f"?token={token}" if token is not None else "")
    req = urllib.request.Request(url, headers={"Host": host} if host else {})
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


def _send(srv, lines: list[bytes]) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", srv.port), timeout=60)  # a hang guard: recv waits for the close
    for line in lines:
        s.sendall(line)
    return s


def _hello(token: str, span: float = 1.7) -> bytes:
    return json.dumps({"type": "hello", "arm_span": span, "token": token}).encode() + b"\n"


def test_receiver_needs_the_token_and_a_local_host_and_keeps_one_session(server, until):
    assert (
        _get(server, "/stats", None)[0] == 401
        and _get(server, "/pose", "wrong")[0] == 401
        and _get(server, "/", None)[0] == 401
    )
    assert _get(server, "/stats", server.token, host="evil.example:80")[0] == 403  # DNS rebinding
    code, body = _get(server, "/", server.token)
    assert code == 200 and b"SmartPoser live" in body
    intruder = _send(server, [_hello("guess"), b'{"type": "phone", "t": 1, "q": [0,0,0,1], "a": [0,0,0]}\n'])
    assert intruder.recv(10) == b""  # closed on the bad token
    assert server.current is None and server.refused["bad_token"] >= 1
    post = _send(server, [b"POST / HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"])  # a web page's form post to the sample port
    assert post.recv(10) == b"" and server.current is None
    first = _send(server, [_hello(server.token)])
    until(lambda: server.current is not None and server.current.stats()["hello"] == 1, "the first hello")
    second = _send(server, [_hello(server.token)])
    assert second.recv(10) == b"" and server.refused["busy"] == 1  # one session at a time
    stats = json.loads(_get(server, "/stats", server.token)[1])
    assert stats["session"]["hello"] == 1 and stats["session"]["active"]
    first.close()
    until(lambda: not server.current.stats()["active"], "the first session's end")
    stats = json.loads(_get(server, "/stats", server.token)[1])
    assert stats["session"]["active"] is False and stats["session"]["lines"] == 1  # the last session's counters stay


def test_one_line_never_ends_the_session_and_every_line_is_counted(server, until):
    lines = [
        _hello(server.token),
        b'{"type": "phone", "t": ' + b"9" * 401 + b', "q": [0,0,0,1], "a": [0,0,0], "phase": "still"}\n',
        b'{"type": "uwb", "t": 1.0, "d": ' + b"[" * 2000 + b"]" * 2000 + b"}\n",
        b'{"type": "uwb", "t": 1.0, "d": 200, "phase": "live"}\n',
        b'{"type": "uwb", "t": 1.1, "d": true, "phase": "live"}\n',
        b'{"type": "hello", "arm_span": 1.2, "token": "' + server.token.encode() + b'"}\n',
        b'{"type": "phone", "t": NaN, "q": [0,0,0,1], "a": [0,0,0]}\n',
        b'{"type": "watch", "t": 2.0, "q": [0,0,0,0], "a": [0,0,0], "phase": "tpose"}\n',
        b'{"type": "phone", "t": 2.0, "q": [0,0,0,1], "a": [0,0,0], "phase": "still"}\n',
    ]
    s = _send(server, lines)
    s.sendall(b'{"type": "phone", "t": 2.04, "q": [0,0,0,1], "a": [0,0,0], "phase": "still"}\n')

    def counted() -> bool:
        st = server.current.stats() if server.current is not None else {"lines": 0}
        return st["lines"] == 10 == st["hello"] + st["accepted"] + st["dropped_total"]

    until(counted, "all ten lines counted")
    stats = server.current.stats()
    s.close()
    assert stats["lines"] == 10 == stats["hello"] + stats["accepted"] + stats["dropped_total"], stats
    d = stats["dropped"]
    assert d["malformed"] == 4 and d["second_hello"] == 1 and d["bad_distance"] == 1 and d["bad_quaternion"] == 1, d
    assert stats["accepted"] == 2 and server.current.session.arm_span == 1.7  # the second hello changed nothing


def test_bad_samples_are_dropped_alone_calibration_uses_the_good_ones_and_a_clock_jump_is_refused(shipped_runtime):
    from smartposer.runtime_ref.live_session import SmartPoserSession
    from smartposer.runtime_ref.recording_pipeline import recording_events
    from smartposer.training.simulator.procedural import simulate_session

    rec = simulate_session(21, 18.0)  # calibration, then about 11 s live
    events = recording_events(rec)

    def run(inject):
        sess = SmartPoserSession(shipped_runtime, rec.arm_span_m)
        for k, e in enumerate(events):
            inject(sess, k, e)
            sess.push(e.kind, e.t, e.quat, e.acc_g, e.distance_m, e.phase)
        sess.finish()
        return sess

    clean = run(lambda s, k, e: None)
    assert clean.stats.poses > 200

    def bad_tpose(sess, k, e):
        if e.phase == "tpose" and e.kind == "watch" and k % 7 == 0:
            for q in ([0, 0, 0, 0], [0, 0, 0, 2], [np.nan, 0, 0, 1]):
                sess.push("watch", e.t + 1e-4, q, [0, 0, 0], phase="tpose")

    dirty = run(bad_tpose)
    assert dirty.stats.calibrations_failed == 0 and dirty.stats.dropped["bad_quaternion"] > 0
    assert dirty.stats.poses == clean.stats.poses

    first_live = next(k for k, e in enumerate(events) if e.phase == "live" and e.kind == "phone")

    def jump(sess, k, e):
        if k == first_live + 200:
            sess.push("phone", 1e9, [0, 0, 0, 1], [0, 0, 0])

    jumped = run(jump)
    assert jumped.stats.dropped["future_timestamp"] == 1
    assert jumped.stats.poses == clean.stats.poses, "later phone samples are not locked out"


def test_session_memory_is_bounded(shipped_runtime):
    from smartposer.runtime_ref.live_session import MAX_PHASE_SAMPLES, MAX_WAITING, SmartPoserSession

    sess = SmartPoserSession(shipped_runtime, 1.7)
    for k in range(20_000):
        sess.push("phone", k * 0.04, [0, 0, 0, 1], [0, 0, 0], phase="still")
    assert len(sess._phase["still"]["phone"]) == MAX_PHASE_SAMPLES
    for k in range(5_000):
        sess.push("phone", 1000 + k * 0.04, [0, 0, 0, 1], [0, 0, 0])  # phone only: waits for the watch
    assert len(sess._waiting) <= MAX_WAITING
    s = sess.stats
    assert s.accepted + sum(s.dropped.values()) == 25_000


def test_connections_without_a_hello_are_capped_by_evicting_the_oldest(server):
    from smartposer.live import receiver

    n = receiver.MAX_WAITING + 3  # silent connections wait thread-less in the accept loop (issue 43)
    idle = [socket.create_connection(("127.0.0.1", server.port), timeout=30) for _ in range(n)]
    for s in idle[:3]:  # the three oldest make room for the newest
        assert s.recv(10) == b""
    assert server.refused["evicted"] == 3 and server.tcp_slots.threads == 0
    for s in idle:
        s.close()


@pytest.fixture(scope="module")
def line_server(shipped_runtime):
    """A receiver whose line handler the fuzzer drives directly (its sockets are bound, never served)."""
    from smartposer.live.receiver import LiveServer

    srv = LiveServer(shipped_runtime, "127.0.0.1", 0, http_port=0)
    yield srv
    srv.tcp.server_close()
    srv.http.server_close()


def test_an_evicted_connection_is_counted_once_even_if_its_first_line_is_read_after(shipped_runtime):
    """An evicted socket's unread bytes can still be read: its blank first line was counted as ``no_hello`` beside
    ``evicted`` (seen as a rare count of 20 where 18 were sent)."""
    from smartposer.live import receiver
    from smartposer.live.receiver import Connection, LiveServer

    srv = LiveServer(shipped_runtime, "127.0.0.1", 0, http_port=0)
    pairs = [socket.socketpair() for _ in range(receiver.MAX_CONNECTIONS + 1)]
    try:
        for a, _ in pairs:
            assert srv.tcp_slots.admit(a)
        oldest, newest = Connection(pairs[0][0]), Connection(pairs[-1][0])
        assert srv.tcp_slots.evicted(oldest.sock) and srv.refused["evicted"] == 1
        assert srv._line(oldest, b"") is False and srv.refused["no_hello"] == 0  # already counted, as evicted
        assert srv._line(newest, b"") is False and srv.refused["no_hello"] == 1
        assert srv._line(Connection(pairs[-2][0]), b'{"type": "uwb", "t": 1.0, "d": 1.0}') is False
        assert srv.refused["no_hello"] == 2
    finally:
        for a, b in pairs:
            a.close()
            b.close()
        srv.tcp.server_close()
        srv.http.server_close()


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow]
)
@given(
    st.lists(
        st.one_of(
            st.binary(max_size=200),
            st.recursive(
                st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=10),
                lambda c: (
                    st.lists(c, max_size=4)
                    | st.dictionaries(
                        st.sampled_from(["type", "t", "q", "a", "d", "phase", "arm_span", "x"]), c, max_size=6
                    )
                ),
                max_leaves=20,
            ).map(lambda v: json.dumps(v).encode()),
            st.fixed_dictionaries(
                {
                    "type": st.sampled_from(["phone", "watch", "uwb"]),
                    "t": st.floats(-1e3, 1e12) | st.integers(),
                    "q": st.lists(st.floats(allow_nan=True), min_size=3, max_size=5),
                    "a": st.lists(st.floats(), min_size=3, max_size=3),
                    "d": st.none() | st.floats(),
                    "phase": st.sampled_from(["still", "tpose", "live", "idle", "x"]),
                }
            ).map(lambda v: json.dumps(v).encode()),
        ),
        max_size=40,
    )
)
def test_fuzzed_wire_lines_never_escape_and_always_add_up(line_server, lines):
    from smartposer.live.receiver import Connection

    conn = Connection()
    conn.lines += 1
    assert line_server._line(conn, _hello(line_server.token).strip())
    for line in lines:
        if b"\n" in line or not line.strip():
            continue
        conn.lines += 1
        line_server._line(conn, line.strip())
    line_server.current = None  # the next example starts a session of its own
    stats = conn.stats()
    assert stats["lines"] == stats["hello"] + stats["accepted"] + stats["dropped_total"], stats
    assert len(conn.session.poses) <= conn.session.poses.maxlen


def test_a_session_takes_numpy_scalars_as_numbers(shipped_runtime):
    """Issue 43: `SmartPoserSession` dropped numpy scalars (an np.float32 distance, an np.int64 time) as bad
    samples: 0 poses from an app that hands over numpy values."""
    from smartposer.runtime_ref.live_session import SmartPoserSession
    from smartposer.runtime_ref.recording_pipeline import recording_events
    from smartposer.training.simulator.procedural import simulate_session

    rec = simulate_session(21, 18.0)
    events = recording_events(rec)

    def run(as_numpy: bool) -> SmartPoserSession:
        sess = SmartPoserSession(shipped_runtime, rec.arm_span_m)
        for e in events:
            d = e.distance_m
            q = e.quat
            if as_numpy:
                d = None if d is None else np.float32(d)
                q = None if q is None else q.astype(np.float32)
            sess.push(e.kind, np.float64(e.t), q, e.acc_g, d, e.phase)
        sess.finish()
        return sess

    plain, numpy_ = run(False), run(True)
    assert plain.stats.poses > 200 and numpy_.stats.poses >= 0.95 * plain.stats.poses, numpy_.stats.dropped
    assert not numpy_.stats.dropped, numpy_.stats.dropped
    sess = SmartPoserSession(shipped_runtime, rec.arm_span_m)
    sess.push("uwb", np.int64(3), d=np.float32(0.5), phase="still")
    assert sess.stats.accepted == 1 and not sess.stats.dropped


def _children_of(pid: int) -> set[int]:
    """Processes whose parent is ``pid`` (from /proc)."""
    from pathlib import Path

    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.add(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    from pathlib import Path

    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


class _Stop(Exception):
    pass


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_an_interrupt_while_a_child_starts_lands_after_the_start(sig):
    """`bench-live` interrupted while starting its sender printed the child's EOFError traceback: the interrupt
    was raised in the middle of ``start``'s write of the child's start-up data. ``_start_held`` lets ``start``
    finish and then delivers the signal to the handler that was there (once), which the caller's ``finally``
    sees with the child's pid known; afterwards the handlers are as they were."""
    from smartposer.live.latency import _start_held

    class Child:
        started = False

        def start(self):
            signal.raise_signal(sig)  # a handler that ran here would cut the start short
            signal.raise_signal(sig)
            self.started = True

    calls = []

    def stop(signum, _frame):
        calls.append(signum)
        raise _Stop

    before = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        child = Child()
        with pytest.raises(_Stop):
            _start_held(child)
        assert child.started and calls == [sig]
        assert signal.getsignal(signal.SIGINT) is stop and signal.getsignal(signal.SIGTERM) is stop
    finally:
        for s, handler in before.items():
            signal.signal(s, handler)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_an_interrupted_bench_live_leaves_no_process_behind(sig):
    """Issue 43: SIGTERM to `bench-live` left its busy-loop processes spinning forever (and exited 143); Ctrl-C
    printed a child's traceback."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "smartposer.cli", "bench-live", "--seconds", "15", "--busy", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline()  # logged once the spinners are started
        assert "busy process" in line, line
        children = _children_of(proc.pid)
        assert len(children) >= 2, children
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "terminated (SIGTERM)" in err if sig == signal.SIGTERM else "interrupted" in err
    for _ in range(1000):  # each child is joined before the parent exits: this only waits out /proc's update
        if not any(_alive(c) for c in children):
            break
        import time

        time.sleep(0.01)
    assert not any(_alive(c) for c in children), [c for c in children if _alive(c)]


def test_a_spinner_stops_when_its_parent_is_killed():
    """Even a SIGKILLed bench-live (no finally runs) leaves no spinner: each watches its parent."""
    code = (
        "import multiprocessing, os\n"
        "from smartposer.live.latency import _spin\n"
        "if __name__ == '__main__':\n"
        "    p = multiprocessing.get_context('spawn').Process(target=_spin, args=(os.getpid(),), daemon=True)\n"
        "    p.start(); print(p.pid, flush=True); p.join()\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    spinner = int(parent.stdout.readline())
    assert _alive(spinner)
    parent.kill()
    parent.wait(30)
    import time

    for _ in range(3000):  # the spinner checks its parent every 200 000 iterations (well under a second)
        if not _alive(spinner):
            break
        time.sleep(0.01)
    assert not _alive(spinner)
