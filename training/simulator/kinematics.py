"""A ``Motion``: a body's joint positions over time, the one input of the device-trajectory stage.

Why a separate type: with the body described as joint positions (what every motion
capture format can be reduced to), a DeepMimic clip, a BVH file or an AMASS export drives the same
device and sensor models as the procedural generator (``trajectories``, ``sensors``).

Frame and units (``docs/motion_format.md``): metres; world frame z up, x forward of the body at rest,
y to the body's left (right-handed). Required joints: ``REQUIRED_JOINTS``. Optional: ``left_hand``,
``neck`` and any others (carried along, scaled and mirrored, otherwise unused). Optional per-joint
orientations (``orientations[name]``, (T, 3, 3) rotation matrices, body-part frame -> world), used in
preference to frames derived from positions:

* ``left_forearm``: x along elbow -> wrist, z out of the back of the hand (palm down at T-pose, so at
  T-pose the frame is ``runtime_ref.calibration.TPOSE_FOREARM``), y = z x x.
* ``left_thigh``: z along knee -> hip, y to the body's left (the hip's flexion axis), x = y x z (forward
  when standing).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, RotationSpline

from smartposer.runtime_ref.errors import InputError

from .activities import min_jerk

REQUIRED_JOINTS: tuple[str, ...] = (
    "pelvis",
    "left_hip",
    "right_hip",
    "left_knee",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "left_wrist",
)
OPTIONAL_JOINTS: tuple[str, ...] = ("left_hand", "neck")
ORIENTATIONS: tuple[str, ...] = ("left_forearm", "left_thigh")

#: the arm proportions of ``simulator.Wearer.random`` (fractions of the arm span)
UPPER_ARM_PER_SPAN = 0.186
FOREARM_PER_SPAN = 0.146


@dataclass
class Motion:
    joints: dict[str, np.ndarray]  # name -> (T, 3) metres, world frame z up
    rate_hz: float
    name: str = ""
    source: str = "<memory>"
    orientations: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (T, 3, 3)

    def __post_init__(self) -> None:
        self.joints, self.orientations = dict(self.joints), dict(self.orientations)  # never the caller's dicts
        check_motion(self)

    @property
    def n_frames(self) -> int:
        return len(self.joints["pelvis"])

    @property
    def duration_s(self) -> float:
        return (self.n_frames - 1) / self.rate_hz

    def replace(self, joints=None, rate_hz=None, name=None, orientations=None) -> Motion:
        return Motion(
            joints=self.joints if joints is None else joints,
            rate_hz=self.rate_hz if rate_hz is None else rate_hz,
            name=self.name if name is None else name,
            source=self.source,
            orientations=self.orientations if orientations is None else orientations,
        )


#: a motion's frame rate, bounded because every later step (resampling to the simulator's 200 Hz, the
#: take alignment) allocates by duration or by frames: a 3 kB file claiming 1e9 Hz or 1e-8 Hz asked for
#: gigabytes. Motion capture runs at 24-960 Hz.
MIN_RATE_HZ = 1.0
MAX_RATE_HZ = 2000.0
#: the longest motion read (two hours; a simulated session is at most one)
MAX_MOTION_SECONDS = 7200.0


def check_motion(m: Motion) -> None:
    """Required joints present, every array (T, 3) / (T, 3, 3) with one T, finite; ``InputError`` otherwise."""
    where = m.source if not m.name else f"{m.source} ({m.name})"
    if not (np.isfinite(m.rate_hz) and MIN_RATE_HZ <= m.rate_hz <= MAX_RATE_HZ):
        raise InputError(
            f"{where}: rate_hz must be {MIN_RATE_HZ:g} to {MAX_RATE_HZ:g} Hz (a BVH Frame Time of "
            f"{1 / MAX_RATE_HZ:g} to {1 / MIN_RATE_HZ:g} s), got {m.rate_hz!r}"
        )
    missing = [j for j in REQUIRED_JOINTS if j not in m.joints]
    if missing:
        raise InputError(f"{where}: missing joint(s) {', '.join(missing)} (required: {', '.join(REQUIRED_JOINTS)})")
    n = len(np.asarray(m.joints["pelvis"]))
    if n < 2:
        raise InputError(f"{where}: a motion needs at least 2 frames, got {n}")
    if (n - 1) / m.rate_hz > MAX_MOTION_SECONDS:
        raise InputError(
            f"{where}: {n} frames at {m.rate_hz:g} Hz is {(n - 1) / m.rate_hz:.0f} s of motion (at most "
            f"{MAX_MOTION_SECONDS:.0f} s); refused before it is resampled"
        )
    for name, a in list(m.joints.items()):
        a = np.asarray(a, dtype=np.float64)
        if a.shape != (n, 3):
            raise InputError(f"{where}: joint {name!r} has shape {a.shape}, expected ({n}, 3)")
        if not np.isfinite(a).all():
            raise InputError(f"{where}: joint {name!r} has NaN/inf at frame {int(np.argwhere(~np.isfinite(a))[0][0])}")
        m.joints[name] = a
    for name, R in list(m.orientations.items()):
        R = np.asarray(R, dtype=np.float64)
        if R.shape != (n, 3, 3) or not np.isfinite(R).all():
            raise InputError(f"{where}: orientation {name!r} must be finite ({n}, 3, 3), got {R.shape}")
        err = np.abs(np.einsum("tji,tjk->tik", R, R) - np.eye(3)).max()
        if err > 1e-3 or (np.linalg.det(R) < 0).any():
            raise InputError(f"{where}: orientation {name!r} is not a rotation (|R^T R - I| {err:.2g})")
        m.orientations[name] = R


def _times(m: Motion) -> np.ndarray:
    return np.arange(m.n_frames) / m.rate_hz


def sample(m: Motion, t: np.ndarray) -> Motion:
    """The motion at times ``t`` (s, from its first frame; clipped to its span), at rate ``1/dt`` of ``t``.

    Positions by a cubic spline and orientations by a rotation spline, so the second derivative (the
    simulated IMU's acceleration) has no spikes at the original frames, as linear interpolation would."""
    src = _times(m)
    t = np.clip(np.asarray(t, float), 0.0, src[-1])
    rate = 1.0 / float(np.median(np.diff(t))) if len(t) > 1 else m.rate_hz
    joints = {k: CubicSpline(src, v, axis=0)(t) for k, v in m.joints.items()}
    orient = {k: RotationSpline(src, Rotation.from_matrix(v))(t).as_matrix() for k, v in m.orientations.items()}
    return m.replace(joints=joints, rate_hz=rate, orientations=orient)


def resample(m: Motion, rate_hz: float) -> Motion:
    """The same motion at another frame rate (its duration rounded down to whole frames)."""
    n = int(np.floor(m.duration_s * rate_hz + 1e-9)) + 1
    out = sample(m, np.arange(n) / rate_hz)
    out.rate_hz = float(rate_hz)
    return out


def time_warp(m: Motion, factor: float) -> Motion:
    """Played ``factor`` times as fast (2: half the duration), at the same frame rate: speed augmentation."""
    if not factor > 0:
        raise InputError(f"time_warp factor must be > 0, got {factor}")
    n = int(np.floor(m.duration_s / factor * m.rate_hz + 1e-9)) + 1
    out = sample(m, np.arange(n) * factor / m.rate_hz)
    out.rate_hz = m.rate_hz
    return out


def _rz(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotate_heading(m: Motion, yaw: float) -> Motion:
    """Turned by ``yaw`` (rad) about the vertical through the first frame's pelvis: heading augmentation.
    The shoulder-origin body-frame joints (the model's targets) do not change."""
    R = _rz(yaw)
    c = m.joints["pelvis"][0] * np.array([1.0, 1.0, 0.0])
    joints = {k: (v - c) @ R.T + c for k, v in m.joints.items()}
    return m.replace(joints=joints, orientations={k: R @ v for k, v in m.orientations.items()})


def _swap(name: str) -> str:
    if name.startswith("left_"):
        return "right_" + name[5:]
    if name.startswith("right_"):
        return "left_" + name[6:]
    return name


_MIRROR = np.diag([1.0, -1.0, 1.0])


def mirror(m: Motion) -> Motion:
    """Reflected in the body's sagittal plane (y -> -y) with left_/right_ names swapped: the right arm's
    motion becomes a left-arm motion (augmentation). Orientation frames ``R -> M R M`` with
    ``M = diag(1, -1, 1)``: a frame whose axes are defined by the same anatomical rule on both sides (see
    the module docstring) maps onto its mirror-side counterpart and stays right-handed. Twice: identity."""
    joints = {_swap(k): v * np.array([1.0, -1.0, 1.0]) for k, v in m.joints.items()}
    orient = {_swap(k): _MIRROR @ v @ _MIRROR for k, v in m.orientations.items()}
    return m.replace(joints=joints, orientations=orient, name=m.name + " (mirrored)" if m.name else "")


def lowpass(m: Motion, cutoff_hz: float = 6.0) -> Motion:
    """Zero-phase low-pass (2nd-order Butterworth, forwards and backwards) of the joint positions, and of
    the orientation matrices' entries re-orthonormalised (nearest rotation, by SVD).

    Why: a one-frame marker glitch of 2 cm at 30 Hz becomes a 10 g spike in a simulated accelerometer. 6 Hz
    is the customary cut-off for human movement data. Not applied by default: it is a choice about the
    data, and it bends the motion slightly (the arm bones are then no longer exactly rigid; ``retarget``
    after it restores them)."""
    from scipy.signal import butter, filtfilt

    if not 0 < cutoff_hz < m.rate_hz / 2:
        raise InputError(f"lowpass cut-off must be in (0, {m.rate_hz / 2:g}) Hz, got {cutoff_hz}")
    b, a = butter(2, cutoff_hz / (m.rate_hz / 2))
    if m.n_frames <= 3 * max(len(a), len(b)):
        raise InputError(f"{m.source}: {m.n_frames} frames are too few to low-pass")
    joints = {k: filtfilt(b, a, v, axis=0) for k, v in m.joints.items()}
    orient = {}
    for k, R in m.orientations.items():
        u, _, vt = np.linalg.svd(filtfilt(b, a, R, axis=0))
        d = np.sign(np.linalg.det(u @ vt))
        u[:, :, 2] *= d[:, None]
        orient[k] = u @ vt
    return m.replace(joints=joints, orientations=orient)


def arm_lengths(m: Motion) -> tuple[float, float]:
    """Median left upper-arm and forearm lengths over the frames, metres."""
    j = m.joints
    upper = np.linalg.norm(j["left_elbow"] - j["left_shoulder"], axis=1)
    fore = np.linalg.norm(j["left_wrist"] - j["left_elbow"], axis=1)
    return float(np.median(upper)), float(np.median(fore))


def retarget(m: Motion, arm_span: float, upper_arm: float | None = None, forearm: float | None = None) -> Motion:
    """Fitted to a wearer of ``arm_span`` metres: left upper arm ``upper_arm`` (default 0.186 span) and
    forearm ``forearm`` (default 0.146 span), exactly, in every frame.

    First the whole skeleton is scaled uniformly about the world origin (the ground stays at its height)
    so that the median left-arm length matches; then the elbow and wrist are moved along the measured
    bone directions so that each frame's bone lengths are exact (mocap bones vary by a few mm between
    frames); ``left_hand`` moves with the wrist. The rest of the body keeps the uniform scale."""
    upper_arm = UPPER_ARM_PER_SPAN * arm_span if upper_arm is None else upper_arm
    forearm = FOREARM_PER_SPAN * arm_span if forearm is None else forearm
    mu, mf = arm_lengths(m)
    if mu <= 1e-6 or mf <= 1e-6:
        raise InputError(f"{m.source}: left arm segments of zero length; cannot retarget")
    s = (upper_arm + forearm) / (mu + mf)
    j = {k: v * s for k, v in m.joints.items()}
    sh, el, wr = j["left_shoulder"], j["left_elbow"], j["left_wrist"]

    def unit(v):
        n = np.linalg.norm(v, axis=1, keepdims=True)
        if (n < 1e-9).any():
            raise InputError(f"{m.source}: a left arm bone has zero length in some frame; cannot retarget")
        return v / n

    new_el = sh + unit(el - sh) * upper_arm
    new_wr = new_el + unit(wr - el) * forearm
    if "left_hand" in j:
        j["left_hand"] = j["left_hand"] - wr + new_wr
    j["left_elbow"], j["left_wrist"] = new_el, new_wr
    return m.replace(joints=j)


def concat(parts: list[Motion], name: str = "") -> Motion:
    """Motions at one rate, back to back (the joints and orientations all parts have)."""
    rate = parts[0].rate_hz
    if any(abs(p.rate_hz - rate) > 1e-9 for p in parts):
        raise InputError("concat: motions must share one frame rate")
    keys = set.intersection(*(set(p.joints) for p in parts))
    okeys = set.intersection(*(set(p.orientations) for p in parts))
    return Motion(
        joints={k: np.concatenate([p.joints[k] for p in parts]) for k in keys},
        rate_hz=rate,
        name=name or parts[-1].name,
        source=parts[-1].source,
        orientations={k: np.concatenate([p.orientations[k] for p in parts]) for k in okeys},
    )


#: Parent of each known joint (root: the pelvis), for blends that turn bones instead of stretching them.
PARENTS: dict[str, str] = {
    "left_hip": "pelvis",
    "right_hip": "pelvis",
    "neck": "pelvis",
    "chest": "pelvis",
    "left_shoulder": "pelvis",
    "right_shoulder": "pelvis",
    "left_knee": "left_hip",
    "right_knee": "right_hip",
    "left_ankle": "left_knee",
    "right_ankle": "right_knee",
    "left_elbow": "left_shoulder",
    "right_elbow": "right_shoulder",
    "left_wrist": "left_elbow",
    "right_wrist": "right_elbow",
    "left_hand": "left_wrist",
    "right_hand": "right_wrist",
}


def arc_rotvec(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) of the least rotation taking unit vectors ``a`` to ``b`` (..., 3); for
    (anti)parallel pairs the axis is any perpendicular of ``a``. Scale it to turn part of the way."""
    a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
    axis = np.cross(a, b)
    sin = np.linalg.norm(axis, axis=-1, keepdims=True)
    angle = np.arctan2(sin, np.sum(a * b, axis=-1, keepdims=True))
    perp = np.cross(a, np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]))
    axis = np.where(sin > 1e-9, axis, perp)
    return axis / np.linalg.norm(axis, axis=-1, keepdims=True) * angle


def _depth(name: str) -> int:
    return 0 if name not in PARENTS else 1 + _depth(PARENTS[name])


def blend_poses(a: dict[str, np.ndarray], b: dict[str, np.ndarray], s: np.ndarray) -> dict[str, np.ndarray]:
    """Joint positions (n, 3) going from pose ``a`` to pose ``b`` (name -> (3,)) by fractions ``s`` (n,):
    the pelvis (and any joint without a known parent) moves in a straight line, every other bone turns
    about its parent joint (slerp of its direction) with its length interpolated, so an arm swinging from
    down to up goes round, not through the chest."""
    s = np.asarray(s, float)
    out: dict[str, np.ndarray] = {}
    for k in sorted(a, key=_depth):
        parent = PARENTS.get(k)
        if parent is None or parent not in a:
            out[k] = a[k] + s[:, None] * (b[k] - a[k])
            continue
        da, db = a[k] - a[parent], b[k] - b[parent]
        la, lb = np.linalg.norm(da), np.linalg.norm(db)
        ua, ub = da / max(la, 1e-12), db / max(lb, 1e-12)
        d = Rotation.from_rotvec(np.outer(s, arc_rotvec(ua, ub))).apply(ua)
        out[k] = out[parent] + (la + s[:, None] * (lb - la)) * d
    return out


def line_heading(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(T,) heading, rad, of a body part whose left-right line (``left - right``) is its y axis."""
    y = left - right
    return np.arctan2(-y[:, 0], y[:, 1])


def heading(m: Motion) -> np.ndarray:
    """(T,) body heading, rad: the hip line (left hip - right hip) is the body's y axis."""
    return line_heading(m.joints["left_hip"], m.joints["right_hip"])


def body_frame(m: Motion) -> tuple[np.ndarray, np.ndarray]:
    """Heading (N,) rad and ``R_body = Rz(heading)`` (N, 3, 3) from the hip line."""
    yaw = heading(m)
    c, s = np.cos(yaw), np.sin(yaw)
    o, z = np.ones_like(c), np.zeros_like(c)
    R = np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)
    return yaw, R


def eased(m: Motion, ease_s: float = 0.5) -> Motion:
    """The clip played on a clock that starts and ends at rest (speed ramps 0 -> 1 over ``ease_s`` at the
    start and 1 -> 0 at the end; at most a third of the clip), at the same frame rate: it then begins and
    ends without a velocity step, so clips can be joined and held."""
    D = m.duration_s
    E = min(ease_s, D / 3)
    P = D + E
    p = np.arange(int(np.floor(P * m.rate_hz + 1e-9)) + 1) / m.rate_hz
    tau = np.where(p < E, p * p / (2 * E), np.where(p > P - E, D - (P - p) ** 2 / (2 * E), p - E / 2))
    out = sample(m, np.clip(tau, 0, D))
    out.rate_hz = m.rate_hz
    return out


def chain(motions: list[Motion], blend_s: float = 1.0, ease_s: float = 0.5, name: str = "") -> Motion:
    """Clips one after another, as one longer motion at the first clip's rate: each eased in and out
    (``eased``), turned and moved so that it starts where and facing how the previous one ended (its
    height kept), with a ``blend_s`` min-jerk transition (``blend_poses``; orientations slerped) between.

    Why: DeepMimic's clips last 0.8-4.4 s, shorter than one 125-frame training window after a calibration
    prefix; chained (the same clip repeated, or several) they make sessions of any length."""
    rate = motions[0].rate_hz
    parts: list[Motion] = []
    prev: Motion | None = None
    nb = max(round(blend_s * rate), 1)
    s = min_jerk((np.arange(1, nb + 1)) / (nb + 1))
    for m in motions:
        m = eased(m if abs(m.rate_hz - rate) < 1e-9 else resample(m, rate), ease_s)
        if prev is not None:
            yaw = heading(prev)[-1] - heading(m)[0]
            m = rotate_heading(m, yaw)
            shift = (prev.joints["pelvis"][-1] - m.joints["pelvis"][0]) * np.array([1.0, 1.0, 0.0])
            m = m.replace(joints={k: v + shift for k, v in m.joints.items()})
            keys = [k for k in prev.joints if k in m.joints]
            a = {k: prev.joints[k][-1] for k in keys}
            b = {k: m.joints[k][0] for k in keys}
            orient = {}
            for k in set(prev.orientations) & set(m.orientations):
                Ra = Rotation.from_matrix(prev.orientations[k][-1])
                rel = (Ra.inv() * Rotation.from_matrix(m.orientations[k][0])).as_rotvec()
                orient[k] = (Ra * Rotation.from_rotvec(np.outer(s, rel))).as_matrix()
            parts.append(Motion(joints=blend_poses(a, b, s), rate_hz=rate, orientations=orient))
        parts.append(m)
        prev = m
    return concat(parts, name=name or "+".join(m.name for m in motions))


#: the joints and orientation ``transplant_arm`` takes from the arm's motion (the left arm below the shoulder)
ARM_PARTS: tuple[str, ...] = ("left_elbow", "left_wrist", "left_hand")


#: the joints and orientations that turn with the torso about the spine (``twist_torso``)
UPPER_BODY: tuple[str, ...] = (
    "neck",
    "chest",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hand",
    "right_hand",
    "left_forearm",
    "right_forearm",
)


def twist_torso(m: Motion, angle: np.ndarray) -> Motion:
    """``m`` with the upper body (``UPPER_BODY``) turned by ``angle`` (T,) rad about the spine: the axis from
    the pelvis to the mid-shoulder point of each frame, through the pelvis. Hips and legs stay; the
    shoulders' mid-point stays, so it is an axial twist in any posture, lying as well as upright.

    Why (augmentation): each clip's shoulders keep their own relation to its hips; twisting them (as
    ``simulator.trunk_twist`` does for the procedural torso) teaches that the arm's heading is not the
    pelvis's, which the target frame follows."""
    angle = np.asarray(angle, float)
    if angle.shape != (m.n_frames,):
        raise InputError(f"twist_torso: angle has shape {angle.shape}, the motion {m.n_frames} frames")
    pelvis = m.joints["pelvis"]
    axis = 0.5 * (m.joints["left_shoulder"] + m.joints["right_shoulder"]) - pelvis
    axis = axis / np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
    Q = Rotation.from_rotvec(axis * angle[:, None]).as_matrix()
    joints = {
        k: (pelvis + np.einsum("tij,tj->ti", Q, v - pelvis) if k in UPPER_BODY else v) for k, v in m.joints.items()
    }
    orient = {k: (Q @ v if k in UPPER_BODY else v) for k, v in m.orientations.items()}
    return m.replace(joints=joints, orientations=orient)


def transplant_arm(body: Motion, arm: Motion, name: str = "") -> Motion:
    """``body``'s motion with the left arm of ``arm``: each frame's elbow, wrist (and hand) relative to the
    left shoulder in ``arm``'s shoulder-origin heading frame (the model's target frame, z up), placed on
    ``body``'s shoulder in ``body``'s heading frame; the forearm's orientation likewise. At ``body``'s rate
    (``arm`` is resampled to it); as long as the shorter of the two.

    Why (augmentation): a clip's arm moves with its own legs, so ten clips teach ten fixed arm-and-body
    pairings, and a model can learn the arm from the thigh. Real arms from one clip on real bodies from
    another keep each part's motion real and its relation to gravity, and break that pairing. The arm's
    relation to the torso is not kept (a leaning body may carry an arm recorded upright)."""
    if abs(body.rate_hz - arm.rate_hz) > 1e-9:
        arm = resample(arm, body.rate_hz)
    if "left_forearm" not in arm.orientations:
        raise InputError(f"{arm.source}: transplant_arm needs the arm motion's left_forearm orientation")
    n = min(body.n_frames, arm.n_frames)
    Rb, Ra = body_frame(body)[1][:n], body_frame(arm)[1][:n]
    turn = np.einsum("tij,tkj->tik", Rb, Ra)  # Rb Ra^T: arm's heading frame -> body's
    sh_a, sh_b = arm.joints["left_shoulder"][:n], body.joints["left_shoulder"][:n]
    joints = {k: v[:n] for k, v in body.joints.items()}
    joints.pop("left_hand", None)  # the body's hand would not follow the new wrist
    for k in ARM_PARTS:
        if k in arm.joints:
            joints[k] = sh_b + np.einsum("tij,tj->ti", turn, arm.joints[k][:n] - sh_a)
    orient = {k: v[:n] for k, v in body.orientations.items()}
    orient["left_forearm"] = turn @ arm.orientations["left_forearm"][:n]
    return Motion(
        joints=joints,
        rate_hz=body.rate_hz,
        name=name or f"{body.name} + arm of {arm.name}",
        source=body.source,
        orientations=orient,
    )
