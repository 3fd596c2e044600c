"""The live receiver's wire format: what an iOS app (or ``smartposer replay``) sends to ``smartposer serve``.

TCP, UTF-8 **JSON lines**, one object per line, at most ``MAX_LINE`` bytes, one connection per session::

    {"type": "hello", "arm_span": 1.72, "token": "...", "upper_arm": 0.32, "forearm": 0.25}   once, first
    {"type": "phone", "t": 12.345, "q": [x, y, z, w], "a": [x, y, z], "phase": "live"}
    {"type": "watch", "t": 12.351, "q": [x, y, z, w], "a": [x, y, z], "phase": "live"}
    {"type": "uwb",   "t": 12.300, "d": 0.62, "phase": "live"}                  d: metres or null

``hello``: ``arm_span`` metres (1.0-2.5), ``token`` the receiver's (printed by ``smartposer serve``; also
``SMARTPOSER_TOKEN``), optional ``upper_arm`` / ``forearm`` metres (default: from the arm span). A session
that does not start with a valid hello is refused and closed. ``t``: seconds on one clock for all three
streams; ``q``: Core Motion attitude quaternion (x, y, z, w); ``a``: Core Motion user acceleration in g,
device frame. ``phase``: ``"still"`` (side by side), ``"tpose"``, ``"live"``, or ``"idle"`` (ignored). Numbers
are JSON numbers (``true`` is not 1; integers of more than ``MAX_INT_DIGITS`` digits and NaN are refused).

Each line is parsed with bounds before ``json.loads`` (size, then nesting depth ``MAX_DEPTH``), and every
line is counted once, whatever its bytes (not UTF-8, lone surrogates, blank): a sample accepted by the
session, or dropped by reason.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from smartposer.runtime_ref.checks import json_depth
from smartposer.runtime_ref.errors import WireError

MAX_LINE = 4096
MAX_DEPTH = 4
MAX_INT_DIGITS = 20


@dataclass(frozen=True)
class Hello:
    arm_span: float
    token: str
    upper_arm: float | None = None
    forearm: float | None = None


@dataclass(frozen=True)
class Sample:
    kind: str
    t: float
    q: list[float] | None = None
    a: list[float] | None = None
    d: float | None = None
    phase: str = "live"


def _int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise WireError("malformed", f"integer of {len(text)} digits")
    return int(text)


def _constant(name: str) -> float:
    raise WireError("malformed", f"{name} is not a number this format takes")


def _number(v: Any, field: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise WireError("malformed", f"field {field!r} must be a finite number")
    return float(v)


def _vec(msg: dict, key: str, n: int) -> list[float]:
    v = msg.get(key)
    if not isinstance(v, list) or len(v) != n:
        raise WireError("malformed", f"field {key!r} must be a list of {n} numbers")
    return [_number(x, key) for x in v]


def parse_line(line: bytes) -> Hello | Sample:
    """One line -> a ``Hello`` or a ``Sample``; anything else raises ``WireError`` (with its counter name)."""
    if len(line) > MAX_LINE:
        raise WireError("oversized", f"line of {len(line)} bytes (at most {MAX_LINE})")
    try:
        text = line.decode("utf-8")
    except UnicodeDecodeError:
        raise WireError("malformed", "not UTF-8") from None
    if json_depth(text) > MAX_DEPTH:
        raise WireError("malformed", f"nested deeper than {MAX_DEPTH}")
    try:
        msg = json.loads(text, parse_int=_int, parse_constant=_constant)
    except (json.JSONDecodeError, RecursionError):
        raise WireError("malformed", "not JSON") from None
    if not isinstance(msg, dict):
        raise WireError("malformed", "not a JSON object")
    kind = msg.get("type")
    if kind == "hello":
        span = _number(msg.get("arm_span"), "arm_span")
        token = msg.get("token", "")
        if not isinstance(token, str):
            raise WireError("malformed", "field 'token' must be text")
        try:
            token.encode("utf-8")
        except UnicodeEncodeError:  # JSON's \ud800 escapes: text that is not Unicode
            raise WireError("malformed", "field 'token' is not valid Unicode text") from None
        bones = [None if msg.get(k) is None else _number(msg.get(k), k) for k in ("upper_arm", "forearm")]
        return Hello(span, token, *bones)
    if kind not in ("phone", "watch", "uwb"):
        raise WireError("malformed", f"unknown type {kind!r}")
    t = _number(msg.get("t"), "t")
    phase = msg.get("phase", "live")
    if phase not in ("still", "tpose", "live", "idle"):
        raise WireError("malformed", f"unknown phase {phase!r}")
    if kind == "uwb":
        d = msg.get("d")
        return Sample("uwb", t, d=None if d is None else _number(d, "d"), phase=phase)
    return Sample(kind, t, _vec(msg, "q", 4), _vec(msg, "a", 3), phase=phase)


def hello_line(arm_span: float, token: str, upper_arm: float | None = None, forearm: float | None = None) -> bytes:
    msg: dict[str, Any] = {"type": "hello", "arm_span": float(arm_span), "token": token}
    if upper_arm is not None:
        msg["upper_arm"] = float(upper_arm)
    if forearm is not None:
        msg["forearm"] = float(forearm)
    return json.dumps(msg).encode() + b"\n"


def event_line(e) -> bytes:
    """A ``runtime_ref.session.SampleEvent`` as one wire line."""
    if e.kind == "uwb":
        msg: dict[str, Any] = {"type": "uwb", "t": e.t, "d": e.distance_m, "phase": e.phase}
    else:
        msg = {
            "type": e.kind,
            "t": e.t,
            "q": np.asarray(e.quat, float).tolist(),
            "a": np.asarray(e.acc_g, float).tolist(),
            "phase": e.phase,
        }
    return json.dumps(msg).encode() + b"\n"
