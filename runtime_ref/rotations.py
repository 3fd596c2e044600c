"""Quaternions as Core Motion reports them (``CMQuaternion``: x, y, z, w; scalar last), in NumPy.

runtime_ref must import with numpy alone, so the few operations the live path needs are here; the
simulator and the tests use scipy's ``Rotation`` (same convention, scalar last) as the independent check.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import layout
from .checks import as_float_array
from .errors import InputError


def check_quaternions(q: Any, field: str, index: int | None = None, time_axis: bool = False) -> np.ndarray:
    """(..., 4) x, y, z, w: finite, within ``QUATERNION_NORM_TOLERANCE`` of unit length; returned normalised."""
    arr = np.asarray(q)
    shape = (None, 4) if time_axis else (4,)
    arr = as_float_array(arr, field, shape, index=index, time_axis=time_axis)
    norm = np.sqrt(np.add.reduce(arr * arr, axis=-1))  # np.linalg.norm's own sum, without its overhead
    bad = np.abs(norm - 1.0) > layout.QUATERNION_NORM_TOLERANCE
    if np.any(bad):
        i = int(np.argmax(np.atleast_1d(bad)))
        at = f" at frame {i if time_axis else index}" if (time_axis or index is not None) else ""
        raise InputError(f"{field}{at}: not a unit quaternion (norm {float(np.atleast_1d(norm)[i]):.4g})")
    return arr / norm[..., None]


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (x, y, z, w) -> (..., 3, 3) rotation matrices (device -> reference frame)."""
    x, y, z, w = np.moveaxis(np.asarray(q, np.float64), -1, 0)
    out = np.empty(np.shape(x) + (3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def mean_rotation(R: np.ndarray) -> np.ndarray:
    """The chordal L2 mean of (N, 3, 3) rotations: the rotation nearest to their arithmetic mean (SVD
    projection; for tightly clustered samples it equals the quaternion-average that scipy's
    ``Rotation.mean`` computes)."""
    M = np.asarray(R, np.float64).mean(axis=0)
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt
