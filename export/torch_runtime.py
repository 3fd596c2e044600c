"""The checkpoint's torch model behind runtime_ref's offline API (``config``, ``predict_recording``).

Why: evaluation scores every frame of hours of recordings. runtime_ref's numpy LSTMs manage about 250
windows/s here; torch runs the full network batched at thousands, so ``smartposer evaluate`` takes seconds
instead of minutes. runtime_ref stays the reference: torch and runtime_ref agree to 1e-5 arm spans
(``tests/test_runtime_parity.py``), far below the 0.01 cm the accuracy tables print.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from smartposer.runtime_ref import layout
from smartposer.runtime_ref.enums import Backend
from smartposer.runtime_ref.runtime import BatchedRuntime

from .model import SmartPoser


class TorchRuntime(BatchedRuntime):
    """``PoseRuntime`` on a checkpoint's torch model: the full network, batched (see module docstring)."""

    backend = Backend.TORCH

    def __init__(self, model: SmartPoser, source_sha256: str = "") -> None:
        self.model = model.eval()
        self.config = model.config
        self.source_sha256 = source_sha256

    def _forward(self, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        with torch.no_grad():
            j, d = self.model(torch.as_tensor(np.ascontiguousarray(windows), dtype=torch.float32))
        return (
            j.numpy().reshape(windows.shape[0], windows.shape[1], layout.N_JOINTS, 3).astype(np.float64),
            d.numpy().astype(np.float64),
        )

    def _windows(self, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._forward(windows)

    def _at_output(self, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        joints, distance = self._forward(windows)
        idx = self.config.output_index
        return joints[:, idx], distance[:, idx]

    def predict_recording(self, frames: Any, chunk: int = 512) -> tuple[np.ndarray, np.ndarray]:
        """As ``BatchedRuntime.predict_recording``, 512 windows per forward pass by default."""
        return super().predict_recording(frames, chunk)
