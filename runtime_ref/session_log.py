"""Session logs: a live session's samples as they arrived, one JSON object per line; written and read here.

Written by ``smartposer serve --record DIR`` (``live.recorder``) and by the Swift package's ``SessionRecorder``
on a phone; read by ``smartposer import`` (``live.session_import``). UTF-8, ``\\n``-terminated lines::

    {"format": "smartposer-session", "version": 1, "arm_span": 1.72, "start_time": "2025-01-31T10:22:03Z",
     "recorder": "smartposer serve", "wearer": "p01"}                                  the header, first
    {"type": "phone", "t": 12.345, "q": [x, y, z, w], "a": [x, y, z], "phase": "live", "rx": 0.512}
    {"type": "watch", "t": 12.351, "q": [x, y, z, w], "a": [x, y, z], "phase": "live", "rx": 0.590}
    {"type": "uwb", "t": 12.300, "d": 0.62, "phase": "live", "rx": 0.530}             d: metres or null
    {"type": "end", "samples": 1234, "over_limit": 0}                                  the last line

A sample line is the live receiver's wire message (``live/wire.py``, ``docs/wire_format.md``: ``t`` on the
devices' one clock, ``q`` Core Motion attitude x, y, z, w, ``a`` user acceleration in g) plus ``rx``: when the
recorder received it, seconds on the recorder's own monotonic clock (any origin; only differences are used:
the receiver's clock for ``serve``, the phone's uptime for ``SessionRecorder``). Lines are in arrival order.
Header: ``format``, ``version``, ``arm_span`` (metres, 1.0-2.5) and ``start_time`` (UTC, ISO 8601) are
required; ``upper_arm``, ``forearm`` (metres), ``wearer`` (at most ``MAX_WEARER`` characters) and ``recorder``
are optional. The ``end`` line is written when the session ends; a file without one was cut short.

Bounds: a log is at most ``MAX_LOG_BYTES`` (the writer stops adding samples before it, counting them in
``over_limit``; the reader refuses a larger file before reading it), a line at most ``MAX_LINE_BYTES``. The
writer never overwrites: it creates its file exclusively. The reader counts and drops bad sample lines by
reason (not JSON, a field missing or out of range: the live session's own value rules), keeping the first
one's line number and reason; a bad header is an error.
"""

from __future__ import annotations

import json
import math
import os
import time
from array import array
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, TypeGuard

import numpy as np

from .checks import as_real, check_arm_span, json_depth
from .enums import Phase, SampleKind
from .errors import InputError, SessionLogError
from .live_session import MAX_ACC_G, MAX_DISTANCE_M, QUAT_NORM_RANGE

if TYPE_CHECKING:
    from .recording import Recording

SESSION_FORMAT = "smartposer-session"
SESSION_VERSION = 1
SUFFIX = ".jsonl"
MAX_LOG_BYTES = 256 << 20
"""256 MiB: about 8 hours of the three streams (~55 lines/s, ~170 bytes each)."""
MAX_LINE_BYTES = 4096
MAX_DEPTH = 4
MAX_WEARER = 64
END_RESERVE = 256  # bytes kept free for the end line
PHASES = tuple(Phase)
_CODES: dict[str, int] = {p.value: k for k, p in enumerate(PHASES)}


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number")


def _loads(line: bytes) -> Any:
    text = line.decode("utf-8")
    if json_depth(text) > MAX_DEPTH:
        raise ValueError(f"nested deeper than {MAX_DEPTH}")
    return json.loads(text, parse_constant=_refuse_constant)


def _num(v: Any) -> TypeGuard[float]:
    """A finite real within float64 (``checks.as_real``: a 400-digit integer is refused, not overflowed)."""
    return as_real(v) is not None


# --------------------------------------------------------------------------------------------- writing


def session_header(
    arm_span: float,
    start_unix: float | None = None,
    recorder: str = "",
    wearer: str = "",
    upper_arm: float | None = None,
    forearm: float | None = None,
) -> dict[str, Any]:
    """The header object (checked: the arm span's range, the wearer's length)."""
    check_arm_span(arm_span, "arm_span")
    if len(wearer) > MAX_WEARER:
        raise InputError(f"wearer: at most {MAX_WEARER} characters, got {len(wearer)}")
    start = time.time() if start_unix is None else start_unix
    head: dict[str, Any] = {
        "format": SESSION_FORMAT,
        "version": SESSION_VERSION,
        "arm_span": float(arm_span),
        "start_time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(start)),
    }
    for key, value in (("upper_arm", upper_arm), ("forearm", forearm)):
        if value is not None:
            head[key] = float(value)
    if wearer:
        head["wearer"] = wearer
    if recorder:
        head["recorder"] = recorder
    return head


