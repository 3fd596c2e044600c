"""Stage 2 of the simulator: from a body's ``Motion`` and a ``Wearer`` to what the two devices do.

Why a stage of its own: the sensor models (``sensors``) only need each device's world position and
rotation, the ground-truth joints and the radio's line of sight; any source of body motion (procedural
or motion capture) reduces to those here, with one set of conventions:

* Body frame ``R_body = Rz(heading)``, heading from the hip line (left hip - right hip, horizontal, is
  the body's y axis), z up. The pelvis is its origin for the line-of-sight geometry.
* Ground truth: left shoulder, elbow, wrist minus the left shoulder, rotated into the body frame
  (``R_body^T (p - shoulder)``): the model's shoulder-origin body frame (``runtime_ref.layout``).
* Phone: on the left thigh 40 % of the way from hip to knee, 7.5 cm to the front of the thigh axis;
  rotation ``R_thigh @ wearer.pocket``. The thigh frame follows the real hip -> knee axis, so sitting,
  bending and kneeling turn and move the phone.
* Watch: 2.5 cm out of the back of the wrist; rotation ``R_forearm @ wearer.strap``.

Frames from positions, when a motion has no ``orientations`` (see ``motion``):

* thigh: z = knee -> hip, y = the hip line made perpendicular to z (so it turns with the pelvis; the
  thigh's own internal rotation is not seen), x = y x z.
* forearm: x = elbow -> wrist; z = the elbow's bend axis ``forearm x upper arm`` (normalised) when the
  elbow is bent by more than 20 deg; below 5 deg (a straight arm, where the bend plane is undefined) z is
  carried over from the previous frame with the smallest rotation that keeps it perpendicular to the
  forearm; in between, a smooth blend of the two. The bend-axis rule is the procedural simulator's
  forearm at zero pronation: positions alone do not show forearm roll (pronation); a reader that has
  rotations (BVH, DeepMimic) should supply ``orientations['left_forearm']``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import Motion, body_frame, resample
from .phases import FS
from .wearer import Wearer

PHONE_ALONG_THIGH = 0.4  # fraction hip -> knee
PHONE_FRONT_M = 0.075  # in front of the thigh axis
WATCH_OUT_M = 0.025  # out of the back of the wrist


@dataclass
class DeviceTrajectories:
    """Everything the sensor stage needs, at ``FS`` (frame k at time ``t[k] = k / FS``)."""

    t: np.ndarray  # (N,)
    joints_b: np.ndarray  # (N, 3, 3) shoulder, elbow, wrist; shoulder origin, body frame; m
    R_body: np.ndarray  # (N, 3, 3)
    pelvis_w: np.ndarray  # (N, 3) world, m (where the calibration table stands)
    shoulder_w: np.ndarray  # (N, 3) world, m: the left shoulder, origin of ``joints_b``
    phone_w: np.ndarray  # (N, 3) world positions, m
    watch_w: np.ndarray
    R_phone: np.ndarray  # (N, 3, 3) device -> world
    R_watch: np.ndarray
    line_of_sight: np.ndarray  # (N,) fraction of the phone-watch path in the clear, 0..1
    arm_span: float


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def body_joints(m: Motion, R_body: np.ndarray | None = None) -> np.ndarray:
    """Ground truth (N, 3, 3): left shoulder, elbow, wrist in the shoulder-origin body frame, metres."""
    R_body = body_frame(m)[1] if R_body is None else R_body
    sh = m.joints["left_shoulder"]
    rel = np.stack([np.zeros_like(sh), m.joints["left_elbow"] - sh, m.joints["left_wrist"] - sh], axis=1)
    return np.einsum("tji,tkj->tki", R_body, rel)


def thigh_frames(m: Motion, R_body: np.ndarray) -> np.ndarray:
    """Left thigh frame (N, 3, 3) from the hip -> knee axis and the hip line (module docstring)."""
    z = _unit(m.joints["left_hip"] - m.joints["left_knee"])
    ref = m.joints["left_hip"] - m.joints["right_hip"]
    y = ref - np.sum(ref * z, axis=1, keepdims=True) * z
    weak = np.linalg.norm(y, axis=1) < 0.2 * np.linalg.norm(ref, axis=1)  # thigh along the hip line
    if weak.any():
        alt = R_body[weak][:, :, 0]  # body forward: y from z x forward
        y[weak] = np.cross(z[weak], alt)
    y = _unit(y)
    return np.stack([np.cross(y, z), y, z], axis=-1)


def _smooth(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3 - 2 * s)


def forearm_frames(m: Motion, R_body: np.ndarray) -> np.ndarray:
    """Left forearm frame (N, 3, 3) from shoulder, elbow, wrist (module docstring)."""
    sh, el, wr = m.joints["left_shoulder"], m.joints["left_elbow"], m.joints["left_wrist"]
    u, x = _unit(el - sh), _unit(wr - el)
    n = np.cross(x, u)
    sin_bend = np.linalg.norm(n, axis=1)
    w = _smooth((sin_bend - np.sin(np.radians(5))) / (np.sin(np.radians(20)) - np.sin(np.radians(5))))
    z_bend = n / np.maximum(sin_bend, 1e-12)[:, None]
    out = np.empty((len(x), 3, 3))
    # start: the bend axis if bent, else the body's up (or forward, for a vertical forearm) made perpendicular
    up, fwd = R_body[0][:, 2], R_body[0][:, 0]
    ref = up if abs(x[0] @ up) < 0.9 else fwd
    z_prev = ref - (ref @ x[0]) * x[0]
    for k in range(len(x)):
        xk = x[k]
        zp = z_prev - (z_prev @ xk) * xk
        zp /= max(np.linalg.norm(zp), 1e-12)
        z = (1 - w[k]) * zp + w[k] * z_bend[k]
        if np.linalg.norm(z) < 1e-6:
            z = z_bend[k]
        z = z - (z @ xk) * xk
        z /= np.linalg.norm(z)
        out[k] = np.stack([xk, np.cross(z, xk), z], axis=-1)
        z_prev = z
    return out


def complete_orientations(m: Motion) -> Motion:
    """The motion with ``left_thigh`` and ``left_forearm`` orientations, derived where it has none."""
    if all(k in m.orientations for k in ("left_thigh", "left_forearm")):
        return m
    R_body = body_frame(m)[1]
    orient = dict(m.orientations)
    if "left_thigh" not in orient:
        orient["left_thigh"] = thigh_frames(m, R_body)
    if "left_forearm" not in orient:
        orient["left_forearm"] = forearm_frames(m, R_body)
    return m.replace(orientations=orient)


def line_of_sight(arm_span: float, phone_b, watch_b, hip_b, thigh_axis_b, thigh_len, torso_axis_b) -> np.ndarray:
    """Fraction of the phone-watch segment outside the torso (an elliptic cylinder along pelvis -> mid
    shoulders) and the left thigh (a 7.5 cm cylinder), all in the pelvis-origin body frame; then the
    antenna rule: a path leaving the pocket backwards or to the right goes through leg and pelvis."""
    H = arm_span
    s = np.linspace(0.15, 1.0, 18)
    pts = phone_b[:, None] + s[None, :, None] * (watch_b - phone_b)[:, None]
    top = np.linalg.norm(torso_axis_b, axis=1)
    tz = torso_axis_b / top[:, None]
    ty = np.array([0.0, 1.0, 0.0]) - tz[:, 1:2] * tz
    sideways = np.linalg.norm(ty, axis=1) < 1e-3  # torso along the body's y (a cartwheel): any section axis
    ty[sideways] = np.cross(tz[sideways], [1.0, 0.0, 0.0])
    ty /= np.linalg.norm(ty, axis=1, keepdims=True)
    tx = np.cross(ty, tz)
    px, py, pz = (np.einsum("tpi,ti->tp", pts, a) for a in (tx, ty, tz))
    ax, ay = 0.11 * H / 1.75, 0.19 * H / 1.75
    torso = ((px / ax) ** 2 + (py / ay) ** 2 < 1) & (pz > -0.05) & (pz < top[:, None] + 0.05)
    rel = pts - hip_b[:, None]
    along = np.clip(np.einsum("tpi,ti->tp", rel, thigh_axis_b), 0, thigh_len[:, None])
    radial = np.linalg.norm(rel - along[..., None] * thigh_axis_b[:, None], axis=-1)
    thigh = radial < 0.075
    geometric = (torso | thigh).mean(axis=1)
    d = _unit(watch_b - phone_b)
    outward = np.array([1.0, 0.6, 0.0]) / np.hypot(1.0, 0.6)
    antenna = np.clip(0.35 - d @ outward, 0.0, 1.0) / 1.35
    return 1.0 - np.maximum(geometric, antenna)


def device_trajectories(m: Motion, wearer: Wearer) -> DeviceTrajectories:
    """Phone, watch, ground truth and line of sight at ``FS`` for a motion already fitted to the wearer
    (``motion.retarget``); a motion at another rate is resampled first."""
    if abs(m.rate_hz - FS) > 1e-9:
        m = resample(m, FS)
    m = complete_orientations(m)
    j = m.joints
    _, R_body = body_frame(m)
    R_thigh, R_fore = m.orientations["left_thigh"], m.orientations["left_forearm"]
    hip, knee = j["left_hip"], j["left_knee"]
    thigh_len = np.linalg.norm(hip - knee, axis=1)
    local = np.stack(
        [np.full_like(thigh_len, PHONE_FRONT_M), np.zeros_like(thigh_len), -PHONE_ALONG_THIGH * thigh_len], -1
    )
    phone_w = hip + np.einsum("tij,tj->ti", R_thigh, local)
    watch_w = j["left_wrist"] + np.einsum("tij,j->ti", R_fore, np.array([0.0, 0.0, WATCH_OUT_M]))

    def to_body(p):  # world point -> pelvis-origin body frame
        return np.einsum("tji,tj->ti", R_body, p - j["pelvis"])

    mid_sh = 0.5 * (j["left_shoulder"] + j["right_shoulder"])
    los = line_of_sight(
        wearer.arm_span,
        to_body(phone_w),
        to_body(watch_w),
        to_body(hip),
        np.einsum("tji,tj->ti", R_body, -R_thigh[:, :, 2]),
        thigh_len,
        to_body(mid_sh),
    )
    return DeviceTrajectories(
        t=np.arange(m.n_frames) / FS,
        joints_b=body_joints(m, R_body),
        R_body=R_body,
        pelvis_w=j["pelvis"],
        shoulder_w=j["left_shoulder"],
        phone_w=phone_w,
        watch_w=watch_w,
        R_phone=R_thigh @ wearer.pocket,
        R_watch=R_fore @ wearer.strap,
        line_of_sight=los,
        arm_span=wearer.arm_span,
    )
