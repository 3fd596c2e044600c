"""The paper's laptop receiver: phone, watch and UWB samples in over TCP, the arm out on a live page.

Wire format (what an iOS app sends; ``smartposer replay`` sends the same): TCP, UTF-8 **JSON lines**, one
object per line, at most ``MAX_LINE`` bytes, on one connection per session::

    {"type": "hello", "arm_span": 1.72}                                     once, first
    {"type": "phone", "t": 12.345, "q": [x, y, z, w], "a": [x, y, z], "phase": "live"}
    {"type": "watch", "t": 12.351, "q": [x, y, z, w], "a": [x, y, z], "phase": "live"}
    {"type": "uwb",   "t": 12.300, "d": 0.62, "phase": "live"}             d: metres or null

``t``: seconds on one clock for all three streams; ``q``: Core Motion attitude quaternion (x, y, z, w);
``a``: Core Motion user acceleration in g, device frame. ``phase``: ``"still"`` (side by side),
``"tpose"``, ``"live"``, or ``"idle"`` (ignored, e.g. while putting the devices on). The receiver collects
the still and T-pose samples, calibrates when the first live sample arrives, then runs the frame
assembler and runtime_ref's streaming, exactly as ``runtime_ref.session.live_frames`` describes.

Malformed lines (not JSON, missing or mistyped fields), oversized lines and samples the assembler refuses
(timestamps repeated or going backwards, bad quaternions) are counted and dropped; the session goes on.
The live page (``http://HOST:HTTP_PORT/``) polls ``/pose`` at 25 Hz and draws the arm; ``/stats`` gives the
counters.
"""

from __future__ import annotations

import json
import socket
import socketserver
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import numpy as np

from smartposer.runtime_ref import SmartPoserError, SmartPoserRuntime, StreamingPoser
from smartposer.runtime_ref.assembler import FrameAssembler
from smartposer.runtime_ref.calibration import calibrate
from smartposer.runtime_ref.session import frame_features

MAX_LINE = 4096


@dataclass
class Stats:
    lines: int = 0
    samples: int = 0
    malformed: int = 0
    oversized: int = 0
    refused: int = 0
    stale_frames: int = 0
    poses: int = 0


