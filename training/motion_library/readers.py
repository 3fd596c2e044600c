"""One reader per rig: a library file's bytes -> ``Motion`` (metres, z up, x forward, y left), checked.

Why per rig and not per format: the four BVH rigs name their joints differently, and carry the forearm's roll
(pronation, what turns the watch) in different bones; the BVH and ASF/AMC parsing and forward kinematics are
``simulator.mocap``'s (``bvh_forward_kinematics``, ``parse_asf``/``parse_amc``/``asf_amc_forward_kinematics``).

The forearm frame (``left_forearm``: x elbow -> wrist, z out of the back of the hand) takes its x from the
positions and its z from the distal segment, made perpendicular to x (so wrist flexion does not tilt it):

* ``hand`` rigs (cgspeed, iClone): the back of the hand is ``(thumb base - wrist) x (middle finger base -
  wrist)``, the hand's own geometry, whichever bone the rig puts the twist in (iClone's
  ``ForearmTwist01/02``, cgspeed's ``lForeArm``/``lHand``): the hand turns with the radius.
* ``segment`` rigs: a bone's rotation applied to the back of the hand at the rig's rest pose (a palm-down
  T-pose, +y of the file): ``lwrist`` (CMU's ASF names, whose ``lwrist`` carries the forearm's twist) and
  ReActIdle's ``forearm.L`` (no hand joint: the wrist is that bone's End Site).
* TUM-HRC's hand has no fingers and its rest pose is not a T-pose: its forearm frame is derived from the
  positions (``trajectories.forearm_frames``: no pronation). It has no legs either: its hips are put on the
  shoulder line and its knee below them, so it is only ever an arm (``catalog`` use ``arm``, for
  ``transplant_arm`` onto another source's body, whose legs it takes).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from smartposer.runtime_ref.errors import InputError, RecordingError

from ..simulator.kinematics import Motion, body_frame, mirror
from ..simulator.mocap import (
    INCH_M,
    Y_UP_FACING_Z_TO_OURS,
    Z_UP_FACING_Y_TO_OURS,
    asf_amc_forward_kinematics,
    bvh_forward_kinematics,
    parse_amc,
    parse_asf,
)
from ..simulator.trajectories import forearm_frames
from .catalog import Entry

_SIDES = ("left", "right")


@dataclass(frozen=True)
class Rig:
    left: dict[str, str]  # ours -> the file's joint (BVH) or bone (ASF: its distal end), the left side
    middle: dict[str, str]  # pelvis, neck, head
    forearm: tuple[str, ...]  # ("hand", wrist, thumb, middle) | ("segment", bone) | ("positions",), left side
    right: tuple[str, str]  # a left name -> its right counterpart: the first ``right[0]`` becomes ``right[1]``
    replace_offsets: bool = False  # position channels are the whole local position (Blender's exporter)
    arm_only: bool = False
    crown_m: float = 0.25  # the head joint to the crown plus the ankle above the sole (``stature``)
    back: tuple[float, float, float] = (0.0, 1.0, 0.0)  # a "segment" rig's back of the hand at rest, file axes

    def name(self, left_name: str, side: str) -> str:
        return left_name if side == "left" else left_name.replace(*self.right, 1)

    @property
    def joints(self) -> dict[str, str]:
        right = {"right_" + k[5:]: self.name(v, "right") for k, v in self.left.items()}
        return self.left | right | self.middle


_CGSPEED = {"left_hip": "lThigh", "left_knee": "lShin", "left_ankle": "lFoot", "left_shoulder": "lShldr"}
_CGSPEED |= {"left_elbow": "lForeArm", "left_wrist": "lHand", "left_hand": "lMid1", "left_toe": "lFoot/end"}
_CC = {"left_hip": "CC_Base_L_Thigh", "left_knee": "CC_Base_L_Calf", "left_ankle": "CC_Base_L_Foot"}
_CC |= {"left_shoulder": "CC_Base_L_Upperarm", "left_elbow": "CC_Base_L_Forearm", "left_wrist": "CC_Base_L_Hand"}
_CC |= {"left_hand": "CC_Base_L_Mid1", "left_toe": "CC_Base_L_ToeBase"}
_ASF_BVH = {"left_hip": "lfemur", "left_knee": "ltibia", "left_ankle": "lfoot", "left_shoulder": "lhumerus"}
_ASF_BVH |= {"left_elbow": "lradius", "left_wrist": "lwrist", "left_hand": "lfingers", "left_toe": "ltoes"}
_REACT = {"left_hip": "thigh.L", "left_knee": "shin.L", "left_ankle": "foot.L", "left_shoulder": "upper_arm.L"}
_REACT |= {"left_elbow": "forearm.L", "left_wrist": "forearm.L/end", "left_toe": "foot.L/end"}  # End Sites
_TUM = {"left_shoulder": "left_upper_arm", "left_elbow": "left_forearm", "left_wrist": "left_hand"}
_ASF = {"left_hip": "lhipjoint", "left_knee": "lfemur", "left_ankle": "ltibia", "left_shoulder": "lclavicle"}
_ASF |= {"left_elbow": "lhumerus", "left_wrist": "lradius", "left_hand": "lhand", "left_toe": "ltoes"}

RIGS: dict[str, Rig] = {
    "cmu_cgspeed": Rig(
        _CGSPEED, {"pelvis": "hip", "neck": "neck", "head": "head"}, ("hand", "lHand", "lThumb1", "lMid1"), ("l", "r")
    ),
    "cmu_przestr16": Rig(
        _ASF_BVH, {"pelvis": "hip", "neck": "lowerneck", "head": "head"}, ("segment", "lwrist"), ("l", "r")
    ),
    "iclone": Rig(
        _CC,
        {"pelvis": "CC_Base_Hip", "neck": "CC_Base_NeckTwist01", "head": "CC_Base_Head"},
        ("hand", "CC_Base_L_Hand", "CC_Base_L_Thumb1", "CC_Base_L_Mid1"),
        ("_L_", "_R_"),
    ),
    "reactidle": Rig(
        _REACT, {"pelvis": "pelvis", "neck": "neck", "head": "face"}, ("segment", "forearm.L"), (".L", ".R"), True
    ),
    "tum_hrc": Rig(
        _TUM, {"pelvis": "hip", "neck": "neck", "head": "head"}, ("positions",), ("left", "right"), arm_only=True
    ),
    "hdm05_asf": Rig(  # ASF's head bone ends at the crown
        _ASF, {"pelvis": "root", "neck": "lowerneck", "head": "head"}, ("segment", "lwrist"), ("l", "r"), crown_m=0.08
    ),
}


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def forearm_frame(elbow: np.ndarray, wrist: np.ndarray, back: np.ndarray) -> np.ndarray:
    """(T, 3, 3) left forearm frames: x elbow -> wrist, z ``back`` made perpendicular to x, y = z x x."""
    x = _unit(wrist - elbow)
    z = _unit(back - np.sum(back * x, axis=1, keepdims=True) * x)
    return np.stack([x, np.cross(z, x), z], axis=-1)


_M = np.diag([1.0, -1.0, 1.0])


def _forearms(rig: Rig, pos: dict, rot: dict, joints: dict, A: np.ndarray) -> dict[str, np.ndarray]:
    """``left_forearm`` and ``right_forearm`` (the right by the mirror-image rule, ``M F M``)."""
    out = {}
    kind = rig.forearm[0]
    for side in _SIDES:
        el, wr = joints[f"{side}_elbow"], joints[f"{side}_wrist"]
        if kind == "hand":
            w, t, m = (pos[rig.name(n, side)] @ A.T for n in rig.forearm[1:])
            back = np.cross(t - w, m - w) * (1.0 if side == "left" else -1.0)  # a right hand's cross turns over
        elif kind == "segment":
            back = np.einsum("tij,j->ti", rot[rig.name(rig.forearm[1], side)], A @ rig.back)  # rot: ours already
        else:
            return {}
        if side == "left":
            out["left_forearm"] = forearm_frame(el, wr, back)
        else:  # the right side's frame is the mirror image of a left one made from the mirrored points
            out["right_forearm"] = _M @ forearm_frame(el @ _M, wr @ _M, back @ _M) @ _M
    return out


def _end_site(text: str, joint: str, where: str) -> np.ndarray:
    m = re.search(rf"JOINT\s+{re.escape(joint)}\s*\{{[^{{}}]*End Site\s*\{{\s*OFFSET\s+(\S+)\s+(\S+)\s+(\S+)", text)
    if m is None:
        raise RecordingError(f"{where}: no End Site under {joint!r}")
    return np.array([float(v) for v in m.groups()])


def read_entry(entry: Entry, data: bytes, skeleton: bytes | None = None) -> Motion:
    """A library file's bytes (and, for an AMC take, its ASF skeleton's) -> checked ``Motion``."""
    rig = RIGS[entry.rig]
    where = entry.file
    A = Y_UP_FACING_Z_TO_OURS if entry.up == "y" else Z_UP_FACING_Y_TO_OURS
    if entry.rig == "hdm05_asf":
        if skeleton is None:
            raise RecordingError(f"{where}: its skeleton {entry.skeleton} was not read")
        asf = parse_asf(skeleton.decode("latin-1"), entry.skeleton)  # HDM05's comments are Latin-1
        rot: dict[str, np.ndarray] = {}
        pos = asf_amc_forward_kinematics(asf, parse_amc(data.decode("latin-1"), asf, where), rot)
        scale = INCH_M / asf["length_unit"]
    else:
        pos, rot, _ = bvh_forward_kinematics(where, data, positions_replace_offsets=rig.replace_offsets)
        scale = entry.units_m
        for name in [t for t in rig.joints.values() if t.endswith("/end")]:
            base = name.removesuffix("/end")
            pos[name] = pos[base] + np.einsum(
                "tij,j->ti", rot[base], _end_site(data.decode("utf-8", "replace"), base, where)
            )
    missing = [t for t in rig.joints.values() if t not in pos]
    if missing:
        raise RecordingError(f"{where}: no joint {missing[0]!r} for rig {entry.rig}")
    first = entry.skip
    pos = {k: v[first:] for k, v in pos.items()}
    rot = {k: v[first:] for k, v in rot.items()}
    joints = {ours: scale * pos[t] @ A.T for ours, t in rig.joints.items()}
    orient = _forearms(rig, {k: scale * v for k, v in pos.items()}, {k: A @ v @ A.T for k, v in rot.items()}, joints, A)
    if rig.arm_only:
        joints |= _arm_only_legs(joints)
    try:
        m = Motion(
            joints=joints, rate_hz=entry.fps, name=f"{entry.source}:{entry.path}", source=where, orientations=orient
        )
    except InputError as exc:
        raise RecordingError(str(exc)) from None
    if rig.forearm[0] == "positions":  # both sides, so a mirrored take (augmentation) keeps a left forearm
        flipped = mirror(m)
        m = m.replace(
            orientations={
                "left_forearm": forearm_frames(m, body_frame(m)[1]),
                "right_forearm": _M @ forearm_frames(flipped, body_frame(flipped)[1]) @ _M,
            }
        )
    check(m, entry)
    return m


def _arm_only_legs(j: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Hips on a line through the pelvis parallel to the shoulders' (horizontal), knees 0.45 m below: the
    required joints of a source without legs. Never a phone of its own; ``transplant_arm`` takes the body's."""
    y = (j["left_shoulder"] - j["right_shoulder"]) * [1.0, 1.0, 0.0]
    y = _unit(y) * 0.09
    down = np.array([0.0, 0.0, 0.45])
    return {
        "left_hip": j["pelvis"] + y,
        "right_hip": j["pelvis"] - y,
        "left_knee": j["pelvis"] + y - down,
        "right_knee": j["pelvis"] - y - down,
    }


