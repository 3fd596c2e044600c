"""A live session, the Python twin of Swift's ``SmartPoserSession``: raw phone, watch and UWB samples in, tagged
with their calibration phase; poses out. An app embedding runtime_ref calls ``push_phone``, ``push_watch`` and
``push_uwb``; the live receiver (``smartposer.live``) parses its wire format into calls of ``push``, which takes
the sample's kind as data.

Everything is bounded and nothing one sample does can stop the session:

* Each sample is either accepted or dropped and counted by reason (``SessionStats.dropped``); a dropped
  sample leaves the session as it was. Values are checked before they are kept: a quaternion must be
  finite with a norm within ``QUAT_NORM_RANGE``, 1 +- ``layout.QUATERNION_NORM_TOLERANCE`` (the one rule of
  every quaternion check, the Swift session's included; it is normalised), an acceleration finite and within
  ``MAX_ACC_G``, a distance finite and within ``MAX_DISTANCE_M`` (or None: no reading).
* Calibration keeps at most ``MAX_PHASE_SAMPLES`` per device and phase (the latest), uses only good
  samples, leaves out outliers (``calibration``: one sample off by more than the still spread cannot fail
  it; ``stats.calibration_outliers``), and runs once live samples of both devices are in (the watch's
  arrive late); live samples wait for it in a queue of at most ``MAX_WAITING``.
* A failed calibration is not final: the failed phase's samples are forgotten (``stats.calibration_error``
  says which and why), live samples are dropped (``calibration_failed``) until new samples of a
  calibration phase arrive (the user repeats it), and then calibration runs again.
* A timestamp more than ``MAX_LEAD_S`` ahead of every stream's latest is refused alone (``future``),
  unless a second stream confirms the new time (a real pause of the whole session): one bad clock value
  cannot move the session's clock and lock the other samples out.
* Poses are kept in a ring of ``HISTORY`` (a day at 25 Hz would be ~1.5 GiB).

Real time (``realtime=True``, the live receiver's mode): a push never runs the model. The window that a
push makes due joins the pending ones, and another thread calls ``predict_pending``: the pending windows
still fresh (at most ``MAX_PENDING``, at most ``MAX_PENDING_AGE_S`` old; the newest always) are predicted in
one batched call and the stale ones counted in ``stats.skipped_windows``, so latency stays bounded on a
starved CPU.
Either way ``stats.latency`` holds, for the last ``LATENCY_HISTORY`` poses, the time from the push that
made a window due to its pose (the session's ``clock``, injectable) as p50 / p99. A lock makes each push,
``predict_pending`` and ``snapshot`` atomic: one thread pushes, one predicts, any may read.
"""

from __future__ import annotations

import math
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import layout
from .assembler import AssembledFrame, FrameAssembler
from .calibration import Calibration, calibrate
from .checks import as_real
from .enums import CALIBRATION_PHASES, Phase, SampleKind
from .errors import CalibrationError, SmartPoserError
from .recording_pipeline import frame_features
from .runtime import PoseRuntime
from .streaming_poser import DueWindow, StreamingPoser, StreamPose

PHASES = tuple(Phase)
KINDS = tuple(SampleKind)
QUAT_NORM_RANGE = (1.0 - layout.QUATERNION_NORM_TOLERANCE, 1.0 + layout.QUATERNION_NORM_TOLERANCE)
MAX_ACC_G = 16.0  # a watch's accelerometer range; beyond it a value is not a measurement
MAX_DISTANCE_M = 20.0  # Nearby Interaction's useful range is ~9 m; a reading beyond this is not a distance
MAX_PHASE_SAMPLES = 1500  # 60 s at 25 Hz per device and calibration phase
MAX_WAITING = 500  # live samples waiting for calibration (~7 s of all three streams)
MAX_LEAD_S = 5.0
HISTORY = 1500  # poses kept: the last minute
#: real time: due windows kept for the next batched prediction, and how old (since their sample arrived) they
#: may be; older ones are skipped (a batch of three windows costs little more than one).
MAX_PENDING = 3
MAX_PENDING_AGE_S = 0.04
LATENCY_HISTORY = 1500  # latencies kept for p50 / p99: the last minute of poses


