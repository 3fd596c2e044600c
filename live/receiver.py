"""The paper's laptop receiver: phone, watch and UWB samples in over TCP (``live.wire``'s JSON lines), the arm
out on a live page.

Security and bounds (a phone on the same Wi-Fi reaches it with ``--host 0.0.0.0``, so does anyone else; the
rule: nothing a peer without the token sends can keep the phone out):

* A random token is made at start (or given); ``hello`` must carry it, and the page, ``/pose`` and
  ``/stats`` need it as ``?token=`` (the URL ``smartposer serve`` prints carries it) or an
  ``Authorization: Bearer`` header. A wrong or missing token is refused and counted.
* HTTP requests whose ``Host`` is neither the bound address nor ``localhost`` / ``127.0.0.1`` / ``[::1]``
  are refused (DNS rebinding: a web page cannot talk to the receiver through a name it controls).
* A connection must send a valid ``hello`` as its first line, within ``HELLO_TIMEOUT_S`` of connecting
  (however slowly it drips bytes); anything else closes it. Until then it waits, without a thread, in the
  accept loop's selector (``_Capped``: at most ``MAX_WAITING``, one more closes the oldest silent one) and
  is admitted the moment its hello arrives; then at most ``MAX_CONNECTIONS`` admitted connections without
  a session are kept. Idle, garbage or flooding connections (tens of thousands a second) cannot lock the
  phone out; the listen backlog is ``BACKLOG``.
* One session at a time: a second authenticated sender is refused while the first is active, unless the
  first has sent nothing for ``SESSION_IDLE_S``. A session ends when its sender disconnects (or is silent
  for ``IDLE_TIMEOUT_S``); ``/stats`` shows the current session's counters, or the last one's once it ended.
* HTTP: a connection waits thread-less until its first byte, then at most ``MAX_CONNECTIONS`` connections,
  counted before a thread exists; one more evicts the oldest (counted once). A client that hangs up early
  is not an error. The page runs only its own script (CSP by its sha256).
* Lines are bounded (``wire.MAX_LINE``), parsed with a depth limit, and every one is counted once whatever
  its bytes; the session (``runtime_ref.live_session``) bounds its own memory.

Real time: the connection's thread only parses and pushes (the session in real-time mode never runs the
model in a push); a second thread per session predicts the fresh due windows in one batched call, so a model
slower than the samples skips stale windows (``skipped_windows``) instead of falling behind. ``/stats`` gives the
latency from a sample's arrival to its pose, p50 and p99.
"""

from __future__ import annotations

import hmac
import json
import logging
import secrets
import socket
import socketserver
import threading
import time
from collections import Counter, OrderedDict
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any
from urllib.parse import parse_qs, quote, urlsplit

from smartposer.runtime_ref import SmartPoserError, SmartPoserRuntime
from smartposer.runtime_ref.errors import UsageError, WireError
from smartposer.runtime_ref.live_session import SmartPoserSession

from .wire import MAX_LINE, Hello, parse_line

logger = logging.getLogger(__name__)

MAX_CONNECTIONS = 8  # connections without a session (TCP), and HTTP connections; one more evicts the oldest
#: connections that have sent no complete first line (TCP) or no byte (HTTP) yet, held without a thread in
#: the accept loop's selector; one more closes the oldest silent one. Large, because a connect flood (tens of
#: thousands a second, none sending) must not evict the phone in the moment between its connect and its hello
MAX_WAITING = 512
DEFER_ACCEPT_S = 2  # Linux's TCP_DEFER_ACCEPT: how long the kernel holds a silent connection before accept
BUSY_ACCEPT_RATE = 100.0  # TCP connections a second accepted while a session streams
PAGE_ACCEPT_RATE = 400.0  # HTTP connections a second accepted while a session streams (the page polls at 25 Hz)
FLOOD_BATCH = 8  # connections in one wake of the accept loop that mean a flood: it then pauses
ACCEPT_PAUSE_S = 0.01  # between a flood's batches (a phone's connect waits at most this long more)
ACCEPT_BATCH = 256  # connections accepted per wake of the accept loop (a flood is drained, not queued)
MAX_THREADS = 4 * MAX_CONNECTIONS  # hard cap on each server's handler threads (evicted ones still exiting)
HELLO_TIMEOUT_S = 5.0
IDLE_TIMEOUT_S = 30.0
SESSION_IDLE_S = 10.0
BACKLOG = 1024  # the kernel caps it (somaxconn); a flood's burst waits here, not in SYN retries
OVERSIZED = b"\0oversized"  # the line reader's marker for a line longer than MAX_LINE


