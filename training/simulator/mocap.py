"""Motion capture readers: DeepMimic clips (shipped with pybullet), BVH files, Acclaim ASF/AMC takes (the CMU
database's format) and ``.npz`` joint exports, each to ``motion.Motion`` (metres, z up, x forward, y left;
``docs/motion_format.md``).

Why these three: DeepMimic's clips are real human mocap that installs with one wheel (``pybullet``, the
``train`` extra) and needs no account; BVH is what most mocap archives (CMU, Mixamo, LAFAN) publish; a
plain ``.npz`` of named joint positions is the easiest thing to export from AMASS/SMPL with the team's
own body model. Nothing here is copied into the repository: clips are read from the installed package.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, RotationSpline

from smartposer.runtime_ref.errors import InputError, RecordingError
from smartposer.runtime_ref.files import read_npz, read_regular_bytes

from .kinematics import MAX_MOTION_SECONDS, MAX_RATE_HZ, MIN_RATE_HZ, REQUIRED_JOINTS, Motion

#: DeepMimic's Y-up frame (x forward, y up, z to the body's right) -> ours (x forward, y left, z up).
DEEPMIMIC_TO_OURS = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
#: The BVH / SMPL Y-up frame (y up, the body faces +z, +x is its left) -> ours.
Y_UP_FACING_Z_TO_OURS = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
#: A Z-up frame facing +y (+x to the body's right) -> ours.
Z_UP_FACING_Y_TO_OURS = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])

# ------------------------------------------------------------------------------------------- DeepMimic

#: Layout of a DeepMimic frame (pybullet_envs/deep_mimic/env/humanoid_pose_interpolator.py, Slerp):
#: [duration, root pos 3, root quat 4 (w,x,y,z), chest 4, neck 4, right hip 4, right knee 1,
#:  right ankle 4, right shoulder 4, right elbow 1, left hip 4, left knee 1, left ankle 4,
#:  left shoulder 4, left elbow 1] = 44 values. (joint index in humanoid.urdf, first value's offset)
DEEPMIMIC_JOINTS: tuple[tuple[int, int, int], ...] = (
    # (urdf joint index, offset in the frame, dofs)
    (1, 8, 4),
    (2, 12, 4),
    (3, 16, 4),
    (4, 20, 1),
    (5, 21, 4),
    (6, 25, 4),
    (7, 29, 1),
    (9, 30, 4),
    (10, 34, 1),
    (11, 35, 4),
    (12, 39, 4),
    (13, 43, 1),
)
DEEPMIMIC_FRAME_LEN = 44
#: Our joint name -> humanoid.urdf link index (-1: the base, the root/pelvis). Link frames sit at the joints.
DEEPMIMIC_LINKS = {
    "pelvis": -1,
    "chest": 1,
    "neck": 2,
    "right_hip": 3,
    "right_knee": 4,
    "right_ankle": 5,
    "right_shoulder": 6,
    "right_elbow": 7,
    "right_wrist": 8,
    "left_hip": 9,
    "left_knee": 10,
    "left_ankle": 11,
    "left_shoulder": 12,
    "left_elbow": 13,
    "left_wrist": 14,
}
DEEPMIMIC_SCALING = 0.25
"""pybullet's DeepMimic env loads ``humanoid/humanoid.urdf`` with ``globalScaling=0.25``; the clips' root
positions are in that scaled model's units."""
DEEPMIMIC_METRES_PER_UNIT = 1.0
"""The scaled model measures 1.62 units from sole to crown (``deepmimic_height``) and the env sets gravity
to 9.8 units/s^2: its units are metres (a 1.62 m person)."""
# our forearm frame (x elbow -> wrist, z back of the hand) in the elbow link's frame at rest (arm hanging,
# palm to the thigh); ours at rest: x down, y back, z left (the elbow's bend axis, ``trajectories``)
_FOREARM_AT_REST = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])
# the right forearm's, by the same anatomical rule (z out of the back of the right hand: to the right at rest):
# the mirror image M F M, M = diag(1, -1, 1), so that ``motion.mirror`` maps it onto the left forearm's frame
_RIGHT_FOREARM_AT_REST = np.diag([1.0, -1.0, 1.0]) @ _FOREARM_AT_REST @ np.diag([1.0, -1.0, 1.0])
#: links whose orientation a clip carries, both sides: a mirrored clip's left forearm and thigh are the right ones
_ORIENTED_LINKS = ("left_elbow", "left_hip", "right_elbow", "right_hip")