@dataclass
class SessionStats:
    """Counters of one session. Every pushed sample is counted once: ``accepted`` or ``dropped[reason]``."""

    accepted: int = 0
    dropped: Counter[str] = field(default_factory=Counter)
    stale_frames: int = 0  # assembled frames whose watch or UWB data was stale (not pushed into the window)
    refused_frames: int = 0  # frames whose features the runtime refused (e.g. a distance far beyond the arm)
    calibrations_failed: int = 0
    calibration_error: str | None = None  # why the last calibration failed (None once one succeeded)
    calibration_outliers: Counter[str] = field(default_factory=Counter)  # samples left out, by phase and device
    poses: int = 0
    windows_due: int = 0  # windows whose pose was due: poses + skipped_windows (+ one pending)
    skipped_windows: int = 0  # real time: due windows replaced by a newer one before the model got to them
    latencies_s: deque[float] = field(default_factory=lambda: deque(maxlen=LATENCY_HISTORY))

    def latency(self) -> dict[str, Any]:
        """p50 / p99 (seconds) of the last ``LATENCY_HISTORY`` poses' latencies, and how many there are."""
        if not self.latencies_s:
            return {"p50_s": None, "p99_s": None, "n": 0}
        p50, p99 = np.percentile(np.asarray(self.latencies_s), [50, 99])
        return {"p50_s": round(float(p50), 6), "p99_s": round(float(p99), 6), "n": len(self.latencies_s)}

    def to_dict(self) -> dict[str, Any]:
        """The counters the Swift session keeps too (the conformance fixture compares them)."""
        return {
            "accepted": self.accepted,
            "dropped": dict(self.dropped),
            "dropped_total": sum(self.dropped.values()),
            "stale_frames": self.stale_frames,
            "refused_frames": self.refused_frames,
            "calibrations_failed": self.calibrations_failed,
            "poses": self.poses,
        }

    def to_full_dict(self) -> dict[str, Any]:
        """``to_dict`` and this side's own: calibration details, real-time counters and latency."""
        return {
            **self.to_dict(),
            "calibration_error": self.calibration_error,
            "calibration_outliers": dict(self.calibration_outliers),
            "windows_due": self.windows_due,
            "skipped_windows": self.skipped_windows,
            "latency": self.latency(),
        }


def _finite_vec(v: Any, n: int) -> np.ndarray | None:
    """``n`` finite real numbers (numpy's or Python's, as a list or an array), or None: by type first, so
    text ("1") and booleans are refused, not converted, and an integer beyond float64 (an object array) too."""
    try:
        arr = np.asarray(v)
    except (TypeError, ValueError, OverflowError):
        return None
    if arr.dtype.kind not in "fiu" or arr.shape != (n,):
        return None
    arr = arr.astype(np.float64)
    if not np.isfinite(arr).all():
        return None
    return arr


