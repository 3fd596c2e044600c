"""One interface for every way of running a SmartPoser model: the ``PoseRuntime`` protocol.

runtime_ref's numpy LSTMs (``SmartPoserRuntime``), onnxruntime on an export's ONNX models (``OrtRuntime``)
and torch on a checkpoint (``smartposer.export.torch_runtime.TorchRuntime``) all answer the same four calls,
so ``StreamingPoser``, ``SmartPoserSession`` and evaluation take any of them. ``BatchedRuntime`` is the one
shared front half: argument checks, the single-window form and the chunked pass over a recording; a
backend implements only the two batched computations.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Protocol, runtime_checkable

import numpy as np

from . import layout
from .checks import check_feature_frames
from .config import ModelConfig
from .enums import Backend
from .errors import InputError
from .windows import recording_windows

#: the most windows one chunk of ``predict_recording`` may hold (a 4096-window float64 chunk is ~100 MB)
MAX_CHUNK = 4096


@runtime_checkable
class PoseRuntime(Protocol):
    """What every runtime offers. Joints are in arm-span units (shoulder, elbow, wrist XYZ per frame)."""

    config: ModelConfig
    backend: Backend
    source_sha256: str

    def predict_windows(self, windows: Any, check: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(N, 125, 25) -> joints (N, 125, 3, 3), corrected distance (N, 125)."""
        ...

    def predict_window(self, window: Any) -> tuple[np.ndarray, np.ndarray]:
        """(125, 25) -> joints (125, 3, 3), corrected distance (125,)."""
        ...

    def predict_at_output(self, windows: Any, check: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(N, 125, 25) -> joints (N, 3, 3), distance (N,) of frame ``config.output_index`` only."""
        ...

    def predict_recording(self, frames: Any, chunk: int = 256) -> tuple[np.ndarray, np.ndarray]:
        """Every overlapping window of a recording as streaming sees it: (T, 25) -> (T - lag, 3, 3), (T - lag,)."""
        ...


def check_chunk(chunk: Any) -> int:
    """``chunk`` as a positive int no larger than ``MAX_CHUNK`` (a bool, float or string is refused)."""
    if isinstance(chunk, bool) or not isinstance(chunk, int | np.integer) or not 1 <= int(chunk) <= MAX_CHUNK:
        raise InputError(f"chunk: expected an integer in 1..{MAX_CHUNK}, got {chunk!r}")
    return int(chunk)


#: the most intra-op threads a runtime may ask for (each onnxruntime thread holds its own buffers)
MAX_THREADS = 64


def check_threads(threads: Any) -> int:
    """``threads`` as an int in 1..``MAX_THREADS`` (0, -1, 10**6, a bool or a float are refused)."""
    if isinstance(threads, bool) or not isinstance(threads, int | np.integer) or not 1 <= int(threads) <= MAX_THREADS:
        raise InputError(f"threads: expected an integer in 1..{MAX_THREADS}, got {threads!r}")
    return int(threads)


class BatchedRuntime(ABC):
    """The shared half of every runtime; subclasses implement ``_windows`` and ``_at_output`` on checked input."""

    config: ModelConfig
    backend: Backend
    source_sha256: str = ""

    @abstractmethod
    def _windows(self, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Checked (N, W, 25) -> joints (N, W, 3, 3) float64, distance (N, W) float64."""

    @abstractmethod
    def _at_output(self, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Checked (N, W, 25) -> joints (N, 3, 3) float64, distance (N,) float64 of frame ``output_index``."""

    def _batch(self, windows: Any, check: bool) -> np.ndarray:
        arr = np.asarray(windows)
        if arr.ndim != 3:
            raise InputError(f"windows: expected shape (N, {self.config.window}, {layout.N_FEATURES}), got {arr.shape}")
        return check_feature_frames(arr, "windows", window=self.config.window) if check else arr

    def predict_windows(self, windows: Any, check: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(N, 125, 25) -> joints (N, 125, 3, 3) in arm-span units, corrected distance (N, 125)."""
        return self._windows(self._batch(windows, check))

    def predict_window(self, window: Any) -> tuple[np.ndarray, np.ndarray]:
        """(125, 25) -> joints (125, 3, 3) in arm-span units, corrected distance (125,)."""
        arr = np.asarray(window)
        if arr.ndim != 2:
            raise InputError(f"window: expected shape ({self.config.window}, {layout.N_FEATURES}), got {arr.shape}")
        joints, distance = self._windows(check_feature_frames(arr, "window", window=self.config.window)[None])
        return joints[0], distance[0]

    def predict_at_output(self, windows: Any, check: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(N, 125, 25) -> joints (N, 3, 3) and corrected distance (N,) of frame ``output_index`` only."""
        return self._at_output(self._batch(windows, check))

    def predict_recording(self, frames: Any, chunk: int = 256) -> tuple[np.ndarray, np.ndarray]:
        """Every overlapping window of a recording, as streaming sees it (the paper's test protocol).

        ``frames`` (T, 25) -> joints (T - lag, 3, 3) and distance (T - lag,): row k is frame k, predicted
        when frame k + lag arrived, with the window padded at the start by repeating frame 0 exactly as
        ``StreamingPoser`` does. Windows are strided views, processed ``chunk`` at a time.
        """
        step = check_chunk(chunk)
        views = recording_windows(frames, self.config)
        joints = np.empty((views.shape[0], layout.N_JOINTS, 3))
        distance = np.empty(views.shape[0])
        for start in range(0, views.shape[0], step):
            j, d = self._at_output(views[start : start + step])
            joints[start : start + step], distance[start : start + step] = j, d
        return joints, distance