def sample_line(
    kind: str, t: float, q: Any = None, a: Any = None, d: float | None = None, phase: str = "live", rx: float = 0.0
) -> dict[str, Any]:
    """One sample as a log object: the wire message plus ``rx``."""
    if kind == SampleKind.UWB:
        return {
            "type": "uwb",
            "t": float(t),
            "d": None if d is None else float(d),
            "phase": str(phase),
            "rx": float(rx),
        }
    return {
        "type": str(kind),
        "t": float(t),
        "q": [float(x) for x in q],
        "a": [float(x) for x in a],
        "phase": str(phase),
        "rx": float(rx),
    }


def new_log_path(folder: Path, start_unix: float | None = None) -> tuple[Path, IO[bytes]]:
    """A new file in ``folder`` named by the start time (``session-20250131T102203Z-1.jsonl``), created
    exclusively (never an existing name, never through a symbolic link); returns it open for writing."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(time.time() if start_unix is None else start_unix))
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    for n in range(1, 1000):
        path = Path(folder) / f"session-{stamp}-{n}{SUFFIX}"
        try:
            fd = os.open(path, flags, 0o666)
        except FileExistsError:
            continue
        return path, os.fdopen(fd, "wb")
    raise SessionLogError(f"{folder}: 999 session logs started in the same second; refusing to make more")


class SessionLogWriter:
    """Appends samples to a new log (``new_log_path``); stops at ``max_bytes``; ``close`` writes the end line.

    Each line is flushed as written, so a receiver that is killed leaves every sample up to the last line
    (the reader reports such a file as truncated). Not thread-safe: one writer per session."""

    def __init__(self, folder: Path, header: dict[str, Any], max_bytes: int = MAX_LOG_BYTES) -> None:
        self.path, self._fh = new_log_path(folder)
        self.max_bytes = max_bytes
        self.size = 0
        self.samples = 0
        self.over_limit = 0
        self.closed = False
        self._write(header)

    def _write(self, obj: dict[str, Any]) -> None:
        data = json.dumps(obj, separators=(",", ":"), allow_nan=False).encode() + b"\n"
        self._fh.write(data)
        self._fh.flush()
        self.size += len(data)

    def write(self, obj: dict[str, Any]) -> bool:
        """One sample object (``sample_line``); False when the size limit refused it (counted)."""
        if self.closed:
            return False
        data_len = len(json.dumps(obj, separators=(",", ":"), allow_nan=False)) + 1
        if data_len > MAX_LINE_BYTES or self.size + data_len > self.max_bytes - END_RESERVE:
            self.over_limit += 1
            return False
        self._write(obj)
        self.samples += 1
        return True

    def close(self) -> Path:
        if not self.closed:
            self.closed = True
            try:
                self._write({"type": "end", "samples": self.samples, "over_limit": self.over_limit})
            finally:
                self._fh.close()
        return self.path


def log_recording(rec: Recording, folder: Path, rx_offset: float = 0.0, start_unix: float | None = None) -> Path:
    """A recording's samples as a session log in ``folder``, as a receiver would have logged them: in arrival
    order (``recording_pipeline.recording_events``, which tags each with its calibration phase), ``rx`` the
    arrival time plus ``rx_offset``. For tests and fixtures: a simulated session in the recorder's format."""
    from .recording_pipeline import recording_events

    writer = SessionLogWriter(
        folder, session_header(rec.arm_span_m, start_unix, recorder="log_recording", wearer=rec.wearer)
    )
    try:
        for e in recording_events(rec):
            writer.write(sample_line(e.kind, e.t, e.quat, e.acc_g, e.distance_m, e.phase, e.arrival + rx_offset))
    finally:
        writer.close()
    return writer.path


# --------------------------------------------------------------------------------------------- reading