class SmartPoserSession:
    """One wearer's live session: calibrate from the tagged phases, then stream poses (metres, n-5th frame)."""

    def __init__(
        self,
        runtime: PoseRuntime,
        arm_span: float,
        upper_arm_m: float | None = None,
        forearm_m: float | None = None,
        history: int = HISTORY,
        realtime: bool = False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        """``realtime``: pushes only take windows, ``predict_pending`` predicts the newest (module docstring);
        ``clock``: seconds, for the latencies."""
        self.runtime = runtime
        self.realtime = realtime
        self._clock = clock
        self._lock = threading.Lock()
        self._pending: deque[tuple[DueWindow, float]] = deque()
        self._arrival = 0.0  # the clock at the current push
        self._generation = 0  # calibration-phase samples taken so far
        self._failed_at: int | None = None  # _generation when calibration last failed
        self.stream = StreamingPoser(runtime, arm_span, upper_arm_m, forearm_m)  # checks the span and bones
        self.arm_span = self.stream.arm_span
        self.stats = SessionStats()
        self.poses: deque[StreamPose] = deque(maxlen=history)
        self.calibration: Calibration | None = None
        self._phase: dict[str, dict[str, deque[tuple[Any, ...]]]] = {
            p: {SampleKind.PHONE: deque(maxlen=MAX_PHASE_SAMPLES), SampleKind.WATCH: deque(maxlen=MAX_PHASE_SAMPLES)}
            for p in CALIBRATION_PHASES
        }
        self._assembler = FrameAssembler()
        self._waiting: deque[tuple[str, tuple[Any, ...]]] = deque()
        self._live_seen: set[str] = set()
        self._latest: dict[str, float] = {}
        self._jump: tuple[str, float] | None = None

    # -- input ---------------------------------------------------------------------------------------
    def _drop(self, reason: str) -> list[StreamPose]:
        self.stats.dropped[reason] += 1
        return []

    def _clock_ok(self, kind: str, t: float) -> bool:
        """False for a timestamp far ahead of every stream, unless another stream confirms it."""
        if not self._latest:
            return True
        newest = max(self._latest.values())
        if t <= newest + MAX_LEAD_S:
            return True
        if self._jump is not None and self._jump[0] != kind and abs(self._jump[1] - t) < MAX_LEAD_S:
            self._jump = None
            return True
        self._jump = (kind, t)
        return False

    def push_phone(self, t: float, q: Any, a: Any, phase: Phase | str = Phase.LIVE) -> list[StreamPose]:
        """One phone sample: time (s), Core Motion attitude quaternion (x, y, z, w), user acceleration (g); the
        poses it completed."""
        return self.push(SampleKind.PHONE, t, q=q, a=a, phase=phase)

    def push_watch(self, t: float, q: Any, a: Any, phase: Phase | str = Phase.LIVE) -> list[StreamPose]:
        """One watch sample, as ``push_phone``."""
        return self.push(SampleKind.WATCH, t, q=q, a=a, phase=phase)

    def push_uwb(self, t: float, d: float | None, phase: Phase | str = Phase.LIVE) -> list[StreamPose]:
        """One UWB reading: time (s) and phone-watch distance (m), or None for no reading."""
        return self.push(SampleKind.UWB, t, d=d, phase=phase)

    def push(
        self,
        kind: SampleKind | str,
        t: Any,
        q: Any = None,
        a: Any = None,
        d: Any = None,
        phase: Phase | str = Phase.LIVE,
    ) -> list[StreamPose]:
        """One sample of any kind (the receiver's form: the kind comes from the wire); returns the poses it
        completed (often none; always none in real-time mode). Never raises for a bad sample: it is counted
        in ``stats.dropped`` by reason."""
        with self._lock:
            self._arrival = self._clock()
            return self._push(kind, t, q, a, d, phase)

    def _push(self, kind: Any, t: Any, q: Any, a: Any, d: Any, phase: Any) -> list[StreamPose]:
        if not isinstance(kind, str) or kind not in KINDS:
            return self._drop("unknown_kind")
        if not isinstance(phase, str) or phase not in PHASES:
            return self._drop("unknown_phase")
        # numbers by the one rule (``checks.as_real``): numpy scalars (np.float32, np.int64) are numbers too,
        # and a 400-digit integer is a bad sample, not an OverflowError
        t = as_real(t)
        if t is None or abs(t) > 1e12:
            return self._drop("bad_timestamp")
        if kind == "uwb":
            dv = None if d is None else as_real(d)
            if d is not None and (dv is None or not 0.0 <= dv <= MAX_DISTANCE_M):
                return self._drop("bad_distance")
            sample: tuple[Any, ...] = (t, dv)
        else:
            qv, av = _finite_vec(q, 4), _finite_vec(a, 3)
            if qv is None or not QUAT_NORM_RANGE[0] <= float(np.linalg.norm(qv)) <= QUAT_NORM_RANGE[1]:
                return self._drop("bad_quaternion")
            if av is None or float(np.abs(av).max()) > MAX_ACC_G:
                return self._drop("bad_acceleration")
            sample = (t, qv / np.linalg.norm(qv), av)
        if phase == "idle":
            self.stats.accepted += 1
            return []
        if phase in CALIBRATION_PHASES:
            if kind != "uwb":
                self._phase[phase][kind].append(sample)
                self._generation += 1
            self.stats.accepted += 1
            return []
        if not self._clock_ok(kind, t):
            return self._drop("future_timestamp")
        if self.calibration is None:
            if self._failed_at is not None and self._failed_at == self._generation:
                return self._drop("calibration_failed")  # until a calibration phase is repeated
            if len(self._waiting) >= MAX_WAITING:
                self._waiting.popleft()
                self.stats.dropped["waiting_overflow"] += 1
                self.stats.accepted -= 1  # that sample, counted accepted on arrival, is now dropped
            self._waiting.append((kind, sample))
            self._live_seen.add(kind)
            self._latest[kind] = max(t, self._latest.get(kind, -math.inf))
            self.stats.accepted += 1
            if not {"phone", "watch"} <= self._live_seen:
                return []
            return self._calibrate_and_replay()
        return self._feed(kind, sample, counted=False)

    def _calibrate_and_replay(self) -> list[StreamPose]:
        def stack(samples: deque[tuple[Any, ...]], k: int, width: int) -> np.ndarray:
            return np.array([s[k] for s in samples], float).reshape(-1, width)

        sp, sw = self._phase["still"]["phone"], self._phase["still"]["watch"]
        tp, tw = self._phase["tpose"]["phone"], self._phase["tpose"]["watch"]
        outliers: dict[str, int] = {}
        try:
            self.calibration = calibrate(
                stack(sp, 1, 4),
                stack(sp, 2, 3),
                stack(sw, 1, 4),
                stack(sw, 2, 3),
                stack(tp, 1, 4),
                stack(tw, 1, 4),
                outliers=outliers,
            )
        except SmartPoserError as exc:
            self.stats.calibrations_failed += 1
            self.stats.calibration_error = str(exc)
            self.stats.dropped["calibration_failed"] += len(self._waiting)
            self.stats.accepted -= len(self._waiting)
            self._waiting.clear()
            self._live_seen.clear()
            failed = [exc.phase] if isinstance(exc, CalibrationError) else list(CALIBRATION_PHASES)
            for phase in failed:  # that phase must be repeated: its samples are forgotten
                for samples in self._phase[phase].values():
                    samples.clear()
            self._failed_at = self._generation
            return []
        self.stats.calibration_error = None
        self.stats.calibration_outliers.update({k: v for k, v in outliers.items() if v})
        out: list[StreamPose] = []
        while self._waiting:
            kind, sample = self._waiting.popleft()
            out += self._feed(kind, sample, counted=True)
        return out

    def _feed(self, kind: str, sample: tuple[Any, ...], counted: bool) -> list[StreamPose]:
        try:
            if kind == "phone":
                frames = self._assembler.push_phone(*sample)
            elif kind == "watch":
                frames = self._assembler.push_watch(*sample)
            else:
                frames = self._assembler.push_uwb(*sample)
        except SmartPoserError:
            if counted:
                self.stats.accepted -= 1
            return self._drop("refused")
        if not counted:
            self.stats.accepted += 1
        self._latest[kind] = max(sample[0], self._latest.get(kind, -math.inf))
        return self._frames(frames)

    def finish(self) -> list[StreamPose]:
        """The sender is done: assemble the frames still waiting for watch samples."""
        with self._lock:
            self._arrival = self._clock()
            return self._frames(self._assembler.flush()) if self.calibration is not None else []

    def predict_pending(self) -> StreamPose | None:
        """Real-time mode: predict the due windows that are still fresh, newest included, in one batched call
        (the model runs outside the lock, so pushes go on meanwhile); the newest pose, or None when nothing
        was pending."""
        with self._lock:
            self._drop_stale()
            items = list(self._pending)
            self._pending.clear()
        if not items:
            return None
        poses = self.stream.predict_due_many([due for due, _ in items])
        with self._lock:
            for pose, (_, arrival) in zip(poses, items):
                self._publish(pose, arrival)
        return poses[-1]

    def _drop_stale(self) -> None:
        """Keep the newest due window always, and older ones only while they are fresh (``MAX_PENDING_AGE_S``)
        and few (``MAX_PENDING``): a starved CPU skips stale windows instead of falling behind."""
        now = self._clock()
        while len(self._pending) > 1 and (
            len(self._pending) > MAX_PENDING or now - self._pending[0][1] > MAX_PENDING_AGE_S
        ):
            self._pending.popleft()
            self.stats.skipped_windows += 1  # stale: the model has not got to it, and never will

    @property
    def has_pending(self) -> bool:
        return bool(self._pending)

    def snapshot(self) -> dict[str, Any]:
        """``stats.to_full_dict()``, taken atomically (safe while another thread pushes or predicts)."""
        with self._lock:
            return self.stats.to_full_dict()

    def latest_pose(self) -> StreamPose | None:
        with self._lock:
            return self.poses[-1] if self.poses else None

    def _publish(self, pose: StreamPose, arrival: float) -> None:
        self.poses.append(pose)
        self.stats.poses += 1
        self.stats.latencies_s.append(max(0.0, self._clock() - arrival))

    def _frames(self, frames: list[AssembledFrame]) -> list[StreamPose]:
        out: list[StreamPose] = []
        if self.calibration is None:
            return out
        for f in frames:
            if not np.isfinite(f.distance_m):
                continue
            if not f.usable:
                self.stats.stale_frames += 1
                continue
            try:
                feats = frame_features([f], self.calibration, self.arm_span)[0]
                if self.realtime:
                    due = self.stream.advance(feats, timestamp=f.t)
                else:
                    pose = self.stream.push(feats, timestamp=f.t)
            except SmartPoserError:
                self.stats.refused_frames += 1
                continue
            if self.realtime:
                if due is not None:
                    self.stats.windows_due += 1
                    self._pending.append((due, self._arrival))
                    self._drop_stale()
            elif pose is not None:
                self.stats.windows_due += 1
                self._publish(pose, self._arrival)
                out.append(pose)
        return out
