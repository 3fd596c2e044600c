"""``load_runtime``: a ``PoseRuntime`` for an export folder, by backend."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from .enums import Backend
from .model import SmartPoserRuntime
from .runtime import PoseRuntime


def load_runtime(
    folder: str | os.PathLike[str],
    backend: Backend | str = Backend.NUMPY,
    dtype: str | np.dtype[Any] = "float64",
    threads: int = 1,
) -> PoseRuntime:
    """A runtime for an export folder, verified against its manifest: ``Backend.NUMPY`` (the reference) runs
    its ``weights.npz``; ``Backend.ONNXRUNTIME`` its ONNX models (onnxruntime optional), for ~10x faster
    streaming steps. The same as ``SmartPoserRuntime.from_export``."""
    return SmartPoserRuntime.from_export(folder, backend, dtype, threads)
