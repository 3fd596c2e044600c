"""The paper's laptop receiver: phone, watch and UWB samples in over TCP (``live.wire``'s JSON lines), the arm
out on a live page.

Security and bounds (a phone on the same Wi-Fi reaches it with ``--host 0.0.0.0``, so does anyone else):

* A random token is made at start (or given); ``hello`` must carry it, and the page, ``/pose`` and
  ``/stats`` need it as ``?token=`` (the URL ``smartposer serve`` prints carries it) or an
  ``Authorization: Bearer`` header. A wrong or missing token is refused and counted.
* HTTP requests whose ``Host`` is neither the bound address nor ``localhost`` / ``127.0.0.1`` are refused
  (DNS rebinding: a web page cannot talk to the receiver through a name it controls).
* One session at a time: a second authenticated sender is refused while the first is active, unless the
  first has sent nothing for ``SESSION_IDLE_S``. ``/stats`` shows the current session's counters, or the
  last one's once it ended.
* At most ``MAX_CONNECTIONS`` connections (TCP and HTTP each); a connection idle for ``IDLE_TIMEOUT_S`` is
  closed; the listen backlog is ``BACKLOG``. Lines are bounded (``wire.MAX_LINE``), parsed with a depth
  limit, and every one is counted; the session (``runtime_ref.live_session``) bounds its own memory.
"""

from __future__ import annotations

import hmac
import json
import secrets
import socketserver
import threading
import time
from collections import Counter
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import parse_qs, urlsplit

from smartposer.runtime_ref import SmartPoserError, SmartPoserRuntime
from smartposer.runtime_ref.live_session import SmartPoserSession

from .wire import MAX_LINE, Hello, WireError, parse_line

MAX_CONNECTIONS = 8
IDLE_TIMEOUT_S = 30.0
SESSION_IDLE_S = 10.0
BACKLOG = 64


class Connection:
    """One sender's connection: its counters (every line once) and, after a valid hello, its session."""

    def __init__(self) -> None:
        self.lines = 0
        self.hello = 0
        self.dropped: Counter = Counter()  # line-level: malformed, oversized, unauthenticated, ...
        self.session: SmartPoserSession | None = None
        self.last_seen = time.monotonic()
        self.done = threading.Event()

    def stats(self) -> dict:
        s = self.session.stats.to_dict() if self.session else {"accepted": 0, "dropped": {}, "poses": 0}
        dropped = Counter(self.dropped)
        dropped.update(s.get("dropped", {}))
        return {**s, "lines": self.lines, "hello": self.hello, "dropped": dict(dropped), "dropped_total": sum(dropped.values()),
                "active": not self.done.is_set()}


