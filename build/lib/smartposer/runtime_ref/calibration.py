"""Calibration, once per session, from the two phases a user performs (the Swift ``Calibration`` copies it).

Frames
------
* Each device's Core Motion attitude maps device coordinates to *its own* reference frame (z vertical,
  x arbitrary: the two devices' x axes differ by an unknown yaw).
* The **global frame** is the wearer's body frame at T-pose: x forward, y to the wearer's left, z up.

Phase 1, side by side (still, e.g. on a charger, same physical orientation): the watch-to-phone reference
alignment ``A = mean(R_phone) mean(R_watch)^T`` (chordal means), so that ``A R_watch`` is in the phone's
reference frame. The mean user acceleration of each device while still is its accelerometer bias
(device frame, m/s^2), subtracted from then on.

Phase 2, T-pose (left arm out sideways, palm down, watch face up): the arm points to the wearer's left,
so the watch's x axis (along the forearm, see ``TPOSE_FOREARM``) gives the body's heading. With
``y_body`` = that axis projected on the horizontal plane, ``x_body = y_body x z``, the body frame at
T-pose is ``B = [x_body y_body z]`` (columns, in the phone reference frame) and ``G = B^T`` maps the phone
reference frame to the global frame. Device-to-bone offsets, TransPose's ``device2bone``:

* phone (in the thigh pocket; at T-pose the thigh frame is the body frame): ``O_p = (G R_p)^T``
* watch (on the forearm; at T-pose the forearm frame is ``TPOSE_FOREARM`` in body coordinates):
  ``O_w = (G A R_w)^T TPOSE_FOREARM``

At run time
-----------
``R_phone_cal = G R_p O_p`` (thigh orientation in the global frame), ``R_watch_cal = G A R_w O_w``
(forearm orientation), and the user accelerations ``a_cal = G R (a - bias)`` in m/s^2 (phone: ``R = R_p``;
watch: ``R = A R_w``). These are the calibrated inputs of ``features.build_frames``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import layout
from .checks import as_float_array
from .errors import InputError
from .rotations import check_quaternions, mean_rotation, quat_to_matrix

#: Forearm frame at T-pose in body coordinates: x along the forearm (to the wearer's left), z up out of
#: the back of the wrist (watch face up, palm down), y = z x x (forward... pointing to the body's back).
TPOSE_FOREARM = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])

MIN_CALIBRATION_SAMPLES = 10
MAX_STILL_ROTATION_SPREAD_DEG = 5.0
MIN_HORIZONTAL_FOREARM = 0.5  # |horizontal part| of the watch x axis at T-pose (arm must be out sideways)


@dataclass(frozen=True)
class Calibration:
    """Everything the features need from the two calibration phases (all 3x3 / 3-vectors, numpy)."""

    watch_alignment: np.ndarray  # A: watch reference frame -> phone reference frame
    global_from_phone_ref: np.ndarray  # G
    phone_offset: np.ndarray  # O_p (device to bone)
    watch_offset: np.ndarray  # O_w
    phone_acc_bias: np.ndarray  # m/s^2, device frame
    watch_acc_bias: np.ndarray

    def apply(self, phone_quat: Any, phone_acc_g: Any, watch_quat: Any, watch_acc_g: Any) -> tuple[np.ndarray, ...]:
        """Raw (T, 4) quaternions and (T, 3) user accelerations in g -> calibrated R_p, R_w (T, 3, 3), a_p, a_w (T, 3) m/s^2."""
        qp = check_quaternions(phone_quat, "phone_quat", time_axis=True)
        qw = check_quaternions(watch_quat, "watch_quat", time_axis=True)
        ap = as_float_array(phone_acc_g, "phone_acc", (qp.shape[0], 3), time_axis=True) * layout.GRAVITY_M_S2
        aw = as_float_array(watch_acc_g, "watch_acc", (qw.shape[0], 3), time_axis=True) * layout.GRAVITY_M_S2
        Rp = quat_to_matrix(qp)
        Rw = self.watch_alignment @ quat_to_matrix(qw)
        G = self.global_from_phone_ref
        R_phone = G @ Rp @ self.phone_offset
        R_watch = G @ Rw @ self.watch_offset
        a_phone = np.einsum("ij,tjk,tk->ti", G, Rp, ap - self.phone_acc_bias)
        a_watch = np.einsum("ij,tjk,tk->ti", G, Rw, aw - self.watch_acc_bias)
        return R_phone, R_watch, a_phone, a_watch

    def to_dict(self) -> dict[str, list]:
        return {k: np.asarray(getattr(self, k)).tolist() for k in self.__dataclass_fields__}

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Calibration:
        try:
            return cls(**{k: np.asarray(data[k], np.float64) for k in cls.__dataclass_fields__})
        except KeyError as exc:
            raise InputError(f"calibration: missing field {exc.args[0]!r}") from None


def _still(field: str, q: Any, acc_g: Any) -> tuple[np.ndarray, np.ndarray]:
    qq = check_quaternions(q, f"{field}_quat", time_axis=True)
    if qq.shape[0] < MIN_CALIBRATION_SAMPLES:
        raise InputError(f"{field}: {qq.shape[0]} samples in the side-by-side phase, need >= {MIN_CALIBRATION_SAMPLES}")
    acc = as_float_array(acc_g, f"{field}_acc", (qq.shape[0], 3), time_axis=True) * layout.GRAVITY_M_S2
    R = quat_to_matrix(qq)
    mean = mean_rotation(R)
    spread = np.degrees(np.arccos(np.clip((np.trace(mean.T @ R, axis1=-2, axis2=-1) - 1) / 2, -1, 1))).max()
    if spread > MAX_STILL_ROTATION_SPREAD_DEG:
        raise InputError(
            f"{field}: moved during the side-by-side phase ({spread:.1f} deg > {MAX_STILL_ROTATION_SPREAD_DEG} deg); "
            "keep both devices still and repeat"
        )
    return mean, acc.mean(axis=0)


def calibrate(
    still_phone_quat: Any, still_phone_acc_g: Any, still_watch_quat: Any, still_watch_acc_g: Any,
    tpose_phone_quat: Any, tpose_watch_quat: Any,
) -> Calibration:
    """Both phases' raw samples -> ``Calibration`` (formulas in the module docstring)."""
    Rp_still, bias_p = _still("phone", still_phone_quat, still_phone_acc_g)
    Rw_still, bias_w = _still("watch", still_watch_quat, still_watch_acc_g)
    A = Rp_still @ Rw_still.T
    qp = check_quaternions(tpose_phone_quat, "tpose_phone_quat", time_axis=True)
    qw = check_quaternions(tpose_watch_quat, "tpose_watch_quat", time_axis=True)
    for name, q in (("phone", qp), ("watch", qw)):
        if q.shape[0] < MIN_CALIBRATION_SAMPLES:
            raise InputError(f"{name}: {q.shape[0]} samples in the T-pose phase, need >= {MIN_CALIBRATION_SAMPLES}")
    Rp_t = mean_rotation(quat_to_matrix(qp))
    Rw_t = A @ mean_rotation(quat_to_matrix(qw))
    forearm = Rw_t[:, 0]
    horiz = np.array([forearm[0], forearm[1], 0.0])
    if np.linalg.norm(horiz) < MIN_HORIZONTAL_FOREARM:
        raise InputError(
            "tpose_watch_quat: the forearm is not horizontal during the T-pose "
            f"(horizontal part {np.linalg.norm(horiz):.2f} < {MIN_HORIZONTAL_FOREARM}); hold the arm out sideways"
        )
    y_body = horiz / np.linalg.norm(horiz)
    z = np.array([0.0, 0.0, 1.0])
    x_body = np.cross(y_body, z)
    G = np.stack([x_body, y_body, z], axis=1).T
    O_p = (G @ Rp_t).T
    O_w = (G @ Rw_t).T @ TPOSE_FOREARM
    return Calibration(A, G, O_p, O_w, bias_p, bias_w)
