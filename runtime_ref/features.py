"""Feature frames from calibrated sensor data: the formulas of ``layout`` (and ``docs/frame_layout.md``).

Inputs are *calibrated*: rotations map device coordinates to the common global frame, accelerations are
user acceleration (gravity removed) already rotated into that global frame, in m/s^2. ``calibration``
produces exactly these from raw Core Motion samples.

A NaN distance is an error here: "no UWB reading" is handled upstream by the frame assembler, which holds
the most recent value and reports its age.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import layout
from .checks import as_float_array, check_arm_span, check_rotations
from .errors import InputError


def _encode(
    R_p: np.ndarray, R_w: np.ndarray, a_p: np.ndarray, a_w: np.ndarray, d: np.ndarray, span: float
) -> np.ndarray:
    """The formulas, on stacked arrays with a leading time axis (no checks)."""
    T = R_p.shape[0]
    out = np.empty((T, layout.N_FEATURES), dtype=np.float64)
    R_pT = np.swapaxes(R_p, -1, -2)
    out[:, layout.DISTANCE] = (d / span)[:, None]
    out[:, layout.PHONE_ROT] = R_p.reshape(T, 9)
    out[:, layout.WATCH_REL_ROT] = (R_pT @ R_w).reshape(T, 9)
    out[:, layout.PHONE_ACC] = a_p * layout.ACC_SCALE
    out[:, layout.WATCH_REL_ACC] = (R_pT @ (a_w - a_p)[..., None])[..., 0] * layout.ACC_SCALE
    return out


def build_frames(
    phone_rot: Any,
    watch_rot: Any,
    phone_acc: Any,
    watch_acc: Any,
    distance_m: Any,
    arm_span: float,
) -> np.ndarray:
    """A whole recording: (T,3,3), (T,3,3), (T,3), (T,3) m/s^2, (T,) m -> (T, 25) feature frames."""
    span = check_arm_span(arm_span)
    R_p = as_float_array(phone_rot, "phone_rot", (None, 3, 3), time_axis=True)
    T = R_p.shape[0]
    R_w = as_float_array(watch_rot, "watch_rot", (T, 3, 3), time_axis=True)
    a_p = as_float_array(phone_acc, "phone_acc", (T, 3), time_axis=True)
    a_w = as_float_array(watch_acc, "watch_acc", (T, 3), time_axis=True)
    d = as_float_array(distance_m, "distance", (T,), time_axis=True)
    check_rotations(R_p, "phone_rot")
    check_rotations(R_w, "watch_rot")
    if (d < 0).any():
        raise InputError(f"distance at frame {int(np.argmax(d < 0))}: negative distance {float(d[d < 0][0])!r} m")
    return _encode(R_p, R_w, a_p, a_w, d, span)


def build_frame(
    phone_rot: Any,
    watch_rot: Any,
    phone_acc: Any,
    watch_acc: Any,
    distance_m: float,
    arm_span: float,
    index: int | None = None,
) -> np.ndarray:
    """One instant: 3x3, 3x3, (3,), (3,) m/s^2, metres, metres -> (25,) feature frame.

    ``index`` (the frame number in a stream) only serves error messages.
    """
    span = check_arm_span(arm_span)
    R_p = as_float_array(phone_rot, "phone_rot", (3, 3), index)
    R_w = as_float_array(watch_rot, "watch_rot", (3, 3), index)
    a_p = as_float_array(phone_acc, "phone_acc", (3,), index)
    a_w = as_float_array(watch_acc, "watch_acc", (3,), index)
    d = as_float_array(distance_m, "distance", (), index)
    check_rotations(R_p, "phone_rot", index)
    check_rotations(R_w, "watch_rot", index)
    if d < 0:
        raise InputError(f"distance{'' if index is None else f' at frame {index}'}: negative distance {float(d)!r} m")
    return _encode(R_p[None], R_w[None], a_p[None], a_w[None], d[None], span)[0]