@contextlib.contextmanager
def _native_output_silenced() -> Iterator[None]:
    """File descriptors 1 and 2 to /dev/null for the block. Why: pybullet's C++ side prints its build time on
    import and some 60 lines of URDF importer warnings on every ``loadURDF`` of the DeepMimic humanoid, which
    buried ``smartposer train``'s and ``evaluate``'s own lines. pybullet reports real failures as Python
    exceptions, which pass through."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = (os.dup(1), os.dup(2))
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        with contextlib.suppress(Exception):
            ctypes.CDLL(None).fflush(None)  # C stdio buffers (a file, not a terminal) drain to /dev/null, not later
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


def _pybullet():
    try:
        with _native_output_silenced():
            import pybullet
            import pybullet_data
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise RecordingError("DeepMimic clips need pybullet: pip install 'smartposer-deploy[train]'") from exc
    return pybullet, pybullet_data


def deepmimic_clips() -> list[Path]:
    """The ``humanoid3d_*.txt`` clips of the installed ``pybullet_data``."""
    _, pybullet_data = _pybullet()
    return sorted((Path(pybullet_data.getDataPath()) / "data" / "motions").glob("humanoid3d_*.txt"))


def _load_humanoid(pb, client):
    _, pybullet_data = _pybullet()
    urdf = os.path.join(pybullet_data.getDataPath(), "humanoid", "humanoid.urdf")
    with _native_output_silenced():
        return pb.loadURDF(
            urdf, [0, 0, 0], globalScaling=DEEPMIMIC_SCALING, flags=pb.URDF_MAINTAIN_LINK_ORDER, physicsClientId=client
        )


def deepmimic_height() -> float:
    """Sole to crown of the scaled DeepMimic humanoid at rest (all links' bounding boxes), model units."""
    pb, _ = _pybullet()
    client = pb.connect(pb.DIRECT)
    try:
        h = _load_humanoid(pb, client)
        boxes = [
            pb.getAABB(h, j, physicsClientId=client) for j in range(-1, pb.getNumJoints(h, physicsClientId=client))
        ]
        return float(max(b[1][1] for b in boxes) - min(b[0][1] for b in boxes))
    finally:
        pb.disconnect(client)


def _quat_xyzw(frame: list[float], offset: int) -> list[float]:
    w, x, y, z = frame[offset : offset + 4]
    return [x, y, z, w]


def read_deepmimic(path: str | os.PathLike, rate_hz: float | None = None) -> Motion:
    """One DeepMimic clip -> ``Motion`` named after the clip (``humanoid3d_walk.txt`` -> ``walk``).

    Joint positions and link orientations come from pybullet's own forward kinematics (DIRECT mode: reset
    the base and each joint, read the link states), converted from the model's Y-up frame. Frames have
    their own durations (some clips mix two), so the key frames are splined onto a uniform clock at
    ``rate_hz`` (default: 1 / the most common frame duration). Orientations: ``left_forearm`` from the
    elbow link, ``left_thigh`` from the hip link, in the conventions of ``motion``; ``right_forearm`` and
    ``right_thigh`` likewise, so that a mirrored clip (``motion.mirror``) keeps real ones too (without them
    its forearm would be derived from positions, with no pronation, and its thigh with no twist)."""
    path = Path(path)
    where = str(path)
    try:
        data = json.loads(path.read_text())
        frames = [list(map(float, f)) for f in data["Frames"]]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise RecordingError(f"{where}: not a readable DeepMimic clip: {exc}") from None
    if len(frames) < 2 or any(len(f) != DEEPMIMIC_FRAME_LEN for f in frames):
        raise RecordingError(f"{where}: DeepMimic frames must be {DEEPMIMIC_FRAME_LEN} numbers each, at least 2 frames")
    durations = np.array([f[0] for f in frames[:-1]])
    if (durations <= 0).any():
        raise RecordingError(f"{where}: a DeepMimic frame has a non-positive duration")
    times = np.concatenate([[0.0], np.cumsum(durations)])
    pb, _ = _pybullet()
    client = pb.connect(pb.DIRECT)
    try:
        h = _load_humanoid(pb, client)
        pos = {k: np.empty((len(frames), 3)) for k in DEEPMIMIC_LINKS}
        rot = {k: np.empty((len(frames), 4)) for k in _ORIENTED_LINKS}
        for i, f in enumerate(frames):
            pb.resetBasePositionAndOrientation(h, f[1:4], _quat_xyzw(f, 4), physicsClientId=client)
            for joint, off, dofs in DEEPMIMIC_JOINTS:
                target = _quat_xyzw(f, off) if dofs == 4 else [f[off]]
                pb.resetJointStateMultiDof(h, joint, target, physicsClientId=client)
            for name, link in DEEPMIMIC_LINKS.items():
                if link < 0:
                    p, q = pb.getBasePositionAndOrientation(h, physicsClientId=client)
                else:
                    state = pb.getLinkState(h, link, computeForwardKinematics=True, physicsClientId=client)
                    p, q = state[4], state[5]
                pos[name][i] = p
                if name in rot:
                    rot[name][i] = q
    finally:
        pb.disconnect(client)
    M = DEEPMIMIC_TO_OURS
    joints = {k: DEEPMIMIC_METRES_PER_UNIT * v @ M.T for k, v in pos.items()}
    R = {k: M @ Rotation.from_quat(v).as_matrix() @ M.T for k, v in rot.items()}  # link -> world, in ours
    orient = {
        "left_forearm": R["left_elbow"] @ _FOREARM_AT_REST,
        "left_thigh": R["left_hip"],
        "right_forearm": R["right_elbow"] @ _RIGHT_FOREARM_AT_REST,
        "right_thigh": R["right_hip"],
    }
    step = float(np.median(durations)) if rate_hz is None else 1.0 / rate_hz
    t = np.arange(int(np.floor(times[-1] / step + 1e-9)) + 1) * step
    name = path.stem.removeprefix("humanoid3d_")
    return Motion(
        joints={k: CubicSpline(times, v, axis=0)(t) for k, v in joints.items()},
        rate_hz=1.0 / step,
        name=name,
        source=where,
        orientations={k: RotationSpline(times, Rotation.from_matrix(v))(t).as_matrix() for k, v in orient.items()},
    )


def deepmimic_motions() -> list[Motion]:
    """Every DeepMimic clip of the installed pybullet, one ``Motion`` each."""
    return [read_deepmimic(p) for p in deepmimic_clips()]


# ------------------------------------------------------------------------------------------------- BVH

#: Our joint name -> BVH joint name, CMU/Mixamo style (a ``mixamorig:`` prefix is stripped when matching).
BVH_JOINT_MAP: dict[str, str] = {
    "pelvis": "Hips",
    "left_hip": "LeftUpLeg",
    "right_hip": "RightUpLeg",
    "left_knee": "LeftLeg",
    "left_shoulder": "LeftArm",
    "right_shoulder": "RightArm",
    "left_elbow": "LeftForeArm",
    "left_wrist": "LeftHand",
    "neck": "Neck",
    "right_knee": "RightLeg",
    "right_elbow": "RightForeArm",
    "right_wrist": "RightHand",
}
_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}