@dataclass
class SessionState:
    runtime: SmartPoserRuntime
    arm_span: float | None = None
    still: dict = field(default_factory=lambda: {"phone": [], "watch": []})
    tpose: dict = field(default_factory=lambda: {"phone": [], "watch": []})
    calibration: Any = None
    assembler: FrameAssembler = field(default_factory=FrameAssembler)
    stream: StreamingPoser | None = None
    stats: Stats = field(default_factory=Stats)
    poses: list = field(default_factory=list)
    waiting: list = field(default_factory=list)
    live_seen: set = field(default_factory=set)
    done: threading.Event = field(default_factory=threading.Event)  # set when the sender's connection closed
    lock: threading.Lock = field(default_factory=threading.Lock)

    def _vec(self, msg, key, n):
        v = msg.get(key)
        if not isinstance(v, list) or len(v) != n or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            raise ValueError(f"field {key!r} must be a list of {n} numbers")
        return np.array(v, float)

    def handle(self, line: bytes) -> None:
        self.stats.lines += 1
        if len(line) > MAX_LINE:
            self.stats.oversized += 1
            return
        try:
            msg = json.loads(line)
            if not isinstance(msg, dict):
                raise ValueError("not an object")
            kind = msg.get("type")
            if kind == "hello":
                span = msg.get("arm_span")
                if not isinstance(span, (int, float)) or not 1.0 <= span <= 2.5:
                    raise ValueError("hello needs arm_span in metres (1.0-2.5)")
                self.arm_span = float(span)
                return
            if kind not in ("phone", "watch", "uwb"):
                raise ValueError(f"unknown type {kind!r}")
            t = msg.get("t")
            phase = msg.get("phase", "live")
            if not isinstance(t, (int, float)) or phase not in ("still", "tpose", "live", "idle"):
                raise ValueError("bad t or phase")
            if kind == "uwb":
                d = msg.get("d")
                if d is not None and not isinstance(d, (int, float)):
                    raise ValueError("d must be a number or null")
                sample = (float(t), d)
            else:
                sample = (float(t), self._vec(msg, "q", 4), self._vec(msg, "a", 3))
        except (ValueError, TypeError, UnicodeDecodeError):
            self.stats.malformed += 1
            return
        self.stats.samples += 1
        if phase == "idle" or self.arm_span is None:
            return
        if phase in ("still", "tpose"):
            if kind != "uwb":
                (self.still if phase == "still" else self.tpose)[kind].append(sample)
            return
        if self.calibration is None:
            # watch samples arrive late: calibrate once a live sample of both devices is in, so that every
            # T-pose sample of the watch has arrived; live samples wait in order until then
            self.waiting.append((kind, sample))
            self.live_seen.add(kind)
            if not {"phone", "watch"} <= self.live_seen:
                return
            try:
                self._calibrate()
            except SmartPoserError:
                self.stats.refused += len(self.waiting)
                self.waiting.clear()
                self.live_seen.clear()
                return
            for k, smp in self.waiting:
                self._push(k, smp)
            self.waiting.clear()
            return
        self._push(kind, sample)

    def _push(self, kind: str, sample: tuple) -> None:
        try:
            if kind == "phone":
                frames = self.assembler.push_phone(*sample)
            elif kind == "watch":
                frames = self.assembler.push_watch(*sample)
            else:
                frames = self.assembler.push_uwb(*sample)
        except SmartPoserError:
            self.stats.refused += 1
            return
        self._frames(frames)

    def finish(self) -> None:
        """The sender closed the connection: assemble the frames still waiting for watch samples."""
        if self.calibration is not None:
            self._frames(self.assembler.flush())

    def _calibrate(self) -> None:
        def stack(samples: list, k: int, width: int) -> np.ndarray:
            return np.array([s[k] for s in samples], float).reshape(-1, width)

        sp, sw, tp, tw = self.still["phone"], self.still["watch"], self.tpose["phone"], self.tpose["watch"]
        self.calibration = calibrate(stack(sp, 1, 4), stack(sp, 2, 3), stack(sw, 1, 4), stack(sw, 2, 3), stack(tp, 1, 4), stack(tw, 1, 4))
        self.stream = StreamingPoser(self.runtime, self.arm_span)

    def _frames(self, frames) -> None:
        for f in frames:
            if not np.isfinite(f.distance_m):
                continue
            if not f.usable:
                self.stats.stale_frames += 1
                continue
            out = self.stream.push(frame_features([f], self.calibration, self.arm_span)[0], timestamp=f.t)
            if out is not None:
                with self.lock:
                    self.poses.append(out)
                    self.stats.poses += 1