def new_token() -> str:
    """A random 128-bit token in hexadecimal. Hex, not URL-safe base64: a base64 token can begin with ``-``,
    and ``smartposer replay --token -x...`` then reads as a missing value (argparse takes it for an option)."""
    return secrets.token_hex(16)


def same_token(given: str, token: str) -> bool:
    """Constant-time comparison of two texts, whatever they hold (lone surrogates included)."""
    return hmac.compare_digest(given.encode("utf-8", "surrogatepass"), token.encode("utf-8", "surrogatepass"))


def url_host(host: str) -> str:
    """``host`` as it goes into a URL (IPv6 addresses in brackets)."""
    return f"[{host}]" if ":" in host else host


class LineReader:
    """Lines from a socket, at most ``MAX_LINE`` bytes each, with a deadline as well as an idle timeout (a
    sender that drips one byte at a time still meets the deadline)."""

    def __init__(self, sock: socket.socket, initial: bytes = b"") -> None:
        self.sock = sock
        self._buf = bytearray(initial)  # bytes the accept loop already read (the first line)
        self._pos = 0
        self._skipping = False

    def readline(self, timeout: float, deadline: float | None = None) -> bytes | None:
        """The next line, stripped (``OVERSIZED`` for one longer than ``MAX_LINE``, reported once); None at
        the end of the stream. Raises ``TimeoutError`` after ``timeout`` s without data, or at ``deadline``
        (``time.monotonic()``)."""
        while True:
            i = self._buf.find(b"\n", self._pos)
            if i >= 0:
                line = bytes(self._buf[self._pos : i])
                self._pos = i + 1
                if self._skipping:
                    self._skipping = False
                    continue
                return OVERSIZED if len(line) > MAX_LINE else line.strip()
            if len(self._buf) - self._pos > MAX_LINE:
                del self._buf[:]
                self._pos = 0
                if not self._skipping:
                    self._skipping = True
                    return OVERSIZED
            if self._pos:
                del self._buf[: self._pos]
                self._pos = 0
            wait = timeout if deadline is None else min(timeout, deadline - time.monotonic())
            if wait <= 0:
                raise TimeoutError("deadline")
            self.sock.settimeout(wait)
            chunk = self.sock.recv(65536)
            if not chunk:
                rest, self._buf = bytes(self._buf), bytearray()
                if self._skipping or not rest.strip():
                    return None
                return OVERSIZED if len(rest) > MAX_LINE else rest.strip()  # a last line without its newline
            self._buf += chunk


