"""Input checks shared by features, calibration and inference.

Each check raises ``InputError`` with the field name and, where given, the frame index, so a bad sample is
reported where it entered instead of surfacing as a wrong pose or a numpy traceback.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import layout
from .errors import InputError


def as_real(value: Any) -> float | None:
    """The one rule for a single number read from a file, the wire or a caller: a real number (``int`` or
    ``float``, Python's or numpy's; never a ``bool``, text, complex or container), finite, and within float64:
    an integer of 400 digits would overflow ``float()`` (OverflowError, a traceback), so it is refused here
    like NaN. Returns the value as a float, or None for anything else; the caller names the field and range."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        return None
    try:
        x = float(value)
    except (OverflowError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _where(field: str, index: int | None) -> str:
    return f"{field} at frame {index}" if index is not None else field


def as_float_array(
    value: Any,
    field: str,
    shape: tuple[int | None, ...],
    index: int | None = None,
    time_axis: bool = False,
    frame_offset: int | None = None,
) -> np.ndarray:
    """Return ``value`` as float64 after checking dtype, shape (None = any length) and finiteness.

    ``time_axis``: axis 0 counts frames (numbered from ``frame_offset`` in a stream), so a NaN is reported with its
    frame index.
    """
    arr = np.asarray(value)
    # by dtype kind, not np.issubdtype: the live path checks every sample, and issubdtype costs more than the
    # rest of this check. Floats and signed or unsigned integers only (bool, complex, object, strings refused).
    if arr.dtype.kind not in "fiu":
        raise InputError(f"{_where(field, index)}: expected real numbers, got dtype {arr.dtype}")
    if arr.ndim != len(shape) or any(want is not None and got != want for got, want in zip(arr.shape, shape)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise InputError(f"{_where(field, index)}: expected shape {want}, got {arr.shape}")
    arr = arr.astype(np.float64, copy=False)
    if not np.isfinite(arr).all():
        first = np.argwhere(~np.isfinite(arr))[0]
        if time_axis and arr.ndim >= 1:
            if frame_offset is not None:  # a stream: the frame index is the stream's
                raise InputError(f"{field} at frame {frame_offset + int(first[0])}: contains NaN or inf")
            raise InputError(f"{field}: contains NaN or inf (first at frame {int(first[0])})")
        raise InputError(f"{_where(field, index)}: contains NaN or inf")
    return arr


def rotation_defect(R: np.ndarray) -> np.ndarray:
    """Per-matrix max |R^T R - I| and |det R - 1|, for matrices stacked in the leading axes."""
    eye = np.eye(3)
    ortho = np.abs(np.swapaxes(R, -1, -2) @ R - eye).max(axis=(-1, -2))
    det = np.abs(np.linalg.det(R) - 1.0)
    return np.maximum(ortho, det)


def check_rotations(
    R: np.ndarray, field: str, index: int | None = None, tol: float = layout.ROTATION_TOLERANCE
) -> None:
    """Refuse matrices that are not rotations (R^T R = I and det R = +1 within ``tol``)."""
    defect = rotation_defect(R)
    bad = np.atleast_1d(defect > tol)
    if bad.any():
        i = int(np.argmax(bad))
        at = index if index is not None else (i if np.ndim(defect) else None)
        raise InputError(
            f"{_where(field, at)}: not a rotation matrix (orthonormality/determinant defect "
            f"{float(np.atleast_1d(defect)[i]):.3g} > {tol:g})"
        )


def check_arm_span(arm_span: Any, field: str = "arm_span") -> float:
    """An arm span in metres within ``layout.ARM_SPAN_RANGE_M``."""
    try:
        value = float(arm_span)
    except (TypeError, ValueError):
        raise InputError(f"{field}: expected a number of metres, got {arm_span!r}") from None
    lo, hi = layout.ARM_SPAN_RANGE_M
    if not np.isfinite(value) or not lo <= value <= hi:
        raise InputError(f"{field}: {value!r} m is outside the plausible range {lo}-{hi} m")
    return value


def check_feature_frames(
    frames: Any, field: str, first_index: int | None = None, window: int | None = None
) -> np.ndarray:
    """Check a (T, 25) block of feature frames (or (B, T, 25) when ``window`` is given as T with batch)."""
    arr = np.asarray(frames)
    if window is None:
        shape: tuple[int | None, ...] = (None, layout.N_FEATURES)
    else:
        shape = (None, window, layout.N_FEATURES) if arr.ndim == 3 else (window, layout.N_FEATURES)
    arr = as_float_array(arr, field, shape, time_axis=arr.ndim == 2, frame_offset=first_index)
    flat = arr.reshape(-1, layout.N_FEATURES)
    huge = np.abs(flat) > layout.MAX_FEATURE_ABS
    if huge.any():
        i, j = (int(v) for v in np.argwhere(huge)[0])
        frame = (first_index + i) if first_index is not None else i
        raise InputError(
            f"{field} at frame {frame}: feature {layout.FEATURE_NAMES[j]!r} = {flat[i, j]:.3g} is beyond the plausible "
            f"magnitude {layout.MAX_FEATURE_ABS:g}"
        )
    for name, block in layout.ROTATION_BLOCKS:
        R = flat[:, block].reshape(-1, 3, 3)
        defect = rotation_defect(R)
        bad = defect > layout.ROTATION_TOLERANCE
        if bad.any():
            i = int(np.argmax(bad))
            if arr.ndim == 3:
                where = f"{field}[{i // arr.shape[1]}] {name} at frame {i % arr.shape[1]}"
            elif first_index is not None:
                where = f"{field} at frame {first_index + i}: {name}"
            else:
                where = f"{field} {name} at frame {i}"
            raise InputError(
                f"{where}: not a rotation matrix (defect {float(defect[i]):.3g} > {layout.ROTATION_TOLERANCE:g})"
            )
    return arr


def json_depth(text: str) -> int:
    """Deepest bracket nesting of a JSON text, counted outside strings: checked before ``json.loads``, which
    recurses and would hit Python's recursion limit on hostile nesting (manifests, the live wire format)."""
    depth = deepest = 0
    in_str = esc = False
    for ch in text:
        if in_str:
            if esc:
                esc = False
            elif ch == "\\":
                esc = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    return deepest
