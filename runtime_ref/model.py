"""SmartPoser inference in NumPy: the UWB corrector chained into the pose estimator.

Precision: ``dtype`` float64 (the default: the parity reference, ~1e-8 from torch fp32) or float32
(streaming apps: the same maths, ~1e-6 from torch, and faster because numpy's float32 matrix products on
these tiny shapes cost a third of float64's; README "Benchmarks").

Three entry points:

* ``predict_window``: one (125, 25) window -> joints (125, 3, 3) and corrected distance (125,).
* ``predict_windows``: the same, vectorised over a batch of windows (loop over time, never over windows).
* ``predict_at_output``: only what the reported frame (index 119) needs, for streaming and evaluation:
  the corrector in full (the pose network's first layer reads every frame's corrected distance), the
  pose network's first layer in full, and its last layer forward over 0..119 and backward over 119..124.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from . import layout
from .bundle import WeightsBundle, load_bundle
from .config import ModelConfig
from .enums import Backend
from .errors import InputError
from .lstm import DirectionWeights, PackedLayer, bilstm_layer, bilstm_layer_at, pack
from .runtime import BatchedRuntime, PoseRuntime, check_threads


def project_bones(joints: np.ndarray) -> np.ndarray:
    """(..., 3, 3) shoulder, elbow, wrist in arm-span units -> the same with the upper arm and forearm at the
    anthropometric lengths (``layout.UPPER_ARM_PER_SPAN``, ``FOREARM_PER_SPAN``), directions kept.

    The same maths as the torch model's ``project_bones`` (so as every exported artifact): the elbow moves
    along shoulder->elbow, then the wrist along the network's elbow->wrist direction from the new elbow.
    """
    s, e, w = joints[..., 0, :], joints[..., 1, :], joints[..., 2, :]
    eps2 = joints.dtype.type(layout.BONE_EPS**2)
    u, f = e - s, w - e
    e2 = s + layout.UPPER_ARM_PER_SPAN * u / np.sqrt((u * u).sum(-1, keepdims=True) + eps2)
    w2 = e2 + layout.FOREARM_PER_SPAN * f / np.sqrt((f * f).sum(-1, keepdims=True) + eps2)
    return np.stack([s, e2, w2], axis=-2)


class _Net:
    """One bidirectional LSTM stack plus its linear head, packed for stepping."""

    def __init__(self, arrays: dict[str, np.ndarray], prefix: str, layers: int, dtype: np.dtype) -> None:
        f64 = {k: np.asarray(v, dtype=np.float64) for k, v in arrays.items() if k.startswith(prefix + ".")}

        def direction(k: int, suffix: str) -> DirectionWeights:
            p = f"{prefix}.lstm."
            return DirectionWeights(
                w_ih=f64[f"{p}weight_ih_l{k}{suffix}"],
                w_hh=f64[f"{p}weight_hh_l{k}{suffix}"],
                b=f64[f"{p}bias_ih_l{k}{suffix}"] + f64[f"{p}bias_hh_l{k}{suffix}"],
            )

        self.layers: list[PackedLayer] = [
            pack([direction(k, ""), direction(k, "_reverse")], dtype) for k in range(layers)
        ]
        last = layers - 1
        self.last_forward = pack([direction(last, "")], dtype)
        self.last_backward = pack([direction(last, "_reverse")], dtype)
        self.head_w = f64[f"{prefix}.head.weight"].T.astype(dtype)
        self.head_b = f64[f"{prefix}.head.bias"].astype(dtype)

    def features(self, x: np.ndarray, upto: int | None = None) -> np.ndarray:
        for layer in self.layers[: upto if upto is not None else len(self.layers)]:
            x = bilstm_layer(x, layer)
        return x

    def run(self, x: np.ndarray) -> np.ndarray:
        return self.features(x) @ self.head_w + self.head_b

    def run_at(self, x: np.ndarray, index: int) -> np.ndarray:
        hidden = self.features(x, upto=len(self.layers) - 1)
        last = bilstm_layer_at(hidden, self.layers[-1], self.last_forward, self.last_backward, index)
        return last @ self.head_w + self.head_b


class SmartPoserRuntime(BatchedRuntime):
    """The reference runtime of one set of weights (see module docstring); a ``PoseRuntime``."""

    backend = Backend.NUMPY

    def __init__(self, bundle: WeightsBundle, dtype: str | np.dtype[Any] = "float64") -> None:
        try:
            self.dtype = np.dtype(dtype)
        except (TypeError, ValueError):
            raise InputError(f"dtype: expected float32 or float64, got {dtype!r}") from None
        if self.dtype not in (np.dtype(np.float32), np.dtype(np.float64)):
            raise InputError(f"dtype: expected float32 or float64, got {self.dtype}")
        self.config: ModelConfig = bundle.config
        self.source_sha256 = bundle.source_sha256
        cfg = bundle.config
        self._corrector = _Net(bundle.arrays, "corrector", cfg.corrector_layers, self.dtype)
        self._pose = _Net(bundle.arrays, "pose", cfg.pose_layers, self.dtype)

    @classmethod
    def from_bundle(
        cls, path: str | os.PathLike[str] | None = None, dtype: str | np.dtype[Any] = "float64"
    ) -> SmartPoserRuntime:
        """A runtime from a weights bundle; with no path, the shipped default model (package data)."""
        from .bundle import DEFAULT_BUNDLE

        return cls(load_bundle(DEFAULT_BUNDLE if path is None else path), dtype)

    @classmethod
    def from_export(
        cls,
        folder: str | os.PathLike[str],
        backend: Backend | str = Backend.NUMPY,
        dtype: str | np.dtype[Any] = "float64",
        threads: int = 1,
    ) -> PoseRuntime:
        """A runtime for an export folder (verified against its manifest): ``Backend.NUMPY`` (this class, the
        reference) runs its ``weights.npz``; ``Backend.ONNXRUNTIME`` its ONNX models behind the same API
        (``runtime_ref.ort_runtime``; onnxruntime optional), for ~10x faster streaming steps."""
        from .manifest import Manifest, verified_path

        try:
            chosen = Backend(backend)
        except ValueError:
            raise InputError(f"backend {backend!r}: choose numpy or onnxruntime") from None
        threads = check_threads(threads)  # for every backend: 0 or -1 is a mistake even where it is not used
        if chosen is Backend.NUMPY:
            manifest = Manifest.read(folder)
            return cls(load_bundle(verified_path(folder, manifest.weights.file, manifest)), dtype)
        if chosen is Backend.ONNXRUNTIME:
            from .ort_runtime import OrtRuntime

            return OrtRuntime(folder, threads=threads)
        raise InputError(f"backend {backend!r}: an export folder runs on numpy or onnxruntime (torch runs checkpoints)")

    def _joints(self, raw: np.ndarray) -> np.ndarray:
        return project_bones(raw) if self.config.project_bones else raw

    def _pose_input(self, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        windows = windows.astype(self.dtype, copy=False)
        distance = self._corrector.run(windows)[..., 0]  # (B, T)
        x = windows.copy()
        x[..., 0] = distance
        return x, distance

    def _windows(self, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x, distance = self._pose_input(windows)
        joints = self._joints(self._pose.run(x).reshape(windows.shape[0], windows.shape[1], layout.N_JOINTS, 3))
        return joints.astype(np.float64), distance.astype(np.float64)

    def _at_output(self, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x, distance = self._pose_input(windows)
        idx = self.config.output_index
        joints = self._joints(self._pose.run_at(x, idx).reshape(windows.shape[0], layout.N_JOINTS, 3))
        return joints.astype(np.float64), distance[:, idx].astype(np.float64)