class Slots:
    """At most ``cap`` evictable connections: admitting one more shuts the oldest down (its thread then ends),
    so no number of idle peers keeps a new one out. ``MAX_THREADS`` bounds the threads still exiting."""

    def __init__(self, cap: int, refused: Counter, name: str) -> None:
        self.cap = cap
        self.refused = refused
        self.name = name
        self._live: OrderedDict[int, socket.socket] = OrderedDict()
        self._evicted: set[int] = set()
        self._threads = 0
        self._lock = threading.Lock()

    def admit(self, sock: socket.socket) -> bool:
        with self._lock:
            if self._threads >= MAX_THREADS:
                self.refused[f"{self.name}too_many_connections"] += 1
                return False
            while len(self._live) >= self.cap:
                key, old = self._live.popitem(last=False)
                self._evicted.add(key)
                self.refused[f"{self.name}evicted"] += 1
                _shutdown(old)
            self._live[id(sock)] = sock
            self._threads += 1
            return True

    def promote(self, sock: socket.socket) -> None:
        """``sock`` has earned its place (a session): it is no longer evictable."""
        with self._lock:
            self._live.pop(id(sock), None)

    def release(self, sock: socket.socket) -> None:
        with self._lock:
            self._live.pop(id(sock), None)
            self._evicted.discard(id(sock))
            self._threads -= 1

    def evicted(self, sock: socket.socket) -> bool:
        """Whether ``sock`` was shut down to make room (and so is already counted)."""
        with self._lock:
            return id(sock) in self._evicted

    @property
    def threads(self) -> int:
        return self._threads

    def close_all(self) -> None:
        with self._lock:
            for sock in self._live.values():
                _shutdown(sock)
            self._live.clear()


def _shutdown(sock: socket.socket) -> None:
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass


class _Waiting:
    """A connection in the accept loop's lobby: accepted, no thread yet, its first bytes being gathered."""

    __slots__ = ("sock", "addr", "since", "buf", "fd", "gone")

    def __init__(self, sock: socket.socket, addr: Any, since: float) -> None:
        self.sock, self.addr, self.since, self.buf = sock, addr, since, bytearray()
        self.fd = sock.fileno()  # kept: a closed socket's fileno() is -1, and its number is soon reused
        self.gone = False  # left the lobby (admitted, refused, evicted): a later event of the same select is stale


