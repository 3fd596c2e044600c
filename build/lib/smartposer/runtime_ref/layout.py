"""The SmartPoser frame layout: the one home of every constant the model's input and output depend on.

Everything that builds a feature frame (Python features, the Swift ``FeatureEncoder``, the export's
metadata) reads these names; nothing else writes the numbers down. The exact formulas are in
``docs/frame_layout.md``, which the Swift side copies one to one.

Frames and units
----------------
* Global frame: the common frame that side-by-side calibration defines (see ``calibration``).
* ``R_phone``, ``R_watch``: calibrated device-to-global rotation matrices (3x3, orthonormal, det +1).
* ``a_phone``, ``a_watch``: calibrated user acceleration (gravity removed), in the global frame, m/s^2.
* ``d``: phone-watch UWB distance in metres; ``arm_span`` in metres.

Feature frame (25 values, float)
--------------------------------
====== ========================== ==============================================
index  name                       formula
====== ========================== ==============================================
0      distance                   d / arm_span
1-9    phone_rot[r][c]            R_phone, row-major
10-18  watch_rel_rot[r][c]        R_phone^T R_watch, row-major
19-21  phone_acc[x,y,z]           a_phone / 30
22-24  watch_rel_acc[x,y,z]       R_phone^T (a_watch - a_phone) / 30
====== ========================== ==============================================

Model output per frame: 9 values, shoulder, elbow, wrist XYZ (in that order) in the shoulder-origin
body frame, in arm-span units; multiply by the arm span for metres.
"""

from __future__ import annotations

#: Bumped whenever the meaning of any feature changes; artifacts carry it and loaders refuse others.
LAYOUT_VERSION: int = 1

WINDOW: int = 125
"""Frames per model window (5 s at 25 Hz)."""

RATE_HZ: float = 25.0
"""The system's frame rate: the IMU rate."""

OUTPUT_LAG: int = 5
"""Frames between the newest frame in the window and the frame whose pose is reported (200 ms)."""

OUTPUT_INDEX: int = WINDOW - 1 - OUTPUT_LAG
"""Window index of the reported frame: 119, the n-5th."""

ACC_SCALE: float = 1.0 / 30.0
"""Accelerations in m/s^2 are multiplied by this (TransPose, IMUPoser, MobilePoser all divide by 30)."""

ARM_SPAN_RANGE_M: tuple[float, float] = (1.0, 2.5)
#: Segment lengths as fractions of height, which arm span matches closely (Drillis & Contini 1966, as tabled in
#: D. A. Winter, "Biomechanics and Motor Control of Human Movement", Fig. 3.1): upper arm 0.186 H, forearm
#: 0.146 H (elbow to wrist). The model's bone projection uses them in arm-span units; a wearer's measured
#: lengths (``StreamingPoser(upper_arm_m=..., forearm_m=...)``) rescale the output exactly afterwards.
UPPER_ARM_PER_SPAN = 0.186
FOREARM_PER_SPAN = 0.146
#: keeps the projection finite for a zero-length segment; sqrt(|v|^2 + eps^2) changes a real segment's
#: length by under 2e-5 relative, and eps^2 = 1e-6 stays representable in fp16 (Core ML's mixed precision)
BONE_EPS = 1e-3
#: the arm span every mm / cm figure is reported at (outputs are in arm-span units)
REPORT_ARM_SPAN_M = 1.7
"""Arm spans outside this range (metres) are refused as absurd."""

ROTATION_TOLERANCE: float = 1e-3
"""Max |R^T R - I| entry (and |det R - 1|) for a matrix to count as a rotation."""

QUATERNION_NORM_TOLERANCE: float = 1e-2
"""Max | |q| - 1 | for a quaternion to count as a unit quaternion (then it is renormalised)."""

MAX_FEATURE_ABS: float = 100.0
"""Largest plausible |feature|: 100 arm spans of distance, 3000 m/s^2 (300 g) of acceleration. Anything
larger is a corrupt sample, refused before it can overflow the network into a non-finite pose."""

GRAVITY_M_S2: float = 9.80665
"""Core Motion reports user acceleration in g; this converts it to m/s^2."""

JOINTS: tuple[str, ...] = ("shoulder", "elbow", "wrist")
N_JOINTS: int = len(JOINTS)
N_OUTPUTS: int = 3 * N_JOINTS

DISTANCE = slice(0, 1)
PHONE_ROT = slice(1, 10)
WATCH_REL_ROT = slice(10, 19)
PHONE_ACC = slice(19, 22)
WATCH_REL_ACC = slice(22, 25)
N_FEATURES: int = 25

#: Rotation blocks of the frame, for validation.
ROTATION_BLOCKS: tuple[tuple[str, slice], ...] = (("phone_rot", PHONE_ROT), ("watch_rel_rot", WATCH_REL_ROT))


def _feature_names() -> tuple[str, ...]:
    names = ["distance"]
    for block in ("phone_rot", "watch_rel_rot"):
        names += [f"{block}_{r}{c}" for r in range(3) for c in range(3)]
    for block in ("phone_acc", "watch_rel_acc"):
        names += [f"{block}_{axis}" for axis in "xyz"]
    return tuple(names)


FEATURE_NAMES: tuple[str, ...] = _feature_names()
assert len(FEATURE_NAMES) == N_FEATURES

#: Reverse-DNS metadata keys that every artifact carries (Core ML user metadata, ONNX metadata_props,
#: the manifest). Readers check these instead of guessing.
METADATA_PREFIX = "com.smartposer."


def layout_metadata() -> dict[str, str]:
    """The layout facts as string metadata, the same in every artifact."""
    return {
        METADATA_PREFIX + "layout_version": str(LAYOUT_VERSION),
        METADATA_PREFIX + "window": str(WINDOW),
        METADATA_PREFIX + "rate_hz": f"{RATE_HZ:g}",
        METADATA_PREFIX + "output_lag": str(OUTPUT_LAG),
        METADATA_PREFIX + "output_index": str(OUTPUT_INDEX),
        METADATA_PREFIX + "n_features": str(N_FEATURES),
        METADATA_PREFIX + "feature_names": ",".join(FEATURE_NAMES),
        METADATA_PREFIX + "joints": ",".join(JOINTS),
        METADATA_PREFIX + "acc_scale": "1/30",
        METADATA_PREFIX + "units": "distance and joints in arm-span units; multiply by arm span (m) for metres",
        METADATA_PREFIX + "arm_span_note": "input distance is UWB metres / arm span; output joints are "
        "shoulder-origin body-frame XYZ / arm span",
    }
