"""Random but valid inputs (true rotation blocks, plausible magnitudes) for parity checks and benchmarks.

Random feature windows exercise every weight; they are not motion. Simulated motion lives in ``training``.
"""

from __future__ import annotations

import numpy as np

from . import layout


def random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    """n uniformly random rotation matrices (QR of Gaussian matrices, sign-fixed, det +1)."""
    q, r = np.linalg.qr(rng.standard_normal((n, 3, 3)))
    q = q * np.sign(np.diagonal(r, axis1=-2, axis2=-1))[:, None, :]
    q[np.linalg.det(q) < 0, :, 0] *= -1
    return q


def random_frames(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 25) feature frames: distance 0.1-0.9 arm spans, rotations, accelerations up to ~2 g (scaled)."""
    out = np.empty((n, layout.N_FEATURES))
    out[:, layout.DISTANCE] = rng.uniform(0.1, 0.9, (n, 1))
    out[:, layout.PHONE_ROT] = random_rotations(rng, n).reshape(n, 9)
    out[:, layout.WATCH_REL_ROT] = random_rotations(rng, n).reshape(n, 9)
    out[:, layout.PHONE_ACC] = rng.normal(0.0, 5.0, (n, 3)) * layout.ACC_SCALE
    out[:, layout.WATCH_REL_ACC] = rng.normal(0.0, 8.0, (n, 3)) * layout.ACC_SCALE
    return out


def random_windows(rng: np.random.Generator, n: int, window: int = layout.WINDOW) -> np.ndarray:
    """(n, window, 25) windows of independent random frames."""
    return random_frames(rng, n * window).reshape(n, window, layout.N_FEATURES)