class LiveServer:
    """A TCP sample receiver and an HTTP page, on loopback by default. One session (the latest connection)."""

    def __init__(self, runtime: SmartPoserRuntime, host: str = "127.0.0.1", port: int = 9000, http_port: int | None = None) -> None:
        self.runtime = runtime
        self.session = SessionState(runtime)
        server = self

        class Handler(socketserver.StreamRequestHandler):
            def handle(self) -> None:
                state = SessionState(server.runtime)
                server.session = state
                while True:
                    line = self.rfile.readline(MAX_LINE + 2)
                    if not line:
                        break
                    if len(line) > MAX_LINE and not line.endswith(b"\n"):
                        state.stats.lines += 1
                        state.stats.oversized += 1
                        while line and not line.endswith(b"\n"):  # skip the rest of the long line
                            line = self.rfile.readline(MAX_LINE + 2)
                        continue
                    if line.strip():
                        state.handle(line.strip())
                state.finish()
                state.done.set()

        class Threaded(socketserver.ThreadingMixIn, socketserver.TCPServer):
            allow_reuse_address = True
            daemon_threads = True

        self.tcp = Threaded((host, port), Handler)
        self.http = ThreadingHTTPServer((host, self.tcp.server_address[1] + 1 if http_port is None else http_port), self._http_handler())
        self.threads: list[threading.Thread] = []

    @property
    def port(self) -> int:
        return self.tcp.server_address[1]

    @property
    def http_port(self) -> int:
        return self.http.server_address[1]

    def _http_handler(self):
        server = self

        class Http(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:  # quiet
                pass

            def _send(self, body: bytes, kind: str) -> None:
                self.send_response(200)
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def do_GET(self) -> None:
                s = server.session
                if self.path == "/pose":
                    with s.lock:
                        p = s.poses[-1] if s.poses else None
                    body = {"pose": None} if p is None else {"pose": {"t": p.timestamp, "frame": p.frame_index, "ready": p.ready,
                                                                       "joints_m": p.joints_m.tolist(), "distance_m": p.distance_m}}
                    self._send(json.dumps(body).encode(), "application/json")
                elif self.path == "/stats":
                    self._send(json.dumps(s.stats.__dict__).encode(), "application/json")
                elif self.path == "/":
                    self._send(LIVE_PAGE.encode(), "text/html; charset=utf-8")
                else:
                    self.send_error(404)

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
    const r = await (await fetch("/pose")).json();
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


def recording_messages(rec) -> list[tuple[float, dict]]:
    """A recording as the phone would send it: (send time, message), in arrival order, phases tagged."""

    def phase(t: float) -> str:
        if rec.calib_still[0] <= t <= rec.calib_still[1]:
            return "still"
        if rec.calib_tpose[0] <= t <= rec.calib_tpose[1]:
            return "tpose"
        return "live" if t > rec.calib_tpose[1] else "idle"

    msgs = [(float(rec.phone_t[0]) - 1e-3, {"type": "hello", "arm_span": rec.arm_span_m})]
    for k, t in enumerate(rec.phone_t):
        msgs.append((float(t), {"type": "phone", "t": float(t), "q": rec.phone_quat[k].tolist(), "a": rec.phone_acc_g[k].tolist(), "phase": phase(t)}))
    arr_w = rec.watch_arrival_t if rec.watch_arrival_t is not None else rec.watch_t
    for k, t in enumerate(rec.watch_t):
        msgs.append((float(arr_w[k]), {"type": "watch", "t": float(t), "q": rec.watch_quat[k].tolist(), "a": rec.watch_acc_g[k].tolist(), "phase": phase(t)}))
    arr_u = rec.uwb_arrival_t if rec.uwb_arrival_t is not None else rec.uwb_t
    for k, t in enumerate(rec.uwb_t):
        d = rec.uwb_distance_m[k]
        msgs.append((float(arr_u[k]), {"type": "uwb", "t": float(t), "d": None if np.isnan(d) else float(d), "phase": phase(t)}))
    msgs.sort(key=lambda m: m[0])
    return msgs


def replay(recording: Path, host: str, port: int, speed: float = 1.0, extra_lines: list[bytes] | None = None) -> int:
    """Stream a recording at ``speed`` x real time to a receiver; returns the number of lines sent."""
    from smartposer.runtime_ref.recording import load_recording

    msgs = recording_messages(load_recording(recording))
    t0_wall, t0 = time.perf_counter(), msgs[0][0]
    sent = 0
    try:
        sock = socket.create_connection((host, port), timeout=10)
    except OSError as exc:
        raise SmartPoserError(f"--to {host}:{port}: cannot connect ({exc.strerror or exc}); is `smartposer serve` running there?") from None
    with sock:
        for k, (t, msg) in enumerate(msgs):
            wait = (t - t0) / speed - (time.perf_counter() - t0_wall)
            if wait > 0:
                time.sleep(wait)
            sock.sendall(json.dumps(msg).encode() + b"\n")
            sent += 1
            if extra_lines and k == len(msgs) // 2:
                for line in extra_lines:
                    sock.sendall(line)
                    sent += 1
    return sent