class _Capped:
    """Server mixin: a connection gets a handler thread (and a ``Slots`` place, counted at admission) only once
    it has sent something; until then it waits, thread-less, in the accept loop's own selector.

    Why: a connect flood from a peer without the token (tens of thousands of connections a second that never
    send) used to take a thread and an evictable slot each, so it evicted the phone's connection before its
    hello was read and its burst filled the listen backlog. Now the loop accepts in batches (``ACCEPT_BATCH``)
    from a deep backlog, holds silent connections (at most ``MAX_WAITING``; one more closes the oldest
    silent one, ``evicted``; ``HELLO_TIMEOUT_S`` closes one that stays silent, ``hello_timeout``), and admits a
    connection the moment its first bytes arrive: the TCP server when its first line is complete (checked
    here: anything but a hello with the token is refused here, counted as the handler would, without a
    thread), the HTTP server at its first byte. A flood thus only ever evicts its own connections.
    Errors logged, never printed."""

    slots: Slots
    #: "tcp": admit on a complete first line that is a hello with the token; "http": on the first byte
    lobby_kind = "http"
    owner: Any = None  # the LiveServer (TCP: the first line's checks and counters)

    def serve_forever(self, poll_interval: float = 0.25) -> None:
        import selectors

        self._quit = False
        self._done = threading.Event()
        self.initial: dict[int, bytes] = {}  # TCP: a socket's bytes read here (its first line), for its handler
        sel = selectors.DefaultSelector()
        waiting: OrderedDict[int, _Waiting] = OrderedDict()
        listener: socket.socket = self.socket  # type: ignore[attr-defined]
        listener.setblocking(False)
        if hasattr(socket, "TCP_DEFER_ACCEPT"):  # Linux: a connection reaches the accept queue with its first
            try:  # bytes (a silent one only after DEFER_ACCEPT_S), so a flood of silent ones queues in the kernel
                listener.setsockopt(socket.IPPROTO_TCP, socket.TCP_DEFER_ACCEPT, DEFER_ACCEPT_S)
            except OSError:
                pass
        sel.register(listener, selectors.EVENT_READ, None)
        try:
            tokens, last = float(ACCEPT_BATCH), time.monotonic()
            while not self._quit:
                accepted = 0
                now = time.monotonic()
                rate = self.owner._accept_rate(self.lobby_kind) if self.owner is not None else float("inf")
                tokens, last = min(float(ACCEPT_BATCH), tokens + (now - last) * rate), now
                for key, _ in sel.select(poll_interval):
                    try:
                        if key.data is None:
                            if tokens < 1:  # over the rate: the backlog holds (or the kernel drops) the rest
                                time.sleep(min(ACCEPT_PAUSE_S * 5, 1.0 / rate))
                                continue
                            n = self._accept_batch(listener, sel, waiting, int(tokens))
                            accepted += n
                            tokens -= n
                        elif not key.data.gone:
                            self._first_bytes(key.data, sel, waiting)
                    except Exception:  # noqa: BLE001 - the accept loop must outlive any one connection
                        logger.warning("accept loop: a connection could not be handled (a bug; -v: traceback)")
                        logger.debug("traceback", exc_info=True)
                self._expire(sel, waiting)
                if accepted >= FLOOD_BATCH:  # a flood: take its connections in batches, not one wake each,
                    time.sleep(ACCEPT_PAUSE_S)  # so it costs the session's threads little CPU (and GIL)
        finally:
            for w in waiting.values():
                w.sock.close()
            sel.close()
            self._done.set()

    def shutdown(self) -> None:
        if getattr(self, "_done", None) is None:
            return  # never served
        self._quit = True
        self._done.wait()

    def _accept_batch(self, listener: socket.socket, sel: Any, waiting: OrderedDict, most: int) -> int:
        import selectors

        now = time.monotonic()
        for n in range(min(ACCEPT_BATCH, most)):
            try:
                sock, addr = listener.accept()
            except (BlockingIOError, InterruptedError):
                return n
            except OSError as exc:  # out of descriptors (EMFILE), or the peer gave up (ECONNABORTED)
                logger.debug("accept: %s", exc)
                self.slots.refused[f"{self.slots.name}accept_failed"] += 1
                return n
            sock.setblocking(False)
            w = _Waiting(sock, addr, now)
            if self._read_some(w, sel, waiting, registered=False):
                continue  # admitted, refused or closed at once: its bytes were already there
            while len(waiting) >= MAX_WAITING:  # the oldest silent one makes room (a flood evicts itself)
                victim = next((k for k, v in waiting.items() if not v.buf), next(iter(waiting)))
                old = waiting[victim]
                self._leave(old, sel, waiting, registered=True)
                self.slots.refused[f"{self.slots.name}evicted"] += 1  # counted before the peer can see it closed
                old.sock.close()
            waiting[w.fd] = w
            sel.register(w.fd, selectors.EVENT_READ, w)
        return min(ACCEPT_BATCH, most)

    def _first_bytes(self, w: _Waiting, sel: Any, waiting: OrderedDict) -> None:
        self._read_some(w, sel, waiting, registered=True)

    def _leave(self, w: _Waiting, sel: Any, waiting: OrderedDict, registered: bool) -> None:
        w.gone = True
        if registered:
            waiting.pop(w.fd, None)
            sel.unregister(w.fd)

    def _read_some(self, w: _Waiting, sel: Any, waiting: OrderedDict, registered: bool) -> bool:
        """Read what ``w`` has sent (HTTP: peek, the handler reads the request); True when it left the lobby
        (admitted, refused or closed)."""
        tcp = self.lobby_kind == "tcp"
        try:
            chunk = w.sock.recv(65536) if tcp else w.sock.recv(1, socket.MSG_PEEK)
        except (BlockingIOError, InterruptedError):
            return False
        except OSError:
            chunk = b""  # reset: as a hang-up
        if not chunk:  # it hung up before a first line: a TCP intruder is counted, an HTTP client is not
            self._leave(w, sel, waiting, registered)
            if tcp:
                self.owner._no_hello_counted()
            w.sock.close()
            return True
        if tcp:
            w.buf += chunk
            end = w.buf.find(b"\n")
            if end < 0 and len(w.buf) <= MAX_LINE:
                return False  # a first line still coming
            line = OVERSIZED if end < 0 or end > MAX_LINE else bytes(w.buf[:end]).strip()
            if not self.owner._first_line_ok(line):  # counted there, as the handler counts a first line
                self._leave(w, sel, waiting, registered)
                w.sock.close()
                return True
            self.initial[id(w.sock)] = bytes(w.buf)
        self._leave(w, sel, waiting, registered)
        w.sock.setblocking(True)
        self.process_request(w.sock, w.addr)
        return True

    def _expire(self, sel: Any, waiting: OrderedDict) -> None:
        limit = time.monotonic() - HELLO_TIMEOUT_S
        while waiting:
            w = next(iter(waiting.values()))
            if w.since > limit:
                return
            self._leave(w, sel, waiting, registered=True)
            if self.lobby_kind == "tcp":  # counted before the close, so /stats never lags what the peer saw
                self.slots.refused["hello_timeout"] += 1  # as the handler's hello deadline counts it
            w.sock.close()

    def process_request(self, request, client_address) -> None:
        if not self.slots.admit(request):
            getattr(self, "initial", {}).pop(id(request), None)
            self.shutdown_request(request)  # type: ignore[attr-defined]
            return
        try:
            super().process_request(request, client_address)  # type: ignore[misc]
        except BaseException:
            self.slots.release(request)
            raise

    def process_request_thread(self, request, client_address) -> None:
        try:
            super().process_request_thread(request, client_address)  # type: ignore[misc]
        finally:
            self.slots.release(request)

    def handle_error(self, request, client_address) -> None:
        import sys

        exc = sys.exc_info()[1]
        if isinstance(exc, OSError):  # the peer hung up early (BrokenPipe, reset) or went silent
            logger.debug("connection from %s ended: %s", client_address, exc)
        else:
            logger.warning(
                "connection from %s: %s: %s (a bug; -v shows the traceback)", client_address, type(exc).__name__, exc
            )
            logger.debug("traceback", exc_info=True)