class LiveServer:
    """A TCP sample receiver and an HTTP page, on loopback by default, behind one token."""

    def __init__(self, runtime: SmartPoserRuntime, host: str = "127.0.0.1", port: int = 9000, http_port: int | None = None,
                 token: str | None = None, recorder=None) -> None:
        self.runtime = runtime
        self.recorder = recorder  # live.recorder.SessionRecorder, or None: nothing recorded
        self.host = host
        self.token = token or secrets.token_urlsafe(16)
        self.current: Connection | None = None  # the session being shown: the active one, or the last one
        self.refused: Counter = Counter()  # connections and requests refused (bad token, busy, host, too many)
        self._lock = threading.Lock()
        self._slots = threading.BoundedSemaphore(MAX_CONNECTIONS)
        self._http_slots = threading.BoundedSemaphore(MAX_CONNECTIONS)
        server = self

        class Handler(socketserver.StreamRequestHandler):
            timeout = IDLE_TIMEOUT_S

            def handle(self) -> None:
                if not server._slots.acquire(blocking=False):
                    server.refused["too_many_connections"] += 1
                    return
                try:
                    server._serve(self.rfile, self.wfile)
                except (OSError, TimeoutError):
                    pass  # the sender went away or fell silent: its session ends below
                finally:
                    server._slots.release()

        class Threaded(socketserver.ThreadingMixIn, socketserver.TCPServer):
            allow_reuse_address = True
            daemon_threads = True
            request_queue_size = BACKLOG

        class HttpThreaded(ThreadingHTTPServer):
            request_queue_size = BACKLOG

        self.tcp = Threaded((host, port), Handler)
        try:
            self.http = HttpThreaded((host, self.tcp.server_address[1] + 1 if http_port is None else http_port), self._http_handler())
        except OSError:
            self.tcp.server_close()
            raise
        self.threads: list[threading.Thread] = []

    # -- samples -------------------------------------------------------------------------------------
    @property
    def session(self) -> Connection | None:
        return self.current

    def _claim(self, conn: Connection) -> bool:
        """Make ``conn`` the active session unless another one is active and not idle."""
        with self._lock:
            cur = self.current
            if cur is not None and not cur.done.is_set() and time.monotonic() - cur.last_seen < SESSION_IDLE_S:
                return False
            if cur is not None and not cur.done.is_set():
                cur.done.set()  # the idle one is superseded
            self.current = conn
            return True

    def _serve(self, rfile, wfile) -> None:
        conn = Connection()
        try:
            while True:
                line = rfile.readline(MAX_LINE + 2)
                if not line:
                    break
                if len(line) > MAX_LINE and not line.endswith(b"\n"):
                    conn.lines += 1
                    conn.dropped["oversized"] += 1
                    while line and not line.endswith(b"\n"):  # skip the rest of the long line
                        line = rfile.readline(MAX_LINE + 2)
                    continue
                line = line.strip()
                if not line:
                    continue
                conn.lines += 1
                conn.last_seen = time.monotonic()
                if not self._line(conn, line):
                    break
        finally:
            if conn.session is not None:
                conn.session.finish()
            if self.recorder is not None:
                self.recorder.ended(conn)
            conn.done.set()

    def _line(self, conn: Connection, line: bytes) -> bool:
        """Handle one line; False ends the connection (no valid hello first, or the session is taken)."""
        try:
            msg = parse_line(line)
        except WireError as exc:
            conn.dropped[exc.reason] += 1
            return conn.session is not None  # before a hello, garbage ends the connection
        if isinstance(msg, Hello):
            if conn.session is not None:
                conn.dropped["second_hello"] += 1
                return True
            if not hmac.compare_digest(msg.token.encode(), self.token.encode()):
                conn.dropped["unauthenticated"] += 1
                self.refused["bad_token"] += 1
                return False
            try:
                session = SmartPoserSession(self.runtime, msg.arm_span, msg.upper_arm, msg.forearm)
            except SmartPoserError:
                conn.dropped["bad_hello"] += 1
                return False
            if not self._claim(conn):
                conn.dropped["busy"] += 1
                self.refused["busy"] += 1
                return False
            conn.session = session
            conn.hello += 1
            return True
        if conn.session is None:
            conn.dropped["no_hello"] += 1
            return False
        conn.session.push(msg.kind, msg.t, msg.q, msg.a, msg.d, msg.phase)
        if self.recorder is not None:
            self.recorder.accepted(conn, conn.session.arm_span, msg)
        return True

    # -- the page --------------------------------------------------------------------------------------
    @property
    def port(self) -> int:
        return self.tcp.server_address[1]

    @property
    def http_port(self) -> int:
        return self.http.server_address[1]

    @property
    def page_url(self) -> str:
        return f"http://{self.host}:{self.http_port}/?token={self.token}"

    def _allowed_hosts(self) -> set[str]:
        names = {self.host, "localhost", "127.0.0.1", "[::1]"}
        return {f"{n}:{self.http_port}" for n in names} | names

    def _http_handler(self):
        server = self

        class Http(BaseHTTPRequestHandler):
            timeout = IDLE_TIMEOUT_S

            def log_message(self, *args) -> None:  # quiet
                pass

            def _send(self, code: int, body: bytes, kind: str) -> None:
                self.send_response(code)
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.send_header("Content-Security-Policy", "default-src 'none'; script-src 'unsafe-inline'; connect-src 'self'; style-src 'unsafe-inline'")
                self.end_headers()
                self.wfile.write(body)

            def _authorised(self, query: dict) -> bool:
                given = (query.get("token") or [""])[0]
                auth = self.headers.get("Authorization", "")
                if auth.startswith("Bearer "):
                    given = auth[7:]
                return hmac.compare_digest(given.encode(), server.token.encode())

            def do_GET(self) -> None:
                if not server._http_slots.acquire(blocking=False):
                    server.refused["too_many_requests"] += 1
                    return
                try:
                    self._get()
                finally:
                    server._http_slots.release()

            def _get(self) -> None:
                if self.headers.get("Host", "") not in server._allowed_hosts():
                    server.refused["bad_host"] += 1
                    self._send(403, b"forbidden host\n", "text/plain")
                    return
                url = urlsplit(self.path)
                if not self._authorised(parse_qs(url.query)):
                    server.refused["bad_token"] += 1
                    self._send(401, b"token required: use the URL smartposer serve printed\n", "text/plain")
                    return
                conn = server.current
                if url.path == "/pose":
                    p = conn.session.poses[-1] if conn and conn.session and conn.session.poses else None
                    body = {"pose": None} if p is None else {"pose": {"t": p.timestamp, "frame": p.frame_index, "ready": p.ready,
                                                                       "joints_m": p.joints_m.tolist(), "distance_m": p.distance_m}}
                    self._send(200, json.dumps(body).encode(), "application/json")
                elif url.path == "/stats":
                    body = {"session": conn.stats() if conn else None, "refused": dict(server.refused)}
                    self._send(200, json.dumps(body).encode(), "application/json")
                elif url.path == "/":
                    self._send(200, LIVE_PAGE.encode(), "text/html; charset=utf-8")
                else:
                    self._send(404, b"not found\n", "text/plain")

        return Http

    def start(self) -> LiveServer:
        for srv in (self.tcp, self.http):
            t = threading.Thread(target=srv.serve_forever, daemon=True)
            t.start()
            self.threads.append(t)
        return self

    def stop(self) -> None:
        for srv in (self.tcp, self.http):
            srv.shutdown()
            srv.server_close()