@dataclass
class Stream:
    """One sensor's samples in file (arrival) order."""

    t: np.ndarray  # (N,)
    rx: np.ndarray  # (N,)
    phase: np.ndarray  # (N,) index into ``PHASES``
    quat: np.ndarray | None = None  # (N, 4) x, y, z, w (phone, watch)
    acc_g: np.ndarray | None = None  # (N, 3)
    distance_m: np.ndarray | None = None  # (N,) NaN = no reading (uwb)

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class SessionLog:
    source: str
    header: dict[str, Any]
    phone: Stream
    watch: Stream
    uwb: Stream
    lines: int  # every line, the header and the end line included
    complete: bool  # the end line is there
    dropped: Counter[str] = field(default_factory=Counter)  # bad sample lines by reason
    first_bad: str = ""  # "line 12: field 'q' ..." of the first dropped line
    over_limit: int = 0  # the end line's count of samples the recorder dropped at its size limit

    @property
    def arm_span(self) -> float:
        return float(self.header["arm_span"])

    @property
    def samples(self) -> int:
        return len(self.phone) + len(self.watch) + len(self.uwb)


def _check_header(obj: Any, where: str) -> dict[str, Any]:
    if not isinstance(obj, dict) or obj.get("format") != SESSION_FORMAT:
        raise SessionLogError(f"{where}: line 1: field 'format' missing or not {SESSION_FORMAT!r} (not a session log)")
    version = obj.get("version")
    if isinstance(version, bool) or version != SESSION_VERSION:
        raise SessionLogError(f"{where}: line 1: field 'version' is {version!r}, this toolkit reads {SESSION_VERSION}")
    span = obj.get("arm_span")
    if not _num(span):
        raise SessionLogError(f"{where}: line 1: field 'arm_span' must be a number (metres)")
    try:
        check_arm_span(float(span), "arm_span")
    except InputError as exc:
        raise SessionLogError(f"{where}: line 1: {exc}") from None
    if not isinstance(obj.get("start_time"), str) or len(obj["start_time"]) > 64:
        raise SessionLogError(f"{where}: line 1: field 'start_time' must be an ISO 8601 time (text)")
    for key in ("upper_arm", "forearm"):
        if obj.get(key) is not None and not (_num(obj[key]) and 0.05 < obj[key] < 1.5):
            raise SessionLogError(f"{where}: line 1: field {key!r} must be metres (0.05-1.5), got {obj[key]!r}")
    for key, cap in (("wearer", MAX_WEARER), ("recorder", 200)):
        if key in obj and not (isinstance(obj[key], str) and len(obj[key]) <= cap):
            raise SessionLogError(f"{where}: line 1: field {key!r} must be text of at most {cap} characters")
    return obj


def _vec(obj: dict, key: str, n: int) -> list[float]:
    v = obj.get(key)
    if not isinstance(v, list) or len(v) != n or not all(_num(x) for x in v):
        raise ValueError(f"field {key!r} must be a list of {n} finite numbers")
    return [float(x) for x in v]


class _Columns:
    def __init__(self, width_q: bool) -> None:
        self.t, self.rx, self.phase = array("d"), array("d"), array("b")
        self.q, self.a, self.d = array("d"), array("d"), array("d")
        self.width_q = width_q

    def stream(self) -> Stream:
        t, rx, ph = np.frombuffer(self.t), np.frombuffer(self.rx), np.frombuffer(self.phase, np.int8).astype(np.int64)
        if self.width_q:
            return Stream(t, rx, ph, np.frombuffer(self.q).reshape(-1, 4), np.frombuffer(self.a).reshape(-1, 3))
        return Stream(t, rx, ph, distance_m=np.frombuffer(self.d))


def _sample(obj: Any, cols: dict[str, _Columns]) -> None:
    """Check one sample object and append it; ``ValueError`` (reason) for a bad one, nothing appended."""
    if not isinstance(obj, dict):
        raise ValueError("not a JSON object")
    kind = obj.get("type")
    if not isinstance(kind, str) or kind not in cols:  # a list or an object is unhashable: not a kind either
        raise ValueError(f"field 'type' is {str(kind)[:20]!r}, not phone, watch, uwb or end")
    t, rx = obj.get("t"), obj.get("rx")
    if not _num(t) or abs(t) > 1e12:
        raise ValueError("field 't' must be a finite number of seconds")
    if not _num(rx):
        raise ValueError("field 'rx' must be a finite number of seconds")
    phase = obj.get("phase", "live")
    if not isinstance(phase, str) or phase not in _CODES:
        raise ValueError(f"field 'phase' is {str(phase)[:20]!r}, not one of {', '.join(PHASES)}")
    c = cols[kind]
    if kind == SampleKind.UWB:
        d = obj.get("d")
        if d is not None and not (_num(d) and 0.0 <= d <= MAX_DISTANCE_M):
            raise ValueError(f"field 'd' must be null or metres within 0-{MAX_DISTANCE_M:g}")
        c.d.append(math.nan if d is None else float(d))
    else:
        q, a = _vec(obj, "q", 4), _vec(obj, "a", 3)
        norm = math.sqrt(sum(x * x for x in q))
        if not QUAT_NORM_RANGE[0] <= norm <= QUAT_NORM_RANGE[1]:
            raise ValueError(f"field 'q' is not a unit quaternion (norm {norm:.3g})")
        if max(abs(x) for x in a) > MAX_ACC_G:
            raise ValueError(f"field 'a' beyond {MAX_ACC_G:g} g")
        c.q.extend(x / norm for x in q)
        c.a.extend(a)
    c.t.append(float(t))
    c.rx.append(float(rx))
    c.phase.append(_CODES[phase])


