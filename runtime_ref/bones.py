"""A wearer's bone lengths and the model's output in metres on them.

The model projects its joints onto the anthropometric bone lengths in arm-span units (``layout``'s
``UPPER_ARM_PER_SPAN`` and ``FOREARM_PER_SPAN``; ``runtime_ref.model.project_bones``). A wearer whose upper
arm and forearm were measured gets their own lengths by an exact rescale of each segment afterwards: the
directions stay the network's, the lengths become the wearer's. Nothing about the artifacts' inputs or
outputs changes, so every backend (ONNX, Core ML, Swift) decodes the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import layout
from .checks import check_arm_span
from .errors import InputError

BONE_RANGE_M = (0.1, 0.6)  # an adult's upper arm is ~0.28-0.36 m, forearm ~0.22-0.29 m


@dataclass(frozen=True)
class BoneLengths:
    """Upper arm (shoulder to elbow) and forearm (elbow to wrist) lengths, metres."""

    upper_arm_m: float
    forearm_m: float

    @classmethod
    def for_wearer(
        cls, arm_span: float, upper_arm_m: float | None = None, forearm_m: float | None = None
    ) -> BoneLengths:
        """The measured lengths where given, else the anthropometric proportions of the arm span."""
        span = check_arm_span(arm_span)
        return cls(
            _length(upper_arm_m, layout.UPPER_ARM_PER_SPAN * span, "upper_arm_m"),
            _length(forearm_m, layout.FOREARM_PER_SPAN * span, "forearm_m"),
        )


def _length(value: float | None, default: float, field: str) -> float:
    if value is None:
        return default
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not np.isfinite(value):
        raise InputError(f"{field}: expected a number of metres, got {value!r}")
    lo, hi = BONE_RANGE_M
    if not lo <= float(value) <= hi:
        raise InputError(f"{field}: {value!r} m is outside {lo}-{hi} m")
    return float(value)


def joints_in_metres(
    joints_span: np.ndarray, arm_span: float, bones: BoneLengths | None, projected: bool
) -> np.ndarray:
    """(..., 3, 3) model output in arm-span units -> metres, each segment at the wearer's length.

    For a model without the bone projection (``projected`` false) the output is only scaled by the span.
    """
    if not projected or bones is None:
        return joints_span * arm_span
    s = joints_span[..., 0, :] * arm_span
    upper = (joints_span[..., 1, :] - joints_span[..., 0, :]) * (bones.upper_arm_m / layout.UPPER_ARM_PER_SPAN)
    fore = (joints_span[..., 2, :] - joints_span[..., 1, :]) * (bones.forearm_m / layout.FOREARM_PER_SPAN)
    return np.stack([s, s + upper, s + upper + fore], axis=-2)
