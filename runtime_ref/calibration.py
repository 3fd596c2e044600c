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

Outliers
--------
One bad sample must not decide a calibration. In each phase and device the samples are compared with their
medoid (the sample whose median angle to the others is smallest): a sample further than
``MAX_STILL_ROTATION_SPREAD_DEG`` (side by side) or ``MAX_TPOSE_OUTLIER_DEG`` (T-pose) from it, or, while
still, whose user acceleration is more than ``MAX_STILL_ACC_DEV_G`` from the median, is left out (and
counted in ``outliers``). The phase fails (``CalibrationError``, naming it) only when fewer than
``MIN_INLIER_FRACTION`` of its samples, or fewer than ``MIN_CALIBRATION_SAMPLES``, are left: the device
really moved. Clean samples are all inliers, so the means are those of every sample.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import layout
from .checks import as_float_array
from .errors import CalibrationError, InputError
from .rotations import check_quaternions, mean_rotation, quat_to_matrix

#: Forearm frame at T-pose in body coordinates: x along the forearm (to the wearer's left), z up out of
#: the back of the wrist (watch face up, palm down), y = z x x (forward... pointing to the body's back).
TPOSE_FOREARM = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])

MIN_CALIBRATION_SAMPLES = 10
MAX_STILL_ROTATION_SPREAD_DEG = 5.0
MIN_HORIZONTAL_FOREARM = 0.5  # |horizontal part| of the watch x axis at T-pose (arm must be out sideways)
MAX_TPOSE_OUTLIER_DEG = 15.0  # a T-pose sample further than this from the phase's medoid is left out
MAX_STILL_ACC_DEV_G = 0.2  # a still sample whose user acceleration is this far from the median is left out
MIN_INLIER_FRACTION = 0.8  # a phase with fewer inliers than this failed (the device moved)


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
        """Raw (T, 4) quaternions and (T, 3) user accelerations in g -> calibrated R_p, R_w (T, 3, 3), a_p, a_w
        (T, 3) m/s^2."""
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


def _inliers(q: np.ndarray, limit_deg: float) -> np.ndarray:
    """Mask of the unit quaternions (N, 4) within ``limit_deg`` of their medoid."""
    angle = np.degrees(2 * np.arccos(np.clip(np.abs(q @ q.T), 0.0, 1.0)))
    medoid = int(np.argmin(np.median(angle, axis=1)))
    return angle[medoid] <= limit_deg


def _enough(phase: str, field: str, keep: np.ndarray, what: str) -> None:
    n, k = keep.shape[0], int(keep.sum())
    if k < MIN_CALIBRATION_SAMPLES or k < MIN_INLIER_FRACTION * n:
        raise CalibrationError(
            phase,
            f"{field}: moved during the {_PHASE_NAMES[phase]} phase "
            f"({n - k} of {n} samples {what}); keep still and repeat that phase",
        )


_PHASE_NAMES = {"still": "side-by-side", "tpose": "T-pose"}


def _count(phase: str, field: str, q: Any) -> np.ndarray:
    qq = check_quaternions(q, f"{field}_quat", time_axis=True)
    if qq.shape[0] < MIN_CALIBRATION_SAMPLES:
        raise CalibrationError(
            phase,
            f"{field}: {qq.shape[0]} samples in the {_PHASE_NAMES[phase]} phase, need >= {MIN_CALIBRATION_SAMPLES}",
        )
    return qq


def _still(field: str, q: Any, acc_g: Any, outliers: dict[str, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    qq = _count("still", field, q)
    acc = as_float_array(acc_g, f"{field}_acc", (qq.shape[0], 3), time_axis=True) * layout.GRAVITY_M_S2
    keep = _inliers(qq, MAX_STILL_ROTATION_SPREAD_DEG)
    _enough("still", field, keep, f"more than {MAX_STILL_ROTATION_SPREAD_DEG} deg from the others")
    dev = np.linalg.norm(acc - np.median(acc[keep], axis=0), axis=1) / layout.GRAVITY_M_S2
    keep &= dev <= MAX_STILL_ACC_DEV_G
    _enough("still", field, keep, f"accelerated more than {MAX_STILL_ACC_DEV_G} g")
    R = quat_to_matrix(qq[keep])
    mean = mean_rotation(R)
    spread = np.degrees(np.arccos(np.clip((np.trace(mean.T @ R, axis1=-2, axis2=-1) - 1) / 2, -1, 1))).max()
    if spread > MAX_STILL_ROTATION_SPREAD_DEG:
        raise CalibrationError(
            "still",
            f"{field}: moved during the side-by-side phase "
            f"({spread:.1f} deg > {MAX_STILL_ROTATION_SPREAD_DEG} deg); keep both devices still and repeat",
        )
    if outliers is not None:
        outliers[f"still_{field}"] = int((~keep).sum())
    return mean, acc[keep].mean(axis=0)


def _tpose(field: str, q: Any, outliers: dict[str, int] | None = None) -> np.ndarray:
    qq = _count("tpose", field, q)
    keep = _inliers(qq, MAX_TPOSE_OUTLIER_DEG)
    _enough("tpose", field, keep, f"more than {MAX_TPOSE_OUTLIER_DEG} deg from the others")
    if outliers is not None:
        outliers[f"tpose_{field}"] = int((~keep).sum())
    return mean_rotation(quat_to_matrix(qq[keep]))


def calibrate(
    still_phone_quat: Any,
    still_phone_acc_g: Any,
    still_watch_quat: Any,
    still_watch_acc_g: Any,
    tpose_phone_quat: Any,
    tpose_watch_quat: Any,
    outliers: dict[str, int] | None = None,
) -> Calibration:
    """Both phases' raw samples -> ``Calibration`` (formulas in the module docstring). A phase that cannot
    calibrate raises ``CalibrationError`` naming it; ``outliers``, if given, receives the number of samples
    left out per phase and device (``"still_phone"``, ...)."""
    Rp_still, bias_p = _still("phone", still_phone_quat, still_phone_acc_g, outliers)
    Rw_still, bias_w = _still("watch", still_watch_quat, still_watch_acc_g, outliers)
    A = Rp_still @ Rw_still.T
    Rp_t = _tpose("phone", tpose_phone_quat, outliers)
    Rw_t = A @ _tpose("watch", tpose_watch_quat, outliers)
    forearm = Rw_t[:, 0]
    horiz = np.array([forearm[0], forearm[1], 0.0])
    if np.linalg.norm(horiz) < MIN_HORIZONTAL_FOREARM:
        raise CalibrationError(
            "tpose",
            "tpose_watch_quat: the forearm is not horizontal during the T-pose "
            f"(horizontal part {np.linalg.norm(horiz):.2f} < {MIN_HORIZONTAL_FOREARM}); hold the arm out sideways",
        )
    y_body = horiz / np.linalg.norm(horiz)
    z = np.array([0.0, 0.0, 1.0])
    x_body = np.cross(y_body, z)
    G = np.stack([x_body, y_body, z], axis=1).T
    O_p = (G @ Rp_t).T
    O_w = (G @ Rw_t).T @ TPOSE_FOREARM
    return Calibration(A, G, O_p, O_w, bias_p, bias_w)
