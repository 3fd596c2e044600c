"""An onnxruntime backend behind runtime_ref's API: ``SmartPoserRuntime.from_export(DIR, backend="onnxruntime")``.

The same calls (``predict_window``, ``predict_windows``, ``predict_at_output``, ``predict_recording``) and the
same ``StreamingPoser`` on top, run by the export's ONNX models instead of numpy: the window model for whole
windows, the stateless streaming model (pruned: only frame 119 is computed) for ``predict_at_output``, fed
``window_in`` = the window shifted back by one frame and ``frame`` = its newest frame, so that the model's own
roll-in rebuilds exactly the window asked for. onnxruntime is optional (``pip install "smartposer-deploy[export]"``);
the numpy backend stays the reference, and this one is parity-tested against it on every path.

The files are opened only after ``manifest.verified_path`` (regular files inside the export, sizes and
hashes as recorded).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from . import layout
from .bundle import load_bundle
from .checks import check_feature_frames
from .config import ModelConfig
from .errors import DependencyError, InputError
from .manifest import Manifest, verified_path
from .windows import recording_windows

WINDOW_ONNX = "smartposer.onnx"
STREAMING_ONNX = "smartposer_streaming.onnx"


class OrtRuntime:
    """``SmartPoserRuntime``'s interface over an export folder's ONNX models (see module docstring)."""

    backend = "onnxruntime"

    def __init__(self, folder: str | os.PathLike, threads: int = 1) -> None:
        try:
            import onnxruntime as ort
        except ModuleNotFoundError:
            raise DependencyError('backend="onnxruntime" needs onnxruntime: pip install "smartposer-deploy[export]"') from None
        folder = Path(folder)
        manifest = Manifest.read(folder)
        self.config: ModelConfig = load_bundle(verified_path(folder, manifest.weights.file, manifest)).config
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        providers = ["CPUExecutionProvider"]  # the CoreML EP has no LSTM; the CPU EP runs the whole graph
        self._window = ort.InferenceSession(str(verified_path(folder, WINDOW_ONNX, manifest)), opts, providers=providers)
        self._stream = ort.InferenceSession(str(verified_path(folder, STREAMING_ONNX, manifest)), opts, providers=providers)
        self.source_sha256 = (manifest.fields.get("source_checkpoint") or {}).get("sha256", "")

    def _windows(self, windows: Any, check: bool) -> np.ndarray:
        arr = np.asarray(windows)
        if arr.ndim != 3:
            raise InputError(f"windows: expected shape (N, {self.config.window}, {layout.N_FEATURES}), got {arr.shape}")
        if check:
            check_feature_frames(arr, "windows", window=self.config.window)
        return np.ascontiguousarray(arr, dtype=np.float32)

    def predict_windows(self, windows: Any, check: bool = True) -> tuple[np.ndarray, np.ndarray]:
        w = self._windows(windows, check)
        joints, distance = self._window.run(None, {"window": w})
        return joints.reshape(w.shape[0], w.shape[1], layout.N_JOINTS, 3).astype(np.float64), distance.astype(np.float64)

    def predict_window(self, window: Any) -> tuple[np.ndarray, np.ndarray]:
        arr = np.asarray(window)
        if arr.ndim != 2:
            raise InputError(f"window: expected shape ({self.config.window}, {layout.N_FEATURES}), got {arr.shape}")
        j, d = self.predict_windows(arr[None])
        return j[0], d[0]

    def predict_at_output(self, windows: Any, check: bool = True) -> tuple[np.ndarray, np.ndarray]:
        w = self._windows(windows, check)
        window_in = np.concatenate([w[:, :1], w[:, :-1]], axis=1)
        joints, distance, _ = self._stream.run(None, {"frame": np.ascontiguousarray(w[:, -1]), "window_in": window_in})
        return joints.reshape(w.shape[0], layout.N_JOINTS, 3).astype(np.float64), distance.astype(np.float64)

    def predict_recording(self, frames: Any, chunk: int = 256) -> tuple[np.ndarray, np.ndarray]:
        views = recording_windows(frames, self.config)
        joints = np.empty((views.shape[0], layout.N_JOINTS, 3))
        distance = np.empty(views.shape[0])
        for start in range(0, views.shape[0], chunk):
            j, d = self.predict_at_output(views[start : start + chunk], check=False)
            joints[start : start + chunk], distance[start : start + chunk] = j, d
        return joints, distance
