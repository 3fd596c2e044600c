"""Streaming inference: a rolling 125-frame buffer; every new 25 Hz frame yields the pose of frame n-5.

Warm-up policy (TransPose's): the first frame pushed fills the whole buffer, so a pose is available as soon
as frame ``n - 5`` exists, i.e. from the 6th push on. Pushes 0..4 return ``None`` (the reported frame would
be before the stream began). ``ready`` turns true once the window holds 125 real frames (push 124 on):
before that the window's oldest frames are copies of frame 0 and the pose is a warm-up estimate.

Gaps: when timestamps are given and one is more than ``MAX_GAP_S`` after the previous frame's, the
window no longer describes recent motion. The stream then restarts its warm-up at that frame (it fills
the buffer again), so ``ready`` is false until 125 frames after the gap have arrived and the first pose
after the gap is reported 5 frames after it; ``gaps`` counts such restarts. A timestamp that does not
increase is refused.

Deferred prediction: ``advance`` takes a frame like ``push`` but returns the window that is due (a
``DueWindow``, a copy) instead of predicting it; ``predict_due_many`` predicts such windows later, in one
batch. A live receiver whose model cannot keep up predicts the fresh due windows and skips the stale ones
(``SmartPoserSession``'s real-time mode); every pose equals ``push``'s for the same frame.

The buffer is stored twice over (2 x 125 rows) so the current window is always one contiguous slice:
no ``np.roll`` or copy per step. A lock makes each push atomic, so several threads may share one poser
(frames are then taken in the order the lock is granted).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import layout
from .bones import BoneLengths, joints_in_metres
from .checks import check_arm_span, check_feature_frames
from .errors import InputError
from .runtime import PoseRuntime, check_chunk


@dataclass(frozen=True)
class StreamPose:
    """The pose of one frame, reported ``lag`` frames after it arrived."""

    frame_index: int
    """Index (0-based, in push order) of the frame this pose belongs to: newest index - 5."""
    timestamp: float | None
    """That frame's timestamp, as given to ``push`` (None when none was given)."""
    joints_m: np.ndarray
    """(3, 3): shoulder, elbow, wrist XYZ in metres, shoulder-origin body frame, on the wearer's bone lengths."""
    joints_span: np.ndarray
    """(3, 3): the same in arm-span units (the model's raw output)."""
    distance_m: float
    """The corrected phone-watch distance of that frame, metres."""
    ready: bool
    """True once the window holds 125 real frames (no warm-up padding left)."""


@dataclass(frozen=True)
class DueWindow:
    """A window whose pose is due, taken by ``StreamingPoser.advance`` and predicted by ``predict_due_many``."""

    window: np.ndarray
    """(125, 25) feature frames, a copy (the poser's buffer moves on)."""
    frame_index: int
    timestamp: float | None
    ready: bool


