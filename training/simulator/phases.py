"""A session's time line and its calibration phases, shared by the procedural and the mocap sources.

Every simulated session starts as a user's does: both devices still side by side on a table
(``STILL``), put on, a T-pose (``TPOSE_PHASE``, what ``runtime_ref.calibration`` averages), then the
motion from ``MOTION_START``. A mocap clip starts mid-motion, so ``with_calibration_prefix`` puts this
time line in front of it, built from the clip's own first-frame body.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from smartposer.runtime_ref.calibration import TPOSE_FOREARM

from .activities import min_jerk
from .kinematics import Motion, arc_rotvec, body_frame, concat, sample

FS = 200.0  # internal simulation rate, Hz
STILL = (0.0, 2.0)
TPOSE_PHASE = (4.3, 7.0)
MOTION_START = 8.0
TPOSE_BLEND = (3.2, 4.0)  # first pose -> T-pose (the procedural program's keys)
RETURN_BLEND = (7.0, MOTION_START)  # T-pose -> the motion's first frame
EASE_IN_S = 1.0  # a clip's clock speeds up from 0 to 1 over this long after MOTION_START

_PARENT = {
    "left_knee": "left_hip",
    "left_elbow": "left_shoulder",
    "left_wrist": "left_elbow",
    "left_hand": "left_wrist",
}


def tpose_weight(t: np.ndarray) -> np.ndarray:
    """0 at the first pose, 1 in the T-pose, min-jerk blends between (``TPOSE_BLEND``, ``RETURN_BLEND``)."""
    a = min_jerk((t - TPOSE_BLEND[0]) / (TPOSE_BLEND[1] - TPOSE_BLEND[0]))
    b = min_jerk((t - RETURN_BLEND[0]) / (RETURN_BLEND[1] - RETURN_BLEND[0]))
    return a * (1 - b)


def clip_time(t: np.ndarray) -> np.ndarray:
    """A clip's own time at ``t`` seconds after it started playing in a session: its clock accelerates
    uniformly from standstill to normal speed over ``EASE_IN_S`` (``t^2 / 2E``), then runs at 1 (``t - E/2``).

    Why: the calibration prefix ends at rest, and a clip that starts mid-stride would otherwise jump to
    walking speed in one frame, an acceleration spike of several g in the simulated IMUs."""
    t = np.asarray(t, float)
    return np.where(t < EASE_IN_S, t * t / (2 * EASE_IN_S), t - EASE_IN_S / 2)


def _turn(a: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Unit vector ``a`` rotated towards unit ``b`` by the fractions ``s`` (N,) of the angle between."""
    return Rotation.from_rotvec(np.outer(s, arc_rotvec(a, b))).apply(a)


def with_calibration_prefix(m: Motion) -> tuple[Motion, float]:
    """The clip ``m`` (with ``left_thigh`` and ``left_forearm`` orientations, see
    ``trajectories.complete_orientations``) behind a calibration prefix at its own frame rate; returns the
    session motion (time 0 = its first frame) and the time at which the clip's first frame plays.

    The prefix holds the clip's first frame, blends into a T-pose, holds it, and blends back into the
    first frame by ``MOTION_START``; the clip then plays on ``clip_time`` (eased in from rest), resampled
    onto the session's frame clock. The T-pose is the first frame's body (pelvis, hips, shoulders, right
    side unchanged) with the left thigh vertical below the hip and the left arm straight out along the
    body's left (first-frame heading), palm down: bones are turned, never stretched (lengths kept)."""
    n = round(MOTION_START * m.rate_hz)
    t = np.arange(n) / m.rate_hz
    s = tpose_weight(t)
    R0 = body_frame(m)[1][0]
    first = {k: v[0] for k, v in m.joints.items()}
    left = R0[:, 1]
    tpose_dir = {"left_knee": np.array([0.0, 0.0, -1.0]), "left_elbow": left, "left_wrist": left, "left_hand": left}
    joints = {k: np.repeat(v[None], n, 0) for k, v in first.items()}
    for child in ("left_knee", "left_elbow", "left_wrist", "left_hand"):  # parents before children
        if child not in first:
            continue
        parent = _PARENT[child]
        bone = first[child] - first[parent]
        length = np.linalg.norm(bone)
        d = _turn(bone / length, tpose_dir[child], s)
        joints[child] = joints[parent] + length * d
    targets = {"left_thigh": R0, "left_forearm": R0 @ TPOSE_FOREARM}
    orient = {}
    for k, v in m.orientations.items():
        R_a = Rotation.from_matrix(v[0])
        rel = (R_a.inv() * Rotation.from_matrix(targets.get(k, v[0]))).as_rotvec()
        orient[k] = (R_a * Rotation.from_rotvec(np.outer(s, rel))).as_matrix()
    prefix = Motion(joints=joints, rate_hz=m.rate_hz, name=m.name, source=m.source, orientations=orient)
    played = np.arange(int(np.floor((m.duration_s + EASE_IN_S / 2) * m.rate_hz + 1e-9)) + 1) / m.rate_hz
    clip = sample(m, clip_time(played))
    clip.rate_hz = m.rate_hz
    return concat([prefix, clip], name=m.name), n / m.rate_hz
