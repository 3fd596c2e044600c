"""The frame assembler: phone, watch and UWB streams merged onto the 25 Hz clock (the Swift side mirrors it).

Rules (documented limits in the class attributes):

* **Clock**: every phone sample makes one frame, at the phone sample's timestamp.
* **Watch**: the watch sample *nearest in time* to the frame (no interpolation: attitude and acceleration
  come from one real sample). The watch's samples arrive late over WatchConnectivity, so a frame waits
  until a watch sample at or after its time has arrived, or until a phone sample more than
  ``WATCH_WAIT_S`` newer arrives, whichever is first; then it uses the nearest sample received.
  ``watch_stale`` when that sample is more than ``WATCH_STALE_S`` from the frame (or none exists).
* **UWB**: the most recent valid distance received with a timestamp at or before the frame (the paper's
  hold); a NaN reading (Nearby Interaction reported none) holds the previous value. ``uwb_age_s`` is the
  hold's age; ``uwb_stale`` when it exceeds ``UWB_STALE_S`` or no reading has been received yet.
* Timestamps are seconds on one clock for all three streams. Phone timestamps (the frame clock) must
  increase. Watch and UWB samples may arrive out of order (a radio and WatchConnectivity reorder them):
  they are kept sorted by timestamp, and a late one still serves every frame not yet assembled. A
  repeated timestamp, or a NaN/inf one, raises ``InputError``; after any error the assembler is unchanged.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from .checks import as_float_array
from .errors import InputError
from .rotations import check_quaternions


@dataclass(frozen=True)
class AssembledFrame:
    t: float
    phone_quat: np.ndarray  # (4,) x, y, z, w
    phone_acc_g: np.ndarray  # (3,) user acceleration, device frame, g
    watch_quat: np.ndarray
    watch_acc_g: np.ndarray
    watch_dt: float  # watch sample time - frame time (NaN when no watch sample yet)
    distance_m: float  # held UWB distance (NaN before the first reading)
    uwb_age_s: float  # frame time - time of that reading (inf before the first reading)
    watch_stale: bool
    uwb_stale: bool

    @property
    def usable(self) -> bool:
        """Both streams fresh: the frame may enter the model."""
        return not (self.watch_stale or self.uwb_stale)


class FrameAssembler:
    WATCH_STALE_S: float = 0.2
    """A frame whose nearest watch sample is further than this (5 frames) is ``watch_stale``."""
    UWB_STALE_S: float = 1.0
    """A UWB hold older than this (5 missed ~5 Hz readings) is ``uwb_stale``."""
    WATCH_WAIT_S: float = 0.12
    """How long a frame waits for a late watch sample before it is assembled with what has arrived."""

    def __init__(
        self, watch_stale_s: float | None = None, uwb_stale_s: float | None = None, watch_wait_s: float | None = None
    ) -> None:
        self.watch_stale_s = self.WATCH_STALE_S if watch_stale_s is None else float(watch_stale_s)
        self.uwb_stale_s = self.UWB_STALE_S if uwb_stale_s is None else float(uwb_stale_s)
        self.watch_wait_s = self.WATCH_WAIT_S if watch_wait_s is None else float(watch_wait_s)
        self._pending: deque[tuple[float, np.ndarray, np.ndarray]] = deque()
        self._watch: deque[tuple[float, np.ndarray, np.ndarray]] = deque(maxlen=64)
        self._uwb: deque[tuple[float, float]] = deque(maxlen=64)  # valid readings only
        self._last = {"phone": -np.inf, "watch": -np.inf, "uwb": -np.inf}
        self.count = {"phone": 0, "watch": 0, "uwb": 0}

    def _time(self, stream: str, t: Any, held: deque | None = None) -> float:
        try:
            value = float(t)
        except (TypeError, ValueError):
            raise InputError(f"{stream} sample {self.count[stream]}: timestamp {t!r} is not a number") from None
        if not np.isfinite(value):
            raise InputError(f"{stream} sample {self.count[stream]}: timestamp is not finite")
        if held is not None:
            if any(h[0] == value for h in held):
                raise InputError(
                    f"{stream} sample {self.count[stream]}: timestamp {value:.6f} s repeats an earlier sample"
                )
            return value
        if value <= self._last[stream]:
            raise InputError(
                f"{stream} sample {self.count[stream]}: timestamp {value:.6f} s is not after the previous one "
                f"({self._last[stream]:.6f} s); timestamps must increase"
            )
        return value

    def push_phone(self, t: Any, quat: Any, acc_g: Any) -> list[AssembledFrame]:
        i = self.count["phone"]
        value = self._time("phone", t)
        q = check_quaternions(quat, "phone_quat", index=i)
        a = as_float_array(acc_g, "phone_acc", (3,), index=i)
        self._last["phone"], self.count["phone"] = value, i + 1
        self._pending.append((value, q, a))
        return self._drain(phone_now=value)

    def push_watch(self, t: Any, quat: Any, acc_g: Any) -> list[AssembledFrame]:
        i = self.count["watch"]
        value = self._time("watch", t, held=self._watch)
        q = check_quaternions(quat, "watch_quat", index=i)
        a = as_float_array(acc_g, "watch_acc", (3,), index=i)
        self._last["watch"], self.count["watch"] = max(value, self._last["watch"]), i + 1
        _insert_sorted(self._watch, (value, q, a))
        return self._drain(phone_now=self._last["phone"])

    def push_uwb(self, t: Any, distance_m: Any) -> list[AssembledFrame]:
        i = self.count["uwb"]
        value = self._time("uwb", t, held=self._uwb)
        try:
            d = float(np.nan if distance_m is None else distance_m)
        except (TypeError, ValueError):
            raise InputError(f"uwb sample {i}: distance {distance_m!r} is not a number") from None
        if np.isinf(d) or d < 0:
            raise InputError(f"uwb sample {i}: distance {d!r} m is not a valid range")
        self._last["uwb"], self.count["uwb"] = max(value, self._last["uwb"]), i + 1
        if not np.isnan(d):
            _insert_sorted(self._uwb, (value, d))
        return self._drain(phone_now=self._last["phone"])

    def flush(self) -> list[AssembledFrame]:
        """Assemble every waiting frame with what has arrived (end of a recording)."""
        return self._drain(phone_now=np.inf)

    def _drain(self, phone_now: float) -> list[AssembledFrame]:
        out = []
        latest_watch = self._watch[-1][0] if self._watch else -np.inf
        while self._pending:
            t = self._pending[0][0]
            if latest_watch < t and phone_now <= t + self.watch_wait_s:
                break  # a nearer watch sample may still arrive
            out.append(self._assemble(*self._pending.popleft()))
        return out

    def _assemble(self, t: float, q: np.ndarray, a: np.ndarray) -> AssembledFrame:
        if self._watch:
            times = np.array([w[0] for w in self._watch])
            k = int(np.argmin(np.abs(times - t)))
            wt, wq, wa = self._watch[k]
            watch_dt = wt - t
        else:
            wq, wa, watch_dt = np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), np.nan
        held = [(ut, d) for ut, d in self._uwb if ut <= t]
        if held:
            ut, d = held[-1]
            age = t - ut
        else:
            d, age = np.nan, np.inf
        return AssembledFrame(
            t=t,
            phone_quat=q,
            phone_acc_g=a,
            watch_quat=wq,
            watch_acc_g=wa,
            watch_dt=float(watch_dt),
            distance_m=float(d),
            uwb_age_s=float(age),
            watch_stale=not (abs(watch_dt) <= self.watch_stale_s),
            uwb_stale=not (age <= self.uwb_stale_s),
        )


def _insert_sorted(buf: deque, item: tuple) -> None:
    """Append, or insert a late (older) sample at its place; the bounded deque drops the oldest."""
    if not buf or item[0] > buf[-1][0]:
        buf.append(item)
        return
    k = len(buf)
    while k > 0 and buf[k - 1][0] > item[0]:
        k -= 1
    if len(buf) == buf.maxlen:
        buf.popleft()
        k -= 1
    buf.insert(max(k, 0), item)


def assemble_streams(
    phone: tuple[np.ndarray, np.ndarray, np.ndarray],
    watch: tuple[np.ndarray, np.ndarray, np.ndarray],
    uwb: tuple[np.ndarray, np.ndarray],
    watch_arrival: np.ndarray | None = None,
    uwb_arrival: np.ndarray | None = None,
    assembler: FrameAssembler | None = None,
) -> list[AssembledFrame]:
    """Offline: feed whole streams in arrival order (a sample's arrival time defaults to its timestamp)
    through a live ``FrameAssembler``, so training sees exactly what a live app sees."""
    asm = assembler or FrameAssembler()
    pt, pq, pa = phone
    wt, wq, wa = watch
    ut, ud = uwb
    events = [(float(t), 0, k) for k, t in enumerate(pt)]
    events += [(float(t), 1, k) for k, t in enumerate(wt if watch_arrival is None else watch_arrival)]
    events += [(float(t), 2, k) for k, t in enumerate(ut if uwb_arrival is None else uwb_arrival)]
    events.sort()
    frames: list[AssembledFrame] = []
    for _, kind, k in events:
        if kind == 0:
            frames += asm.push_phone(pt[k], pq[k], pa[k])
        elif kind == 1:
            frames += asm.push_watch(wt[k], wq[k], wa[k])
        else:
            frames += asm.push_uwb(ut[k], ud[k])
    return frames + asm.flush()
