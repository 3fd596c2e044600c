"""``smartposer replay``: a recording streamed to a receiver as a phone would send it (``live.wire``)."""

from __future__ import annotations

import socket
import time
from pathlib import Path

from smartposer.runtime_ref import SmartPoserError
from smartposer.runtime_ref.recording import load_recording
from smartposer.runtime_ref.recording_pipeline import recording_events

from .wire import event_line, hello_line


def recording_lines(rec, token: str) -> list[tuple[float, bytes]]:
    """(send time, line) for a whole recording: the hello, then every sample in arrival order."""
    events = recording_events(rec)
    lines = [(events[0].arrival - 1e-3, hello_line(rec.arm_span_m, token))]
    return lines + [(e.arrival, event_line(e)) for e in events]


def replay(
    recording: Path, host: str, port: int, speed: float = 1.0, token: str = "", extra_lines: list[bytes] | None = None
) -> int:
    """Stream a recording at ``speed`` x real time to a receiver; returns the number of lines sent."""
    if not speed > 0:
        raise SmartPoserError(f"speed {speed!r}: must be a positive number")
    lines = recording_lines(load_recording(recording), token)
    t0_wall, t0 = time.perf_counter(), lines[0][0]
    sent = 0
    try:
        sock = socket.create_connection((host, port), timeout=10)
    except OSError as exc:
        raise SmartPoserError(
            f"--to {host}:{port}: cannot connect ({exc.strerror or exc}); is `smartposer serve` running there?"
        ) from None
    with sock:
        try:
            for k, (t, line) in enumerate(lines):
                wait = (t - t0) / speed - (time.perf_counter() - t0_wall)
                if wait > 0:
                    time.sleep(wait)
                sock.sendall(line)
                sent += 1
                if extra_lines and k == len(lines) // 2:
                    for extra in extra_lines:
                        sock.sendall(extra)
                        sent += 1
        except OSError as exc:
            raise SmartPoserError(
                f"--to {host}:{port}: the receiver closed the connection after {sent} lines "
                f"({exc.strerror or exc}); a wrong token, or another session is active"
            ) from None
    return sent
