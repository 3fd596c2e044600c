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
from .checks import check_feature_frames
from .config import ModelConfig
from .errors import InputError
from .lstm import DirectionWeights, PackedLayer, bilstm_layer, bilstm_layer_at, pack
from .windows import recording_windows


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

        self.layers: list[PackedLayer] = [pack([direction(k, ""), direction(k, "_reverse")], dtype) for k in range(layers)]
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


class SmartPoserRuntime:
    """The reference runtime of one set of weights (see module docstring)."""

    def __init__(self, bundle: WeightsBundle, dtype: str | np.dtype = "float64") -> None:
        self.dtype = np.dtype(dtype)
        if self.dtype not in (np.dtype(np.float32), np.dtype(np.float64)):
            raise InputError(f"dtype: expected float32 or float64, got {self.dtype}")
        self.config: ModelConfig = bundle.config
        self.source_sha256 = bundle.source_sha256
        cfg = bundle.config
        self._corrector = _Net(bundle.arrays, "corrector", cfg.corrector_layers, self.dtype)
        self._pose = _Net(bundle.arrays, "pose", cfg.pose_layers, self.dtype)

    @classmethod
    def from_bundle(cls, path: str | os.PathLike | None = None, dtype: str | np.dtype = "float64") -> SmartPoserRuntime:
        """A runtime from a weights bundle; with no path, the shipped default model (package data)."""
        from .bundle import DEFAULT_BUNDLE

        return cls(load_bundle(DEFAULT_BUNDLE if path is None else path), dtype)

    @classmethod
    def from_export(cls, folder: str | os.PathLike, backend: str = "numpy", dtype: str | np.dtype = "float64", threads: int = 1):
        """A runtime for an export folder (verified against its manifest): ``backend="numpy"`` (the reference)
        runs its ``weights.npz``; ``backend="onnxruntime"`` its ONNX models behind the same API
        (``runtime_ref.ort_backend``; onnxruntime optional), for ~10x faster streaming steps."""
        from .manifest import Manifest, verified_path

        if backend == "numpy":
            manifest = Manifest.read(folder)
            return cls(load_bundle(verified_path(folder, manifest.weights.file, manifest)), dtype)
        if backend == "onnxruntime":
            from .ort_backend import OrtRuntime

            return OrtRuntime(folder, threads=threads)
        raise InputError(f"backend {backend!r}: choose numpy or onnxruntime")

    # -- shared front half ---------------------------------------------------------------------------
    def _joints(self, raw: np.ndarray) -> np.ndarray:
        return project_bones(raw) if self.config.project_bones else raw

    def _pose_input(self, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        windows = windows.astype(self.dtype, copy=False)
        distance = self._corrector.run(windows)[..., 0]  # (B, T)
        x = windows.copy()
        x[..., 0] = distance
        return x, distance

    def _check(self, windows: Any, field: str, batched: bool) -> np.ndarray:
        arr = np.asarray(windows)
        if batched and arr.ndim != 3:
            raise InputError(f"{field}: expected shape (N, {self.config.window}, {layout.N_FEATURES}), got {arr.shape}")
        return check_feature_frames(arr, field, window=self.config.window)

    # -- public API ----------------------------------------------------------------------------------
    def predict_windows(self, windows: Any, check: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(N, 125, 25) -> joints (N, 125, 3, 3) in arm-span units, corrected distance (N, 125)."""
        w = self._check(windows, "windows", batched=True) if check else np.asarray(windows, dtype=np.float64)
        x, distance = self._pose_input(w)
        joints = self._joints(self._pose.run(x).reshape(w.shape[0], w.shape[1], layout.N_JOINTS, 3))
        return joints.astype(np.float64), distance.astype(np.float64)

    def predict_window(self, window: Any) -> tuple[np.ndarray, np.ndarray]:
        """(125, 25) -> joints (125, 3, 3) in arm-span units, corrected distance (125,)."""
        arr = np.asarray(window)
        if arr.ndim != 2:
            raise InputError(f"window: expected shape ({self.config.window}, {layout.N_FEATURES}), got {arr.shape}")
        joints, distance = self.predict_windows(self._check(arr, "window", batched=False)[None], check=False)
        return joints[0], distance[0]

    def predict_at_output(self, windows: Any, check: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(N, 125, 25) -> joints (N, 3, 3) and corrected distance (N,) of frame ``output_index`` only."""
        w = self._check(windows, "windows", batched=True) if check else np.asarray(windows, dtype=np.float64)
        x, distance = self._pose_input(w)
        idx = self.config.output_index
        joints = self._joints(self._pose.run_at(x, idx).reshape(w.shape[0], layout.N_JOINTS, 3))
        return joints.astype(np.float64), distance[:, idx].astype(np.float64)

    def predict_recording(self, frames: Any, chunk: int = 256) -> tuple[np.ndarray, np.ndarray]:
        """Every overlapping window of a recording, as streaming sees it (the paper's test protocol).

        ``frames`` (T, 25) -> joints (T - lag, 3, 3) and distance (T - lag,): row k is frame k, predicted
        when frame k + lag arrived, with the window padded at the start by repeating frame 0 exactly as
        ``StreamingPoser`` does. Windows are built as strided views and processed ``chunk`` at a time.
        """
        views = recording_windows(frames, self.config)
        joints = np.empty((views.shape[0], layout.N_JOINTS, 3))
        distance = np.empty(views.shape[0])
        for start in range(0, views.shape[0], chunk):
            j, d = self.predict_at_output(views[start : start + chunk], check=False)
            joints[start : start + chunk] = j
            distance[start : start + chunk] = d
        return joints, distance