class StreamingPoser:
    """Push feature frames one at a time; get the n-5th frame's pose in metres."""

    MAX_GAP_S: float = 0.5
    """A silence longer than this (12.5 frames at 25 Hz) restarts the warm-up."""

    def __init__(
        self, runtime: PoseRuntime, arm_span: float, upper_arm_m: float | None = None, forearm_m: float | None = None
    ) -> None:
        """``upper_arm_m`` / ``forearm_m``: the wearer's measured bone lengths (default: from the arm span)."""
        self.runtime = runtime
        self._lock = threading.RLock()
        self.arm_span = check_arm_span(arm_span)
        self.bones = BoneLengths.for_wearer(self.arm_span, upper_arm_m, forearm_m)
        cfg = runtime.config
        self.window = cfg.window
        self.lag = cfg.lag
        self._buf = np.zeros((2 * self.window, layout.N_FEATURES))
        self._stamps: list[float | None] = [None] * self.window
        self.gaps = 0
        self.reset()

    def reset(self) -> None:
        """Forget the stream; the next push starts a new warm-up."""
        with self._lock:
            self._reset()

    def _reset(self) -> None:
        self._count = 0
        self._head = 0  # the current window is self._buf[self._head : self._head + window]
        self._last_t: float | None = None
        self._since_start = 0  # frames since the last (re)start of the warm-up

    @property
    def frames_pushed(self) -> int:
        return self._count

    def current_window(self) -> np.ndarray:
        """A copy of the (125, 25) window the next prediction runs on (after at least one push)."""
        if self._count == 0:
            raise InputError("current_window: no frame has been pushed yet")
        return self._buf[self._head : self._head + self.window].copy()

    def push(self, frame: Any, timestamp: float | None = None) -> StreamPose | None:
        """Add one (25,) feature frame. Returns the pose of frame n-5, or None during the first 5 pushes.

        A bad frame raises ``InputError`` naming the field and frame index and leaves the stream as it was,
        so the caller can drop it and push the next one.
        """
        with self._lock:
            return self._push(frame, timestamp)

    def _push(self, frame: Any, timestamp: float | None) -> StreamPose | None:
        due = self._take(frame, timestamp)
        if due is None:
            return None
        joints, distance = self.runtime.predict_at_output(due[0][None], check=False)
        return self._pose(due, joints[0], float(distance[0]))

    def _take(self, frame: Any, timestamp: float | None) -> tuple[np.ndarray, int, float | None, bool] | None:
        n = self._count
        arr = np.asarray(frame)
        if arr.shape != (layout.N_FEATURES,):
            raise InputError(f"frame at frame {n}: expected shape ({layout.N_FEATURES},), got {arr.shape}")
        f = check_feature_frames(arr[None], "frame", first_index=n)[0]
        timestamp = self._check_timestamp(timestamp, n, self._last_t)
        return self._advance(f, timestamp)

    def advance(self, frame: Any, timestamp: float | None = None) -> DueWindow | None:
        """``push`` without the prediction: the frame is checked and taken, and the window whose pose is now
        due is returned (a copy; None during the first 5 pushes) for ``predict_due_many``."""
        with self._lock:
            due = self._take(frame, timestamp)
            return None if due is None else DueWindow(due[0].copy(), due[1], due[2], due[3])

    def predict_due_many(self, dues: list[DueWindow]) -> list[StreamPose]:
        """The poses of several windows ``advance`` returned, in one batched model call (a batch of a few
        windows costs about what one does: the LSTMs' per-step overhead dominates)."""
        if not dues:
            return []
        joints, distance = self.runtime.predict_at_output(np.stack([d.window for d in dues]), check=False)
        return [
            self._pose((d.window, d.frame_index, d.timestamp, d.ready), joints[k], float(distance[k]))
            for k, d in enumerate(dues)
        ]

    def push_many(
        self, frames: Any, timestamps: Any = None, chunk: int = 256, windows_out: list[np.ndarray] | None = None
    ) -> list[StreamPose | None]:
        """``push`` for each of (T, 25) frames, the model run on the due windows ``chunk`` at a time: for a
        burst that arrived together (a reconnect, a replayed log) and for checking artifacts against the
        reference. Poses equal ``push``'s to float rounding (the batched products' summation order).

        Every frame and timestamp is checked before any is taken: a bad one raises ``InputError`` naming
        its index and leaves the stream as it was. ``windows_out``, if given, receives a copy of the window
        after each push (what ``current_window`` would return): the reference for artifacts that pass their
        window in and out."""
        step = check_chunk(chunk)
        with self._lock:
            return self._push_many(frames, timestamps, step, windows_out)

    def _push_many(
        self, frames: Any, timestamps: Any, chunk: int, windows_out: list[np.ndarray] | None
    ) -> list[StreamPose | None]:
        arr = np.asarray(frames)
        n0 = self._count
        if arr.ndim != 2 or arr.shape[1] != layout.N_FEATURES:
            raise InputError(f"frames from frame {n0}: expected shape (T, {layout.N_FEATURES}), got {arr.shape}")
        checked = check_feature_frames(arr, "frames", first_index=n0)
        stamps: list[float | None] = [None] * len(arr)
        if timestamps is not None:
            ts = list(timestamps)
            if len(ts) != len(arr):
                raise InputError(f"timestamps from frame {n0}: {len(ts)} timestamps for {len(arr)} frames")
            last = self._last_t
            for k, t in enumerate(ts):
                stamps[k] = last = self._check_timestamp(t, n0 + k, last)
        dues = []
        for f, t in zip(checked, stamps):
            due = self._advance(f, t)
            dues.append(None if due is None else (due[0].copy(), *due[1:]))  # the buffer moves on: keep this window
            if windows_out is not None:
                windows_out.append(self.current_window())
        out: list[StreamPose | None] = [None] * len(dues)
        idx = [k for k, d in enumerate(dues) if d is not None]
        for start in range(0, len(idx), chunk):
            part = idx[start : start + chunk]
            batch = [d for d in (dues[k] for k in part) if d is not None]
            joints, distance = self.runtime.predict_at_output(np.stack([d[0] for d in batch]), check=False)
            for row, (k, d) in enumerate(zip(part, batch)):
                out[k] = self._pose(d, joints[row], float(distance[row]))
        return out

    @staticmethod
    def _check_timestamp(timestamp: Any, n: int, last: float | None) -> float | None:
        if timestamp is None:
            return None
        if isinstance(timestamp, bool | str | bytes):
            raise InputError(f"timestamp at frame {n}: expected a number of seconds, got {timestamp!r}")
        try:
            timestamp = float(timestamp)
        except (TypeError, ValueError):
            raise InputError(f"timestamp at frame {n}: expected a number, got {timestamp!r}") from None
        if not np.isfinite(timestamp):
            raise InputError(f"timestamp at frame {n}: not finite ({timestamp!r})")
        if last is not None and timestamp <= last:
            raise InputError(f"timestamp at frame {n}: {timestamp!r} s is not after the previous frame's {last!r} s")
        return timestamp

    def _advance(self, f: np.ndarray, timestamp: float | None) -> tuple[np.ndarray, int, float | None, bool] | None:
        """Take one checked frame into the buffer; (window, frame index, timestamp, ready) when a pose is
        due, else None. The window is a view of the buffer, valid until the next frame (``push`` predicts at
        once; ``push_many`` copies it)."""
        n = self._count
        W = self.window
        restart = self._since_start == 0 or (
            timestamp is not None and self._last_t is not None and timestamp - self._last_t > self.MAX_GAP_S
        )
        if restart and self._since_start:
            self.gaps += 1
        if restart:
            self._buf[:] = f
            self._stamps = [timestamp] * W
            self._head = 0
        else:
            self._head = (self._head + 1) % W
            slot = (self._head + W - 1) % W  # the newest position, in both copies
            self._buf[slot] = f
            self._buf[slot + W] = f
            self._stamps[slot] = timestamp
        self._count = n + 1
        self._since_start = 1 if restart else self._since_start + 1
        if timestamp is not None:
            self._last_t = timestamp
        k = self._since_start - 1  # pushes since the warm-up (re)started
        if k < self.lag:
            return None
        out_slot = (self._head + self.runtime.config.output_index) % W
        return self._buf[self._head : self._head + W], n - self.lag, self._stamps[out_slot], k >= W - 1

    def _pose(self, due: tuple[np.ndarray, int, float | None, bool], joints: np.ndarray, distance: float) -> StreamPose:
        _, frame_index, timestamp, ready = due
        return StreamPose(
            frame_index=frame_index,
            timestamp=timestamp,
            joints_m=joints_in_metres(joints, self.arm_span, self.bones, bool(self.runtime.config.project_bones)),
            joints_span=joints,
            distance_m=distance * self.arm_span,
            ready=ready,
        )