def _euler_matrix(order: str, angles_deg: np.ndarray) -> np.ndarray:
    """(T, 3, 3) for BVH rotation channels in file order: intrinsic rotations (scipy upper-case), the
    standard BVH reading ``R = R_c1 R_c2 R_c3`` applied to the child's local coordinates."""
    return Rotation.from_euler(order.upper(), angles_deg, degrees=True).as_matrix()


#: the largest BVH file read (a CMU clip is a few MB; an hour of 100 joints at 120 Hz is ~1 GB, so cut it)
MAX_BVH_BYTES = 256 << 20
#: the deepest joint hierarchy read (a full-body rig with fingers is ~12 deep) and the most joints
MAX_BVH_DEPTH = 64
MAX_BVH_JOINTS = 1024


def read_bvh_text(path: str | os.PathLike, data: bytes | None = None) -> str:
    """A BVH file's text, bounded like the ``.npz`` reader: a regular file (no link, FIFO or device) of at
    most ``MAX_BVH_BYTES``, whose hierarchy is at most ``MAX_BVH_DEPTH`` deep and ``MAX_BVH_JOINTS`` joints
    (counted before parsing: the parser recurses), else a ``RecordingError`` naming the file. ``data``: the
    file's bytes already read (an archive member, ``motion_library``); ``path`` then only names it."""
    where = str(path)
    try:
        if data is None:
            data = read_regular_bytes(Path(path), RecordingError, "BVH file", MAX_BVH_BYTES)
        elif len(data) > MAX_BVH_BYTES:
            raise RecordingError(f"{where}: BVH file is {len(data):,} bytes, more than the {MAX_BVH_BYTES:,} read")
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RecordingError(
            f"{where}: not a readable BVH file: not UTF-8 text ({exc.reason} at byte {exc.start})"
        ) from None
    head, _, _ = text.partition("MOTION")
    depth = deepest = joints = 0
    for token in head.split():
        if token == "{":
            depth += 1
            deepest = max(deepest, depth)
            if deepest > MAX_BVH_DEPTH:
                raise RecordingError(f"{where}: BVH hierarchy deeper than {MAX_BVH_DEPTH} levels; refused")
        elif token == "}":
            depth -= 1
        elif token in ("ROOT", "JOINT"):
            joints += 1
            if joints > MAX_BVH_JOINTS:
                raise RecordingError(f"{where}: BVH hierarchy has more than {MAX_BVH_JOINTS} joints; refused")
    return text if text.endswith("\n") else text + "\n"  # the bvh package drops an unterminated last frame