def read_session_log(path: str | os.PathLike) -> SessionLog:
    """A session log, bounded: a regular file (not a symbolic link) of at most ``MAX_LOG_BYTES``, read line by
    line (each at most ``MAX_LINE_BYTES``). The header must be valid (``SessionLogError`` naming line 1 and
    the field); bad sample lines and anything after the end line are counted in ``dropped`` by reason."""
    path = Path(path)
    where = str(path)
    if path.is_symlink():
        raise SessionLogError(f"{where}: session log is a symbolic link; give the file itself")
    if not path.exists():
        raise SessionLogError(f"{where}: session log not found")
    if not path.is_file():
        raise SessionLogError(f"{where}: session log is not a regular file")
    size = path.stat().st_size
    if size > MAX_LOG_BYTES:
        raise SessionLogError(f"{where}: session log of {size} bytes (at most {MAX_LOG_BYTES}); refused before reading")
    cols = {"phone": _Columns(True), "watch": _Columns(True), "uwb": _Columns(False)}
    dropped: Counter[str] = Counter()
    first_bad = ""
    header: dict[str, Any] | None = None
    complete = False
    over_limit = 0
    n = 0
    with open(path, "rb") as fh:
        while True:
            line = fh.readline(MAX_LINE_BYTES + 1)
            if not line:
                break
            n += 1
            reason = ""
            if len(line) > MAX_LINE_BYTES:
                while line and not line.endswith(b"\n"):
                    line = fh.readline(MAX_LINE_BYTES + 1)
                reason = f"line longer than {MAX_LINE_BYTES} bytes"
            elif not line.endswith(b"\n"):
                reason = "cut short (no newline: the file was truncated)"
            if header is None:
                if reason:
                    raise SessionLogError(f"{where}: line 1: {reason}; not a session log header")
                try:
                    obj = _loads(line)
                except (UnicodeDecodeError, ValueError, RecursionError):
                    raise SessionLogError(f"{where}: line 1: not JSON (not a session log)") from None
                header = _check_header(obj, where)
                continue
            if not reason:
                try:
                    obj = _loads(line)
                    if complete:
                        reason = "after the end line"
                    elif isinstance(obj, dict) and obj.get("type") == "end":
                        over_limit = _end_count(obj)
                        complete = True
                        continue
                    else:
                        _sample(obj, cols)
                        continue
                except UnicodeDecodeError:
                    reason = "not UTF-8"
                except RecursionError:
                    reason = "nested too deep"
                except ValueError as exc:
                    reason = str(exc) if not isinstance(exc, json.JSONDecodeError) else "not JSON"
            key = reason.split(" (")[0]
            dropped[key] += 1
            if not first_bad:
                first_bad = f"line {n}: {reason}"
    if header is None:
        raise SessionLogError(f"{where}: empty file (no header line; not a session log)")
    return SessionLog(
        where,
        header,
        cols["phone"].stream(),
        cols["watch"].stream(),
        cols["uwb"].stream(),
        n,
        complete,
        dropped,
        first_bad,
        over_limit,
    )


def _end_count(obj: dict) -> int:
    """The end line's ``over_limit``: absent (0) or a whole count; else the line is a bad one."""
    v = obj.get("over_limit", 0)
    x = as_real(v)
    if x is None or isinstance(v, float) and not v.is_integer() or not 0 <= x <= MAX_LOG_BYTES:
        raise ValueError("end line: field 'over_limit' must be a count of samples")
    return int(x)