# ------------------------------------------------------------------------------------------------ checks

#: 1.5-2.0 m, widened by the stature estimate's own uncertainty (about 0.1 m: where a rig's head joint sits)
HEIGHT_M = (1.4, 2.1)
#: 0.22-0.29 m is the shared README's range "in life"; joint-centre skeletons measured here run 0.218 (ReActIdle
#: 003) to 0.325 m (ReActIdle 011), and a wrong unit is a factor of 10 (or 2.54, or 1.28) away
UPPER_ARM_M = (0.20, 0.34)
MAX_WRIST_SPEED = 30.0  # m/s: a fast punch is ~10; one-frame marker glitches reach 25 (60_15); a T-pose left in 60+
HEAD_ABOVE_PELVIS_M = 0.25  # in at least a tenth of the frames (a take may lie down for most of it)


def stature(m: Motion, crown_m: float = 0.25) -> float:
    """Standing height from bone lengths (median over frames, so posture does not matter): shank + thigh +
    pelvis -> head joint + the rig's ``crown_m`` (the crown above the head joint, the ankle above the sole)."""
    j = m.joints

    def length(a, b):
        return float(np.median(np.linalg.norm(j[a] - j[b], axis=1)))

    return length("left_ankle", "left_knee") + length("left_knee", "left_hip") + length("pelvis", "head") + crown_m


