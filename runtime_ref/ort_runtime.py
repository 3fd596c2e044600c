"""An onnxruntime backend behind runtime_ref's API: ``SmartPoserRuntime.from_export(DIR, Backend.ONNXRUNTIME)``.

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

import numpy as np

from . import layout
from .bundle import load_bundle
from .config import ModelConfig
from .enums import Backend
from .errors import DependencyError
from .manifest import Manifest, verified_path
from .runtime import BatchedRuntime, check_threads

WINDOW_ONNX = "smartposer.onnx"
STREAMING_ONNX = "smartposer_streaming.onnx"


class OrtRuntime(BatchedRuntime):
    """``PoseRuntime`` over an export folder's ONNX models (see module docstring)."""

    backend = Backend.ONNXRUNTIME

    def __init__(self, folder: str | os.PathLike[str], threads: int = 1) -> None:
        threads = check_threads(threads)
        try:
            import onnxruntime as ort
        except ModuleNotFoundError:
            raise DependencyError(
                'backend="onnxruntime" needs onnxruntime: pip install "smartposer-deploy[export]"'
            ) from None
        folder = Path(folder)
        manifest = Manifest.read(folder)
        self.config: ModelConfig = load_bundle(verified_path(folder, manifest.weights.file, manifest)).config
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        providers = ["CPUExecutionProvider"]  # the CoreML EP has no LSTM; the CPU EP runs the whole graph
        self._window = ort.InferenceSession(
            str(verified_path(folder, WINDOW_ONNX, manifest)), opts, providers=providers
        )
        self._stream = ort.InferenceSession(
            str(verified_path(folder, STREAMING_ONNX, manifest)), opts, providers=providers
        )
        source = manifest.fields.get("source_checkpoint")
        self.source_sha256 = str(source.get("sha256", "")) if isinstance(source, dict) else ""

    def _windows(self, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = np.ascontiguousarray(windows, dtype=np.float32)
        joints, distance = self._window.run(None, {"window": w})
        return joints.reshape(w.shape[0], w.shape[1], layout.N_JOINTS, 3).astype(np.float64), distance.astype(
            np.float64
        )

    def _at_output(self, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = np.ascontiguousarray(windows, dtype=np.float32)
        window_in = np.concatenate([w[:, :1], w[:, :-1]], axis=1)
        joints, distance, _ = self._stream.run(None, {"frame": np.ascontiguousarray(w[:, -1]), "window_in": window_in})
        return joints.reshape(w.shape[0], layout.N_JOINTS, 3).astype(np.float64), distance.astype(np.float64)
