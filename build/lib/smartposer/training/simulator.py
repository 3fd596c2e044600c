"""A sensor simulator for SmartPoser: a kinematic wearer with a phone in the left front pocket and a watch on
the left wrist, doing the study's motions, reported as Core Motion and Nearby Interaction report them.

Figures used (SPEC, "UWB and IMU error figures"; none is Apple's own):

* UWB line-of-sight noise sigma 0.03 m rising linearly to 0.25 m as the line-of-sight fraction falls
  (umotion's synthesiser); under occlusion a *positive*, heavy-tailed bias (log-normal, median 0.8 m
  times the occluded fraction; the paper's raw readings reach far beyond an arm) and dropouts (NaN).
  Rate ~5 Hz with jitter.
* Core Motion: attitude in each device's own reference frame (z vertical, x at an arbitrary yaw per
  device), a slow per-device yaw drift (0.05 deg/s typical, random walk on top) and 0.3 deg noise; user
  acceleration in the device frame in g with a per-session bias of order 30 mg (SPEC: 20-95 mg) and noise.
* Two devices and a radio: the phone at 25 Hz with 2 ms jitter, the watch at 25 Hz with its own phase and
  jitter, reaching the phone 50-80 ms late (WatchConnectivity), UWB at ~5 Hz.

The session begins as a user's does: both devices side by side on a table (still), put on, then a T-pose,
then daily activities and gross-motor transitions with standing, walking and turning.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from smartposer.runtime_ref.layout import GRAVITY_M_S2, RATE_HZ
from smartposer.runtime_ref.recording import Recording

from .motions import ACTIVITIES, IDLE, TERMINAL_POSES, TPOSE, clip_angles, min_jerk

FS = 200.0  # internal simulation rate, Hz
STILL = (0.0, 2.0)
TPOSE_PHASE = (4.3, 7.0)
MOTION_START = 8.0


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


@dataclass(frozen=True)
class Wearer:
    arm_span: float
    shoulder: np.ndarray  # left shoulder in the body frame (pelvis origin), m
    hip: np.ndarray
    upper_arm: float
    forearm: float
    thigh: float
    pocket: np.ndarray  # phone-in-pocket rotation (phone -> thigh frame)
    strap: np.ndarray  # watch-on-wrist rotation (watch -> forearm frame)
    pose_jitter: np.ndarray  # per-wearer style offsets of the activity base poses, deg

    @classmethod
    def random(cls, rng: np.random.Generator) -> Wearer:
        H = float(rng.uniform(1.5, 1.95))  # arm span ~ height
        prop = rng.normal(1.0, 0.03, 5)
        top_up = rng.random() < 0.5
        screen_out = rng.random() < 0.5
        y = np.array([0, 0, 1.0]) if top_up else np.array([0, 0, -1.0])
        z = np.array([1.0, 0, 0]) if screen_out else np.array([-1.0, 0, 0])
        base = np.stack([np.cross(y, z), y, z], axis=1)
        tilt = Rotation.from_rotvec(rng.normal(0, np.radians(10), 3)).as_matrix()
        strap = Rotation.from_euler("xyz", [rng.normal(0, 12), rng.normal(0, 4), rng.normal(0, 4)], degrees=True).as_matrix()
        return cls(
            arm_span=H,
            shoulder=np.array([0.0, 0.105 * H * prop[0], 0.29 * H]),
            hip=np.array([0.0, 0.09 * H, 0.0]),
            upper_arm=0.186 * H * prop[1],
            forearm=0.146 * H * prop[2],
            thigh=0.245 * H * prop[3],
            pocket=base @ tilt,
            strap=strap,
            pose_jitter=rng.normal(0, 8, (len(ACTIVITIES), 5)),
        )


def _program(rng: np.random.Generator, duration: float, wearer: Wearer):
    """Arm angles (N, 5) deg, heading (N,) rad, walking speed (N,) m/s and family (N,) at FS."""
    n = int(round(duration * FS))
    t = np.arange(n) / FS
    keys_t = [0.0, 2.0, 3.2, 4.0, 7.0]
    keys_q = [IDLE, IDLE, IDLE, TPOSE + rng.normal(0, 3, 5) * [1, 1, 0, 0.5, 1], TPOSE]
    keys_q[-1] = keys_q[-2]
    osc = np.zeros((n, 5))
    walk = np.zeros(n)
    family = np.zeros(n, np.int64)
    names = list(ACTIVITIES)
    clock = MOTION_START
    keys_t.append(clock)
    keys_q.append(IDLE)
    while clock < duration:
        if rng.random() < 0.55:  # a daily activity
            k = int(rng.integers(len(names)))
            spec = ACTIVITIES[names[k]]
            base = clip_angles(np.array(spec["base"], float) + wearer.pose_jitter[k])
            length = float(rng.uniform(8, 14))
            move = float(rng.uniform(1.0, 1.6))
            keys_t += [clock + move, clock + length]
            keys_q += [base, base]
            seg = (t >= clock) & (t < clock + length)
            ramp = min_jerk((t[seg] - clock) / move) * min_jerk((clock + length - t[seg]) / move)
            hz = spec["hz"] * rng.uniform(0.8, 1.2)
            amp = np.array(spec["amp"], float) * rng.uniform(0.7, 1.15)
            phase = rng.uniform(0, 2 * np.pi, 5)
            phase[1] = phase[0] + np.pi / 2  # elliptic hand paths
            osc[seg] += ramp[:, None] * amp * np.sin(2 * np.pi * hz * (t[seg, None] - clock) + phase)
            walk[seg] = spec["walk"] * ramp
            family[seg] = 1
            clock += length
        else:  # gross motor: transitions between terminal poses
            poses = list(TERMINAL_POSES.values())
            for _ in range(int(rng.integers(3, 6))):
                q = clip_angles(np.array(poses[int(rng.integers(len(poses)))], float) + rng.normal(0, 6, 5))
                move = float(rng.uniform(0.8, 1.8))
                hold = float(rng.uniform(0.4, 1.2))
                keys_t += [clock + move, clock + move + hold]
                keys_q += [q, q]
                seg = (t >= clock) & (t < clock + move + hold)
                family[seg] = 2
                if rng.random() < 0.25:
                    walk[seg] = 1.1 * min_jerk((t[seg] - clock) / 0.8) * min_jerk((clock + move + hold - t[seg]) / 0.8)
                clock += move + hold
    keys_t = np.array(keys_t)
    keys_q = np.array(keys_q)
    q = np.empty((n, 5))
    seg_i = np.clip(np.searchsorted(keys_t, t, side="right") - 1, 0, len(keys_t) - 2)
    span = np.maximum(keys_t[seg_i + 1] - keys_t[seg_i], 1e-6)
    s = min_jerk((t - keys_t[seg_i]) / span)[:, None]
    q = keys_q[seg_i] * (1 - s) + keys_q[seg_i + 1] * s
    q = clip_angles(q + osc)
    # heading: random turns while moving, none during calibration
    heading = np.zeros(n)
    turn_t = MOTION_START + rng.uniform(2, 6)
    while turn_t < duration:
        amount = np.radians(rng.uniform(-120, 120))
        length = rng.uniform(0.8, 2.0)
        heading += amount * min_jerk((t - turn_t) / length)
        turn_t += length + rng.uniform(3, 10)
    family[t < MOTION_START] = 0
    return t, q, heading, walk, family


def _kinematics(wearer: Wearer, q_deg: np.ndarray, heading: np.ndarray, walk: np.ndarray, t: np.ndarray):
    q = np.radians(q_deg)
    R_upper = _rz(q[:, 0]) @ _ry(-q[:, 1]) @ _rx(q[:, 2])
    R_fore = R_upper @ _rz(-q[:, 3]) @ _rx(q[:, 4])
    elbow = wearer.upper_arm * R_upper[:, :, 0]
    wrist = elbow + wearer.forearm * R_fore[:, :, 0]
    joints = np.stack([np.zeros_like(elbow), elbow, wrist], axis=1)  # shoulder origin, body frame
    # body in the world: walking along the heading with a vertical bob; the thigh swings with the stride
    step_hz = 0.9
    dx = np.stack([np.cos(heading), np.sin(heading), np.zeros_like(heading)], -1) * walk[:, None] / FS
    pos = np.cumsum(dx, axis=0)
    pos[:, 2] = 0.025 * np.sin(2 * np.pi * 2 * step_hz * t) * (walk / 1.2) + 0.95
    R_body = _rz(heading)
    theta = np.radians(22.0) * (walk / 1.2) * np.sin(2 * np.pi * step_hz * t) + np.radians(2.0) * np.sin(2 * np.pi * 0.13 * t)
    R_thigh = _ry(-theta)
    phone_b = wearer.hip + np.einsum("tij,j->ti", R_thigh, np.array([0.075, 0.0, -0.4 * wearer.thigh]))
    watch_b = wearer.shoulder + wrist + np.einsum("tij,j->ti", R_fore, np.array([0.0, 0.0, 0.025]))
    phone_w = pos + np.einsum("tij,tj->ti", R_body, phone_b)
    watch_w = pos + np.einsum("tij,tj->ti", R_body, watch_b)
    R_phone = R_body @ R_thigh @ wearer.pocket
    R_watch = R_body @ R_fore @ wearer.strap
    return joints, phone_b, watch_b, phone_w, watch_w, R_phone, R_watch, R_thigh


def _line_of_sight(wearer: Wearer, phone_b: np.ndarray, watch_b: np.ndarray, R_thigh: np.ndarray) -> np.ndarray:
    """Fraction of the phone-watch segment outside the torso (elliptic cylinder) and the left thigh."""
    H = wearer.arm_span
    s = np.linspace(0.15, 1.0, 18)
    pts = phone_b[:, None] + s[None, :, None] * (watch_b - phone_b)[:, None]
    ax, ay = 0.11 * H / 1.75, 0.19 * H / 1.75
    torso = ((pts[..., 0] / ax) ** 2 + (pts[..., 1] / ay) ** 2 < 1) & (pts[..., 2] > -0.05) & (pts[..., 2] < wearer.shoulder[2] + 0.05)
    axis = -R_thigh[:, :, 2]  # thigh axis, hip -> knee
    rel = pts - wearer.hip
    along = np.clip(np.einsum("tpi,ti->tp", rel, axis), 0, wearer.thigh)
    radial = np.linalg.norm(rel - along[..., None] * axis[:, None], axis=-1)
    thigh = radial < 0.075
    geometric = (torso | thigh).mean(axis=1)
    # the phone's antenna lies against the thigh: a path that leaves it backwards or to the right
    # goes through the leg and pelvis even when the straight line misses the torso
    d = watch_b - phone_b
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    outward = np.array([1.0, 0.6, 0.0]) / np.hypot(1.0, 0.6)
    antenna = np.clip(0.35 - d @ outward, 0.0, 1.0) / 1.35
    return 1.0 - np.maximum(geometric, antenna)


def _stamps(rng, duration, rate, jitter, phase=0.0):
    n = int((duration - phase) * rate) - 1
    t = phase + np.arange(n) / rate + rng.normal(0, jitter, n)
    t = np.maximum.accumulate(t)
    t[1:] = np.maximum(t[1:], t[:-1] + 1e-4)
    return t[(t > 0) & (t < duration - 1.0 / FS)]


def simulate_session(seed: int, duration_s: float = 120.0, wearer: Wearer | None = None, wearer_id: str = "") -> Recording:
    """One simulated session: calibration phases, then motion; returned as a ``Recording``."""
    rng = np.random.default_rng(seed)
    wearer = wearer or Wearer.random(rng)
    t, q, heading, walk, family = _program(rng, duration_s, wearer)
    joints, phone_b, watch_b, phone_w, watch_w, R_phone, R_watch, R_thigh = _kinematics(wearer, q, heading, walk, t)
    # calibration phase 1: both devices flat side by side on a table, same physical orientation
    still = t < 2.0
    R_table = _rz(np.full(still.sum(), rng.uniform(-np.pi, np.pi)))
    R_phone[still] = R_table
    R_watch[still] = R_table
    phone_w[still] = [0.5, 0.0, 0.8]
    watch_w[still] = [0.5, 0.12, 0.8]
    los = _line_of_sight(wearer, phone_b, watch_b, R_thigh)
    los[still] = 1.0
    true_d = np.linalg.norm(watch_w - phone_w, axis=1)

    def acc(p):
        return np.gradient(np.gradient(p, 1 / FS, axis=0), 1 / FS, axis=0)

    acc_phone_w, acc_watch_w = acc(phone_w), acc(watch_w)
    acc_phone_w[still] = 0.0
    acc_watch_w[still] = 0.0

    def device(R_world, a_world, stamps, yaw0, drift_rate):
        idx = np.clip(np.round(stamps * FS).astype(int), 0, len(t) - 1)
        walk_noise = np.cumsum(rng.normal(0, np.radians(0.05) / np.sqrt(RATE_HZ), len(idx)))
        yaw = yaw0 + drift_rate * stamps + walk_noise
        R_ref = _rz(-yaw) @ R_world[idx]
        noise = Rotation.from_rotvec(rng.normal(0, np.radians(0.3), (len(idx), 3))).as_matrix()
        quat = Rotation.from_matrix(R_ref @ noise).as_quat()
        a_dev = np.einsum("tji,tj->ti", R_world[idx], a_world[idx]) / GRAVITY_M_S2
        a_dev += rng.normal(0, 0.03, 3) + rng.normal(0, 0.01, (len(idx), 3))
        return quat, a_dev, idx

    phone_t = _stamps(rng, duration_s, RATE_HZ, 0.002)
    watch_t = _stamps(rng, duration_s, RATE_HZ, 0.003, phase=float(rng.uniform(0, 1 / RATE_HZ)))
    uwb_t = _stamps(rng, duration_s, 5.0, 0.01, phase=float(rng.uniform(0, 0.2)))
    pq, pa, p_idx = device(R_phone, acc_phone_w, phone_t, rng.uniform(-np.pi, np.pi), np.radians(rng.normal(0, 0.05)))
    wq, wa, _ = device(R_watch, acc_watch_w, watch_t, rng.uniform(-np.pi, np.pi), np.radians(rng.normal(0, 0.05)))
    u_idx = np.clip(np.round(uwb_t * FS).astype(int), 0, len(t) - 1)
    occ = 1.0 - los[u_idx]
    sigma = 0.03 + (0.25 - 0.03) * occ
    bias = occ * np.exp(rng.normal(np.log(0.8), 0.8, len(u_idx)))
    meas = true_d[u_idx] + rng.normal(0, 1, len(u_idx)) * sigma + bias
    drop = rng.random(len(u_idx)) < 0.02 + 0.3 * occ
    meas = np.where(drop, np.nan, np.maximum(meas, 0.0))
    return Recording(
        arm_span_m=wearer.arm_span,
        phone_t=phone_t, phone_quat=pq, phone_acc_g=pa,
        watch_t=watch_t, watch_quat=wq, watch_acc_g=wa,
        uwb_t=uwb_t, uwb_distance_m=meas,
        calib_still=np.array([0.3, 1.9]), calib_tpose=np.array(TPOSE_PHASE),
        watch_arrival_t=watch_t + 0.05 + rng.uniform(0, 0.03, len(watch_t)),
        uwb_arrival_t=uwb_t + 0.01,
        gt_joints_m=joints[p_idx], gt_distance_m=true_d[p_idx], family=family[p_idx],
        wearer=wearer_id or f"sim-{seed}",
    )


def simulate_dataset(seeds: list[int], duration_s: float) -> tuple[list[Recording], float]:
    """Several wearers (one session each); returns the recordings and the simulator's frames per second."""
    t0 = time.perf_counter()
    recs = [simulate_session(s, duration_s) for s in seeds]
    frames = sum(len(r.phone_t) for r in recs)
    return recs, frames / (time.perf_counter() - t0)