def check(m: Motion, entry: Entry) -> None:
    """Body height, gravity, the left upper arm's length, the wrist's speed and left is left; one line each."""
    j = m.joints

    def fail(what: str, value: float, unit: str) -> None:
        raise RecordingError(f"{entry.file}: {what} {value:.3g} {unit} (rig {entry.rig}, units_m {entry.units_m:g})")

    upper = float(np.median(np.linalg.norm(j["left_elbow"] - j["left_shoulder"], axis=1)))
    if not UPPER_ARM_M[0] <= upper <= UPPER_ARM_M[1]:
        fail(f"left upper arm outside {UPPER_ARM_M[0]}-{UPPER_ARM_M[1]} m:", upper, "m")
    if not RIGS[entry.rig].arm_only:
        h = stature(m, RIGS[entry.rig].crown_m)
        if not HEIGHT_M[0] <= h <= HEIGHT_M[1]:
            fail(f"body height outside {HEIGHT_M[0]}-{HEIGHT_M[1]} m:", h, "m")
    up = float(np.quantile(j["head"][:, 2] - j["pelvis"][:, 2], 0.9))
    if up < HEAD_ABOVE_PELVIS_M:
        fail(f"head not above the pelvis (gravity; 90th percentile < {HEAD_ABOVE_PELVIS_M} m):", up, "m")
    speed = float(np.max(np.linalg.norm(np.diff(j["left_wrist"], axis=0), axis=1)) * m.rate_hz)
    if speed > MAX_WRIST_SPEED:
        fail(f"left wrist faster than {MAX_WRIST_SPEED:g} m/s:", speed, "m/s")
    side = left_side(m, legs=not RIGS[entry.rig].arm_only)
    if side < 0.0:
        fail("left is not left: the left shoulder (and hip) on the body's right by", -side, "m")