LIVE_PAGE = """<!doctype html><html><head><meta charset="utf-8"><title>SmartPoser live</title></head>
<body style="font:14px system-ui;margin:16px"><h2>SmartPoser live</h2><canvas id="c" width="600" height="300"
style="border:1px solid #ccc"></canvas><p id="s">waiting for samples...</p><script>
const c = document.getElementById("c"), ctx = c.getContext("2d"), S = 200;
function drawView(j, ox, a, b, m, label) {
  ctx.fillStyle = "#555"; ctx.fillText(label, ox + 8, 16); ctx.strokeStyle = "#1f77b4"; ctx.lineWidth = 4; ctx.beginPath();
  j.forEach((p, k) => { const x = ox + 150 + (m ? -1 : 1) * p[a] * S, y = 150 - p[b] * S; k ? ctx.lineTo(x, y) : ctx.moveTo(x, y); });
  ctx.stroke();
}
async function tick() {
  try {
    const r = await (await fetch("/pose" + location.search)).json();
    if (r.pose) {
      ctx.clearRect(0, 0, 600, 300); drawView(r.pose.joints_m, 0, 1, 2, true, "front"); drawView(r.pose.joints_m, 300, 0, 2, false, "side");
      document.getElementById("s").textContent = "frame " + r.pose.frame + (r.pose.ready ? "" : " (warming up)") +
        ", UWB " + r.pose.distance_m.toFixed(2) + " m";
    }
  } catch (e) { document.getElementById("s").textContent = "receiver unreachable"; }
}
setInterval(tick, 40);
</script></body></html>
"""