class Connection:
    """One sender's connection: its counters (every line once) and, after a valid hello, its session."""

    def __init__(self, sock: socket.socket | None = None) -> None:
        self.sock = sock
        self.lines = 0
        self.hello = 0
        self.dropped: Counter = Counter()  # line-level: malformed, oversized, blank, unauthenticated, ...
        self.session: SmartPoserSession | None = None
        self.bones: tuple[float | None, float | None] = (None, None)  # the hello's upper_arm, forearm (m)
        self.last_seen = time.monotonic()
        self.done = threading.Event()  # the sender is gone: the session slot is free
        self.drained = threading.Event()  # and every pending prediction is made
        self.wake = threading.Event()  # a window is pending, or the sender is gone

    def stats(self) -> dict:
        s: dict[str, Any] = self.session.snapshot() if self.session else {"accepted": 0, "dropped": {}, "poses": 0}
        dropped = Counter(self.dropped)
        dropped.update(s.get("dropped", {}))
        return {
            **s,
            "lines": self.lines,
            "hello": self.hello,
            "dropped": dict(dropped),
            "dropped_total": sum(dropped.values()),
            "active": not self.done.is_set(),
            "predicting": self.session is not None and not self.drained.is_set(),
        }


class LiveServer:
    """A TCP sample receiver and an HTTP page, on loopback by default, behind one token. ``host`` may be an
    IPv4 or IPv6 address or a name; ``""`` (every interface, implicitly) is refused: say ``0.0.0.0`` or ``::``.
    ``realtime``: predictions on their own thread, the fresh due windows batched (module docstring)."""

    def __init__(
        self,
        runtime: SmartPoserRuntime,
        host: str = "127.0.0.1",
        port: int = 9000,
        http_port: int | None = None,
        token: str | None = None,
        realtime: bool = True,
        recorder: Any = None,
    ) -> None:
        if not host:
            raise UsageError(
                "--host '': name the address to bind: 127.0.0.1 (this machine), 0.0.0.0 (every IPv4 "
                "interface) or :: (every interface)"
            )
        if token is not None and not token:
            raise UsageError("--token '': the token must not be empty")
        self.runtime = runtime
        self.recorder = recorder  # live.recorder.SessionRecorder, or None: nothing recorded
        self.host = host
        self.token = token or new_token()
        self.realtime = realtime
        self.current: Connection | None = None  # the session being shown: the active one, or the last one
        self.refused: Counter = Counter()  # connections and requests refused (bad token, busy, host, evicted...)
        self._lock = threading.Lock()
        family = socket.getaddrinfo(host, None, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)[0][0]
        server = self

        class Handler(socketserver.BaseRequestHandler):
            def handle(self) -> None:
                server._serve(self.request)

        class Threaded(_Capped, socketserver.ThreadingMixIn, socketserver.TCPServer):
            lobby_kind = "tcp"
            owner = server
            address_family = family
            allow_reuse_address = True
            daemon_threads = True
            block_on_close = False
            request_queue_size = BACKLOG

        class HttpThreaded(_Capped, ThreadingHTTPServer):
            owner = server
            address_family = family
            block_on_close = False
            request_queue_size = BACKLOG

        Threaded.slots = self.tcp_slots = Slots(MAX_CONNECTIONS, self.refused, "")
        HttpThreaded.slots = self.http_slots = Slots(MAX_CONNECTIONS, self.refused, "http_")
        self.tcp = Threaded((host, port), Handler)
        try:
            self.http = HttpThreaded(
                (host, self.tcp.server_address[1] + 1 if http_port is None else http_port), self._http_handler()
            )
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
                cur.done.set()  # the idle one is superseded: its connection is closed
                cur.wake.set()
                if cur.sock is not None:
                    _shutdown(cur.sock)
            self.current = conn
            return True

    def _first_line_ok(self, line: bytes) -> bool:
        """The accept loop's check of a connection's first line (stripped; ``OVERSIZED``): True for a hello
        with the token (the handler takes it from there: the session, its limits, a busy slot); anything else
        is counted as the handler would count it (``_line``) and the connection closed without a thread."""
        if line and line != OVERSIZED:
            try:
                msg = parse_line(line)
            except WireError:
                pass
            else:
                if isinstance(msg, Hello) and same_token(msg.token, self.token):
                    return True
        return self._line(Connection(None), line)

    def _accept_rate(self, kind: str) -> float:
        """Connections a second each accept loop takes: any number without a session; while one streams,
        a few (``BUSY_ACCEPT_RATE``): a second sender can only be told ``busy`` then, and the page polls
        ``PAGE_ACCEPT_RATE`` times at most, so a connect flood during the session costs it little CPU (the
        kernel drops the excess at the backlog, at the flood's own expense)."""
        cur = self.current
        if cur is None or cur.done.is_set() or time.monotonic() - cur.last_seen >= SESSION_IDLE_S:
            return float("inf")
        return BUSY_ACCEPT_RATE if kind == "tcp" else PAGE_ACCEPT_RATE

    def _no_hello_counted(self) -> None:
        self.refused["no_hello"] += 1

    def _serve(self, sock: socket.socket) -> None:
        conn = Connection(sock)
        reader = LineReader(sock, getattr(self.tcp, "initial", {}).pop(id(sock), b""))
        deadline = time.monotonic() + HELLO_TIMEOUT_S
        try:
            while True:
                try:
                    line = reader.readline(IDLE_TIMEOUT_S, None if conn.session else deadline)
                except TimeoutError:
                    if conn.session is None:
                        self.refused["hello_timeout"] += 1
                    break
                if line is None:
                    if conn.session is None and conn.lines == 0:
                        self._no_hello(conn)
                    break
                conn.lines += 1
                conn.last_seen = time.monotonic()
                had_session = conn.session is not None
                if not self._line(conn, line):
                    break
                if conn.session is not None and not had_session:
                    self.tcp_slots.promote(sock)
                    if self.realtime:
                        threading.Thread(
                            target=self._predict, args=(conn,), daemon=True, name="smartposer-predict"
                        ).start()
                elif self.realtime and conn.session is not None and conn.session.has_pending:
                    conn.wake.set()
        except OSError:
            pass  # the sender went away: its session ends below
        finally:
            if conn.session is not None:
                conn.session.finish()
            if self.recorder is not None:
                self.recorder.ended(conn)
            conn.done.set()
            conn.wake.set()
            if conn.session is None or not self.realtime:
                conn.drained.set()

    def _predict(self, conn: Connection) -> None:
        """One session's predictions: the newest pending window each time, until the sender is gone."""
        sess = conn.session
        assert sess is not None
        try:
            while True:
                conn.wake.wait()
                conn.wake.clear()
                while sess.has_pending:
                    sess.predict_pending()
                if conn.done.is_set() and not sess.has_pending:
                    break
        except Exception:  # noqa: BLE001 - a bug must not pass silently, nor kill the receiver
            logger.exception("predictions stopped")
        finally:
            conn.drained.set()

    def _no_hello(self, conn: Connection) -> None:
        """Count a connection refused for not starting with a hello, unless it was evicted first: an evicted
        socket's unread lines can still be read, and each intruder is counted once, by the first reason."""
        if conn.sock is None or not self.tcp_slots.evicted(conn.sock):
            self.refused["no_hello"] += 1

    def _line(self, conn: Connection, line: bytes) -> bool:
        """Handle one line (stripped; ``OVERSIZED`` for one too long); False ends the connection (no valid
        hello first, or the session is taken). Every line lands in exactly one counter."""
        try:
            if line == OVERSIZED:
                raise WireError("oversized", f"a line of more than {MAX_LINE} bytes")
            if not line:
                raise WireError("blank", "an empty line")
            msg = parse_line(line)
        except WireError as exc:
            conn.dropped[exc.reason] += 1
            if conn.session is None:  # before a hello, anything else ends the connection
                self._no_hello(conn)
                return False
            return True
        if isinstance(msg, Hello):
            return self._hello(conn, msg)
        if conn.session is None:
            conn.dropped["no_hello"] += 1
            self._no_hello(conn)
            return False
        try:
            conn.session.push(msg.kind, msg.t, msg.q, msg.a, msg.d, msg.phase)
        except Exception:  # noqa: BLE001 - push never raises for a sample; if it does, the line is still counted
            conn.dropped["internal_error"] += 1
            logger.exception("a sample the session could not take")
        if self.recorder is not None:
            self.recorder.accepted(conn, conn.session.arm_span, msg, *conn.bones)
        return True

    def _hello(self, conn: Connection, msg: Hello) -> bool:
        if conn.session is not None:
            conn.dropped["second_hello"] += 1
            return True
        if not same_token(msg.token, self.token):
            conn.dropped["unauthenticated"] += 1
            self.refused["bad_token"] += 1
            return False
        try:
            session = SmartPoserSession(self.runtime, msg.arm_span, msg.upper_arm, msg.forearm, realtime=self.realtime)
        except SmartPoserError:
            conn.dropped["bad_hello"] += 1
            self.refused["bad_hello"] += 1
            return False
        if not self._claim(conn):
            conn.dropped["busy"] += 1
            self.refused["busy"] += 1
            return False
        conn.session = session
        conn.bones = (msg.upper_arm, msg.forearm)
        conn.hello += 1
        return True

    # -- the page --------------------------------------------------------------------------------------
    @property
    def port(self) -> int:
        return self.tcp.server_address[1]

    @property
    def http_port(self) -> int:
        return self.http.server_address[1]

    @property
    def sample_url(self) -> str:
        return f"tcp://{url_host(self.host)}:{self.port}"

    @property
    def page_url(self) -> str:
        return f"http://{url_host(self.host)}:{self.http_port}/?token={quote(self.token, safe='')}"

    def _allowed_hosts(self) -> set[str]:
        names = {url_host(self.host), "localhost", "127.0.0.1", "[::1]"}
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
                self.send_header(
                    "Content-Security-Policy",
                    f"default-src 'none'; script-src '{LIVE_PAGE_SCRIPT_HASH}'; connect-src 'self'; "
                    "style-src 'unsafe-inline'",
                )
                self.end_headers()
                self.wfile.write(body)

            def _authorised(self, query: dict) -> bool:
                given = (query.get("token") or [""])[0]
                auth = self.headers.get("Authorization", "")
                if auth.startswith("Bearer "):
                    given = auth[7:]
                return same_token(given, server.token)

            def do_GET(self) -> None:
                if server.http_slots.evicted(self.request):  # counted once, as evicted: not also as bad_token
                    return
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
                    p = conn.session.latest_pose() if conn and conn.session else None
                    body: dict[str, Any] = (
                        {"pose": None}
                        if p is None
                        else {
                            "pose": {
                                "t": p.timestamp,
                                "frame": p.frame_index,
                                "ready": p.ready,
                                "joints_m": p.joints_m.tolist(),
                                "distance_m": p.distance_m,
                            }
                        }
                    )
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
        self.tcp_slots.close_all()
        self.http_slots.close_all()
        conn = self.current
        if conn is not None and conn.sock is not None:
            _shutdown(conn.sock)