def left_side(m: Motion, legs: bool = True) -> float:
    """Median (m) over the frames of how far the left shoulder and hip are to the body's left of the right
    ones, the body's left found without the hip line (which a mirrored file mirrors too): ``trunk x foot``
    (pelvis -> neck, ankle -> toe: the feet point forward), or for a source without legs, along the elbows'
    flexion axis (``upper arm x forearm`` points to the body's right at either elbow) where they bend."""
    j = m.joints
    across = j["left_shoulder"] - j["right_shoulder"]
    if legs:
        trunk = _unit(j["neck"] - j["pelvis"])
        across = across + j["left_hip"] - j["right_hip"]
        left = [np.cross(trunk, _unit(j[f"{s}_toe"] - j[f"{s}_ankle"])) for s in _SIDES]
        return float(np.median(np.concatenate([np.sum(across * v, axis=1) for v in left])))
    out = []
    for s in _SIDES:
        axis = np.cross(_unit(j[f"{s}_elbow"] - j[f"{s}_shoulder"]), _unit(j[f"{s}_wrist"] - j[f"{s}_elbow"]))
        bent = np.linalg.norm(axis, axis=1) > 0.3
        out.append(-np.sum(across[bent] * _unit(axis[bent]), axis=1))
    both = np.concatenate(out)
    return float(np.median(both)) if len(both) else 0.0