def bvh_forward_kinematics(
    path: str | os.PathLike, data: bytes | None = None, positions_replace_offsets: bool = False
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], float]:
    """Global joint positions (T, 3) and rotations (T, 3, 3) of every joint of a BVH file, in the file's
    own axes and units, and its frame time. Parsing by the ``bvh`` package (it has no kinematics), forward
    kinematics here: ``R = R_parent R_local``, ``p = p_parent + R_parent offset`` (+ the root's position
    channels), rotation channels in their file order as intrinsic rotations. ``positions_replace_offsets``:
    a non-root joint's position channels are its whole local position (Blender's exporter writes the offset
    into them: ReActIdle), not added to its offset. ``data``: as ``read_bvh_text``."""
    try:
        from bvh import Bvh
    except ImportError as exc:  # pragma: no cover
        raise RecordingError("BVH files need the bvh package: pip install 'smartposer-deploy[train]'") from exc
    where = str(path)
    text = read_bvh_text(path, data)
    try:
        doc = Bvh(text)
        names = doc.get_joints_names()
        n, dt = doc.nframes, doc.frame_time
        table = np.array(doc.frames, dtype=float)
    except Exception as exc:  # noqa: BLE001 - a hostile file can break the third-party parser in any way
        raise RecordingError(f"{where}: not a readable BVH file: {type(exc).__name__}: {str(exc)[:200]}") from None
    if table.ndim != 2:
        raise RecordingError(f"{where}: BVH frames are not rows of numbers of one length")
    if n < 2 or table.shape[0] != n or not np.isfinite(table).all() or not dt > 0:
        raise RecordingError(f"{where}: BVH needs >= 2 frames of finite numbers and a positive Frame Time")
    if not 1 / MAX_RATE_HZ <= dt <= 1 / MIN_RATE_HZ:  # before the kinematics: every later step scales with 1/dt
        raise RecordingError(f"{where}: BVH Frame Time {dt!r} s is outside {1 / MAX_RATE_HZ:g}-{1 / MIN_RATE_HZ:g} s")
    try:
        pos, rot = _bvh_kinematics(doc, names, table, n, positions_replace_offsets)
    except (ValueError, IndexError, LookupError, AttributeError, TypeError) as exc:
        raise RecordingError(f"{where}: not a readable BVH file: {type(exc).__name__}: {str(exc)[:200]}") from None
    return pos, rot, float(dt)


