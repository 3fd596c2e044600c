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
from smartposer.runtime_ref.windows import recording_windows

from .model import SmartPoser


class TorchRuntime:
    """``predict_recording`` as runtime_ref computes it (the window streaming sees at each frame, frame
    ``output_index`` kept), on torch, ``chunk`` windows per forward pass."""

    backend = "torch"

    def __init__(self, model: SmartPoser) -> None:
        self.model = model.eval()
        self.config = model.config

    def predict_recording(self, frames: Any, chunk: int = 512) -> tuple[np.ndarray, np.ndarray]:
        views = recording_windows(frames, self.config)
        idx = self.config.output_index
        joints, distance = [], []
        with torch.no_grad():
            for start in range(0, len(views), chunk):
                j, d = self.model(torch.as_tensor(np.ascontiguousarray(views[start : start + chunk]), dtype=torch.float32))
                joints.append(j[:, idx].numpy())
                distance.append(d[:, idx].numpy())
        return (np.concatenate(joints).reshape(-1, layout.N_JOINTS, 3).astype(np.float64),
                np.concatenate(distance).astype(np.float64))