LIVE_PAGE = """<!doctype html><html><head><meta charset="utf-8"><title>SmartPoser live</title></head>
<body style="font:14px system-ui;margin:16px"><h2>SmartPoser live</h2><canvas id="c" width="600" height="300"
style="border:1px solid #ccc"></canvas><p id="s">waiting for samples...</p><script>
const c = document.getElementById("c"), ctx = c.getContext("2d"), S = 200;
function drawView(j, ox, a, b, m, label) {
  ctx.fillStyle = "#555"; ctx.fillText(label, ox + 8, 16);
  ctx.strokeStyle = "#1f77b4"; ctx.lineWidth = 4; ctx.beginPath();
  j.forEach((p, k) => {
    const x = ox + 150 + (m ? -1 : 1) * p[a] * S, y = 150 - p[b] * S; k ? ctx.lineTo(x, y) : ctx.moveTo(x, y);
  });
  ctx.stroke();
}
async function tick() {
  try {
    const r = await (await fetch("/pose" + location.search)).json();
    if (r.pose) {
      ctx.clearRect(0, 0, 600, 300);
      drawView(r.pose.joints_m, 0, 1, 2, true, "front"); drawView(r.pose.joints_m, 300, 0, 2, false, "side");
      document.getElementById("s").textContent = "frame " + r.pose.frame + (r.pose.ready ? "" : " (warming up)") +
        ", UWB " + r.pose.distance_m.toFixed(2) + " m";
    }
  } catch (e) { document.getElementById("s").textContent = "receiver unreachable"; }
}
setInterval(tick, 40);
</script></body></html>
"""


def _script_hash(page: str) -> str:
    """The CSP source of the page's one inline script (``sha256-...`` of its text): the page runs its own
    script and nothing else, not any inline script ('unsafe-inline') an injected tag would bring."""
    import base64
    import hashlib

    script = page.split("<script>", 1)[1].split("</script>", 1)[0]
    return "sha256-" + base64.b64encode(hashlib.sha256(script.encode()).digest()).decode()


LIVE_PAGE_SCRIPT_HASH = _script_hash(LIVE_PAGE)