def _bvh_kinematics(
    doc, names, table: np.ndarray, n: int, replace: bool = False
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Global positions and rotations of every joint (see ``bvh_forward_kinematics``)."""
    col = 0
    pos: dict[str, np.ndarray] = {}
    rot: dict[str, np.ndarray] = {}
    for name in names:  # depth-first file order: parents before children, channels in this order
        channels = doc.joint_channels(name)
        values = table[:, col : col + len(channels)]
        col += len(channels)
        offset = np.array(doc.joint_offset(name), dtype=float)
        local_p = np.broadcast_to(offset, (n, 3)).copy()
        order, angles = "", []
        if replace and doc.joint_parent(name) is not None and any(c.lower().endswith("position") for c in channels):
            local_p[:] = 0.0
        for c, v in zip(channels, values.T):
            axis = c[0].lower()
            if c.lower().endswith("position"):
                local_p[:, "xyz".index(axis)] += v
            else:
                order += axis
                angles.append(v)
        R_local = _euler_matrix(order, np.stack(angles, -1)) if order else np.broadcast_to(np.eye(3), (n, 3, 3))
        parent = doc.joint_parent(name)
        if parent is None:
            pos[name], rot[name] = local_p, np.array(R_local)
        else:
            pp, pr = pos[parent.name], rot[parent.name]
            pos[name] = pp + np.einsum("tij,tj->ti", pr, local_p)
            rot[name] = pr @ R_local
    return pos, rot


def read_bvh(
    path: str | os.PathLike, joint_map: dict[str, str] | None = None, units: str = "cm", up_axis: str = "y"
) -> Motion:
    """A BVH file -> ``Motion``.

    ``joint_map``: our name -> BVH joint name (default ``BVH_JOINT_MAP``; a ``prefix:`` such as Mixamo's
    ``mixamorig:`` is ignored on both sides). ``units``: of the file's offsets and root positions (m, cm,
    mm, in; CMU and Mixamo files are in cm). ``up_axis``: 'y' (most BVH: y up, the character faces +z, +x
    is its left) or 'z' (z up, faces +y). Orientations are not exported (rigs differ in their bones' local
    axes); ``trajectories`` derives the thigh and forearm frames from the positions."""
    where = str(path)
    if units not in _UNITS:
        raise RecordingError(f"{where}: units must be one of {', '.join(_UNITS)}, got {units!r}")
    A = _bvh_axes(up_axis, where)
    pos, _, dt = bvh_forward_kinematics(path)
    by_name = {k.split(":")[-1]: v for k, v in pos.items()}
    joint_map = BVH_JOINT_MAP if joint_map is None else joint_map
    joints = {}
    for ours, theirs in joint_map.items():
        key = theirs.split(":")[-1]
        if key in by_name:
            joints[ours] = _UNITS[units] * by_name[key] @ A.T
        elif ours in REQUIRED_JOINTS:
            raise RecordingError(f"{where}: BVH has no joint {theirs!r} (for {ours!r}); pass joint_map=")
    try:
        return Motion(joints=joints, rate_hz=1.0 / dt, name=Path(path).stem, source=where)
    except InputError as exc:
        raise RecordingError(str(exc)) from None


def _bvh_axes(up_axis: str, where: str) -> np.ndarray:
    if up_axis == "y":
        return Y_UP_FACING_Z_TO_OURS
    if up_axis == "z":
        return Z_UP_FACING_Y_TO_OURS
    raise RecordingError(f"{where}: up_axis must be 'y' or 'z', got {up_axis!r}")


# --------------------------------------------------------------------------------------------- ASF/AMC

#: Largest ASF (skeleton) and AMC (motion) text read: a CMU skeleton is ~8 KB; an AMC take ~1 MB a minute
MAX_ASF_BYTES = 1 << 20
MAX_AMC_BYTES = 256 << 20
MAX_ASF_BONES = 256
MAX_ASF_DEPTH = 64
MAX_AMC_FRAMES = 2_000_000
#: Our joint name -> (ASF bone, which end): the CMU skeleton's names. A bone's position is its distal end
#: (``read_asf_amc``), so the shoulder joint is the clavicle's end, the elbow the humerus's, the wrist the
#: radius's, the hip joint the hip bone's and the knee the femur's; the pelvis is the root.
ASF_JOINT_MAP: dict[str, str] = {
    "pelvis": "root",
    "left_hip": "lhipjoint",
    "right_hip": "rhipjoint",
    "left_knee": "lfemur",
    "right_knee": "rfemur",
    "left_shoulder": "lclavicle",
    "right_shoulder": "rclavicle",
    "left_elbow": "lhumerus",
    "left_wrist": "lradius",
    "right_elbow": "rhumerus",
    "right_wrist": "rradius",
    "neck": "lowerneck",
}
#: ASF length unit -> metres: ``:units length L`` means lengths and root positions are in inches times 1/L
#: (CMU's ``length 0.45``: a value of 1 is 1/0.45 inch), the Acclaim convention the CMU documentation states
INCH_M = 0.0254


def _read_text(path: Path, limit: int, what: str) -> str:
    """A regular file's text, at most ``limit`` bytes, as ASCII/UTF-8; ``RecordingError`` otherwise."""
    where = str(path)
    if not path.is_file():
        raise RecordingError(f"{where}: {what} not found or not a regular file")
    size = path.stat().st_size
    if size > limit:
        raise RecordingError(f"{where}: {what} is {size:,} bytes, more than the {limit:,} read")
    try:
        return path.read_bytes().decode("utf-8", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordingError(f"{where}: not a readable {what}: {exc}") from None


def _floats(tokens: list[str], where: str, n: int | None = None) -> list[float]:
    try:
        out = [float(x) for x in tokens]
    except ValueError:
        raise RecordingError(f"{where}: expected numbers, got {' '.join(tokens)[:60]!r}") from None
    if (n is not None and len(out) != n) or not all(np.isfinite(out)):
        raise RecordingError(f"{where}: expected {n} finite numbers, got {' '.join(tokens)[:60]!r}")
    return out


def parse_asf(text: str, where: str) -> dict:
    """An ASF skeleton -> {"length_unit", "angle_deg", "root_order", "root_axis", "bones": name -> dict(direction,
    length, axis (deg), axis_order, dof), "children": name -> [names]}. Sections in any order; unknown ones
    (``:documentation``, ``limits``) are skipped."""
    length_unit, deg = 1.0, True
    root_order, root_axis = ["tx", "ty", "tz", "rx", "ry", "rz"], "xyz"
    bones: dict[str, dict[str, Any]] = {}
    children: dict[str, list[str]] = {}
    section = ""
    bone: dict[str, Any] | None = None  # the bone between 'begin' and 'end'
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        at = f"{where}:{n}"
        tok = line.split()
        if tok[0].startswith(":"):
            section = tok[0][1:].lower()
            if section == "units" and len(tok) > 1:
                raise RecordingError(f"{at}: ':units' takes its values on the next lines")
            continue
        key = tok[0].lower()
        if section == "units":
            if key == "length":
                length_unit = _floats(tok[1:], at, 1)[0]
                if not length_unit > 0:
                    raise RecordingError(f"{at}: length unit must be positive")
            elif key == "angle":
                if len(tok) != 2 or tok[1].lower() not in ("deg", "rad"):
                    raise RecordingError(f"{at}: angle must be deg or rad")
                deg = tok[1].lower() == "deg"
        elif section == "root":
            if key == "order":
                root_order = [x.lower() for x in tok[1:]]
                if sorted(root_order) != sorted(["tx", "ty", "tz", "rx", "ry", "rz"]):
                    raise RecordingError(f"{at}: root order must name TX TY TZ RX RY RZ once each")
            elif key == "axis":
                if len(tok) != 2 or sorted(tok[1].lower()) != ["x", "y", "z"]:
                    raise RecordingError(f"{at}: root axis must be an order of XYZ")
                root_axis = tok[1].lower()
        elif section == "bonedata":
            if key == "begin":
                if bone is not None:
                    raise RecordingError(f"{at}: 'begin' inside a bone")
                bone = {"dof": [], "axis": [0.0, 0.0, 0.0], "axis_order": "xyz", "direction": None, "length": None}
            elif key == "end":
                if bone is None or "name" not in bone or bone["direction"] is None or bone["length"] is None:
                    raise RecordingError(f"{at}: a bone needs a name, a direction and a length before 'end'")
                if bone["name"] in bones or bone["name"] == "root" or len(bones) >= MAX_ASF_BONES:
                    raise RecordingError(
                        f"{at}: bone {bone['name']!r} repeated, named root, or over {MAX_ASF_BONES} bones"
                    )
                bones[bone.pop("name")] = bone
                bone = None
            elif bone is None:
                raise RecordingError(f"{at}: {tok[0]!r} outside a bone's begin/end")
            elif key == "name":
                if len(tok) != 2:
                    raise RecordingError(f"{at}: a bone name is one word")
                bone["name"] = tok[1]
            elif key == "direction":
                d = np.array(_floats(tok[1:], at, 3))
                bone["direction"] = d / np.linalg.norm(d) if np.linalg.norm(d) > 0 else d
            elif key == "length":
                bone["length"] = _floats(tok[1:], at, 1)[0]
                if bone["length"] < 0:
                    raise RecordingError(f"{at}: a negative bone length")
            elif key == "axis":
                if len(tok) != 5 or sorted(tok[4].lower()) != ["x", "y", "z"]:
                    raise RecordingError(f"{at}: axis needs three angles and an order of XYZ")
                bone["axis"], bone["axis_order"] = _floats(tok[1:4], at, 3), tok[4].lower()
            elif key == "dof":
                dof = [x.lower() for x in tok[1:]]
                known = ("rx", "ry", "rz", "tx", "ty", "tz", "l")
                if not dof or any(x not in known for x in dof) or len(set(dof)) != len(dof):
                    raise RecordingError(f"{at}: dof names must be distinct among rx ry rz tx ty tz l")
                bone["dof"] = dof
        elif section == "hierarchy":
            if key in ("begin", "end"):
                continue
            if tok[0] != "root" and tok[0] not in bones:
                raise RecordingError(f"{at}: hierarchy names an unknown bone {tok[0]!r}")
            for c in tok[1:]:
                if c not in bones:
                    raise RecordingError(f"{at}: hierarchy names an unknown bone {c!r}")
            children.setdefault(tok[0], []).extend(tok[1:])
    if bone is not None:
        raise RecordingError(f"{where}: the file ends inside a bone")
    if not bones or "root" not in children:
        raise RecordingError(f"{where}: an ASF skeleton needs :bonedata and a :hierarchy from root")
    return {
        "length_unit": length_unit,
        "angle_deg": deg,
        "root_order": root_order,
        "root_axis": root_axis,
        "bones": bones,
        "children": children,
    }


def parse_amc(text: str, skeleton: dict, where: str, max_frames: int = MAX_AMC_FRAMES) -> dict[str, np.ndarray]:
    """An AMC motion -> bone name -> (T, k) values in its dof order (root: six, in ``root_order``); at most
    ``max_frames`` frames, counted as they are read (a bomb is refused before it is held)."""
    dofs = {name: len(b["dof"]) for name, b in skeleton["bones"].items()} | {"root": 6}
    frames: list[dict[str, list[float]]] = []
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#") or line.startswith(":"):
            continue
        tok = line.split()
        at = f"{where}:{n}"
        if len(tok) == 1 and tok[0].isdigit():
            if len(frames) >= max_frames:
                raise RecordingError(f"{where}: more than {max_frames:,} frames")
            frames.append({})
            continue
        if not frames:
            raise RecordingError(f"{at}: bone values before the first frame number")
        if tok[0] not in dofs:
            raise RecordingError(f"{at}: bone {tok[0]!r} is not in the skeleton")
        frames[-1][tok[0]] = _floats(tok[1:], at, dofs[tok[0]])
    if len(frames) < 2:
        raise RecordingError(f"{where}: an AMC motion needs at least 2 frames")
    out = {}
    for name, k in dofs.items():
        if k == 0:
            continue
        rows = [f.get(name) for f in frames]
        if any(r is None for r in rows):
            if all(r is None for r in rows) and name != "root":
                continue  # a bone the take does not move
            raise RecordingError(f"{where}: bone {name!r} missing from frame {rows.index(None) + 1}")
        out[name] = np.array(rows, dtype=float)
    return out


def asf_amc_forward_kinematics(
    skeleton: dict, motion: dict[str, np.ndarray], rotations: dict[str, np.ndarray] | None = None
) -> dict[str, np.ndarray]:
    """Each bone's distal end (T, 3) in the file's axes and units (the root: its position), by the Acclaim rule:
    ``L = C M C^-1`` per bone (``C`` from its ``axis``, ``M`` from its dof angles, both as rotations about the
    fixed axes in their stated order), ``R = R_parent L``, ``end = parent end + length R direction``.
    ``rotations``: a dict to receive each bone's ``R`` (T, 3, 3), if given."""
    deg = skeleton["angle_deg"]
    root = motion["root"]
    T = len(root)
    order = skeleton["root_order"]
    trans = np.stack([root[:, order.index(a)] for a in ("tx", "ty", "tz")], -1)
    ang = np.stack([root[:, order.index("r" + a)] for a in skeleton["root_axis"]], -1)
    R_root = Rotation.from_euler(skeleton["root_axis"], ang, degrees=deg).as_matrix()
    pos = {"root": trans}
    rot = {"root": R_root}

    def visit(parent: str, depth: int) -> None:
        if depth > MAX_ASF_DEPTH:
            raise RecordingError(f"the skeleton's hierarchy is deeper than {MAX_ASF_DEPTH} (a cycle?)")
        for name in skeleton["children"].get(parent, []):
            if name in pos:
                raise RecordingError(f"bone {name!r} has two parents in the hierarchy")
            b = skeleton["bones"][name]
            C = Rotation.from_euler(b["axis_order"], b["axis"], degrees=True).as_matrix()  # ASF axis: always degrees
            values = motion.get(name)
            angles: dict[str, np.ndarray] = {a: np.zeros(T) for a in ("rx", "ry", "rz")}
            if values is not None:
                for k, dof in enumerate(b["dof"]):
                    if dof in angles:
                        angles[dof] = values[:, k]
            xyz = np.stack([angles["rx"], angles["ry"], angles["rz"]], -1)
            M = Rotation.from_euler("xyz", xyz, degrees=deg).as_matrix()
            R = rot[parent] @ (C @ M @ C.T)
            rot[name] = R
            pos[name] = pos[parent] + b["length"] * np.einsum("tij,j->ti", R, b["direction"])
            visit(name, depth + 1)

    visit("root", 0)
    if rotations is not None:
        rotations.update(rot)
    return pos


def read_asf_amc(
    asf_path: str | os.PathLike,
    amc_path: str | os.PathLike,
    rate_hz: float = 120.0,
    joint_map: dict[str, str] | None = None,
    up_axis: str = "y",
) -> Motion:
    """An Acclaim skeleton (``.asf``) and motion (``.amc``) -> ``Motion`` named after the motion file.

    Bounded like the other readers: regular files only, at most ``MAX_ASF_BYTES`` / ``MAX_AMC_BYTES``,
    ``MAX_ASF_BONES`` bones, a hierarchy at most ``MAX_ASF_DEPTH`` deep, ``MAX_AMC_FRAMES`` frames; every
    failure is a ``RecordingError`` naming the file (and the line). AMC has no frame rate: ``rate_hz`` (CMU's
    takes are 120 Hz). Units: lengths in inches times 1 / ``:units length`` (``INCH_M``); axes: 'y' up (CMU;
    the body's facing is free, ``Y_UP_FACING_Z_TO_OURS`` keeps the frame right-handed) or 'z'. Joints from
    ``ASF_JOINT_MAP``; orientations are derived from positions downstream, as for BVH."""
    asf_path, amc_path = Path(asf_path), Path(amc_path)
    if not (np.isfinite(rate_hz) and 1.0 <= rate_hz <= 10_000.0):
        raise RecordingError(f"{amc_path}: rate_hz must be from 1 to 10000, got {rate_hz!r}")
    A = _bvh_axes(up_axis, str(asf_path))
    skeleton = parse_asf(_read_text(asf_path, MAX_ASF_BYTES, "ASF skeleton"), str(asf_path))
    # frames bounded by the longest motion at this rate too (kinematics.MAX_MOTION_SECONDS), while parsing
    frames = min(MAX_AMC_FRAMES, int(rate_hz * MAX_MOTION_SECONDS) + 1)
    motion = parse_amc(_read_text(amc_path, MAX_AMC_BYTES, "AMC motion"), skeleton, str(amc_path), frames)
    try:
        pos = asf_amc_forward_kinematics(skeleton, motion)
    except RecordingError as exc:
        raise RecordingError(f"{asf_path}: {exc}") from None
    scale = INCH_M / skeleton["length_unit"]
    joints = {}
    for ours, bone in (ASF_JOINT_MAP if joint_map is None else joint_map).items():
        if bone in pos:
            joints[ours] = scale * pos[bone] @ A.T
        elif ours in REQUIRED_JOINTS:
            raise RecordingError(f"{asf_path}: no bone {bone!r} (for {ours!r}); pass joint_map=")
    try:
        return Motion(joints=joints, rate_hz=float(rate_hz), name=amc_path.stem, source=str(amc_path))
    except InputError as exc:
        raise RecordingError(str(exc)) from None


# ------------------------------------------------------------------------------------------------- npz

MAX_NPZ_BYTES = 1 << 30
"""Largest uncompressed size an ``.npz`` motion may declare (1 GiB: hours of 100 joints at 120 Hz)."""


def read_npz_motion(path: str | os.PathLike) -> Motion:
    """An ``.npz`` of named joint positions -> ``Motion``; strict (``docs/motion_format.md``).

    Keys: one (T, 3) float array per joint (names as in ``motion``), ``rate_hz`` (scalar), optional
    ``up_axis`` ('z' default: ours; or 'y': SMPL's y up, body facing +z, +x its left) and
    ``units`` ('m' default, 'cm', 'mm'). Checked before loading: a regular file, a zip whose directory
    declares no more than ``MAX_NPZ_BYTES``, ``.npy`` members only; then no pickles, finite numbers, one T,
    the required joints. Every failure is a ``RecordingError`` naming the file and the key."""
    path = Path(path)
    where = str(path)
    data = read_npz(path, RecordingError, "motion file", max_bytes=MAX_NPZ_BYTES)

    def text(key, default, allowed):
        if key not in data:
            return default
        v = data.pop(key)
        if v.shape != () or v.dtype.kind not in "US" or str(v) not in allowed:
            raise RecordingError(f"{where}: key {key!r} must be one of {', '.join(allowed)}, got {v!r}")
        return str(v)

    if "rate_hz" not in data:
        raise RecordingError(f"{where}: missing key 'rate_hz'")
    rate = data.pop("rate_hz")
    if rate.shape != () or rate.dtype.kind not in "fiu" or not np.isfinite(rate) or not float(rate) > 0:
        raise RecordingError(f"{where}: key 'rate_hz' must be a positive finite scalar, got {rate!r}")
    up = text("up_axis", "z", ("z", "y"))
    units = text("units", "m", ("m", "cm", "mm"))
    missing = [j for j in REQUIRED_JOINTS if j not in data]
    if missing:
        raise RecordingError(f"{where}: missing key {missing[0]!r} (required joints: {', '.join(REQUIRED_JOINTS)})")
    n = None
    joints = {}
    for key, a in data.items():
        if a.dtype.kind not in "fiu" or a.ndim != 2 or a.shape[1] != 3:
            raise RecordingError(f"{where}: key {key!r} has shape {a.shape} dtype {a.dtype}, expected (T, 3) numbers")
        if n is None:
            n = a.shape[0]
        if a.shape[0] != n:
            raise RecordingError(f"{where}: key {key!r} has {a.shape[0]} frames, other joints {n}")
        if not np.isfinite(a).all():
            raise RecordingError(f"{where}: key {key!r} has NaN/inf at frame {int(np.argwhere(~np.isfinite(a))[0][0])}")
        joints[key] = a.astype(np.float64) * _UNITS[units]
        if up == "y":
            joints[key] = joints[key] @ Y_UP_FACING_Z_TO_OURS.T
    try:
        return Motion(joints=joints, rate_hz=float(rate), name=path.stem, source=where)
    except InputError as exc:
        raise RecordingError(str(exc)) from None


def load_motions(path: str | os.PathLike, **bvh_options) -> list[Motion]:
    """A ``.bvh`` or ``.npz`` file, or every such file of a folder (sorted), as ``Motion`` objects."""
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in (".bvh", ".npz") and p.is_file())
        if not files:
            raise RecordingError(f"{path}: no .bvh or .npz motion files")
    elif path.exists() or path.is_symlink():
        files = [path]  # each reader refuses a link, a FIFO or a device
    else:
        raise RecordingError(f"{path}: not found")
    out = []
    for f in files:
        if f.suffix.lower() == ".bvh":
            out.append(read_bvh(f, **bvh_options))
        elif f.suffix.lower() == ".npz":
            out.append(read_npz_motion(f))
        else:
            raise RecordingError(f"{f}: unknown motion file type (want .bvh or .npz)")
    return out
