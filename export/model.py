"""The SmartPoser model in torch: a UWB corrector chained into a pose estimator (the paper's design).

Head choice (the paper does not state it): each network ends in one ``nn.Linear`` on the concatenated
forward/backward hidden state of the last LSTM layer, with no activation. With the paper's sizes this gives
3,921 (corrector) + 40,777 (pose) = 44,698 parameters, against the paper's reported 3k + 43.4k = 46.4k.
"""

from __future__ import annotations

import torch
from torch import nn

from smartposer.runtime_ref import layout
from smartposer.runtime_ref.config import ModelConfig


class BiLSTMRegressor(nn.Module):
    """A bidirectional LSTM stack with a per-frame linear head: (B, T, in) -> (B, T, out)."""

    def __init__(self, n_in: int, hidden: int, layers: int, n_out: int) -> None:
        super().__init__()
        self.lstm = nn.LSTM(n_in, hidden, num_layers=layers, bidirectional=True, batch_first=True)
        self.head = nn.Linear(2 * hidden, n_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.lstm(x)[0])


class UWBCorrector(BiLSTMRegressor):
    """Raw feature window -> corrected phone-watch distance per frame (arm-span units)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__(config.n_features, config.corrector_hidden, config.corrector_layers, 1)


class PoseEstimator(BiLSTMRegressor):
    """Feature window with corrected distance -> shoulder, elbow, wrist XYZ per frame (arm-span units)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__(config.n_features, config.pose_hidden, config.pose_layers, config.n_outputs)


def project_bones(joints: torch.Tensor) -> torch.Tensor:
    """(..., 9) shoulder, elbow, wrist XYZ in arm-span units -> the same on the anthropometric bone lengths.

    Part of the model, so torch, ONNX and Core ML all run it (runtime_ref.model.project_bones is its numpy
    twin): the elbow is moved along shoulder->elbow to ``UPPER_ARM_PER_SPAN`` from the shoulder, the wrist
    along the network's elbow->wrist direction to ``FOREARM_PER_SPAN`` from the new elbow. Trained through,
    the network is in effect a kinematic head: only its segment directions (and the shoulder) matter.
    """
    s, e, w = joints[..., 0:3], joints[..., 3:6], joints[..., 6:9]
    u, f = e - s, w - e
    eps2 = layout.BONE_EPS**2
    e2 = s + layout.UPPER_ARM_PER_SPAN * u / torch.sqrt((u * u).sum(-1, keepdim=True) + eps2)
    w2 = e2 + layout.FOREARM_PER_SPAN * f / torch.sqrt((f * f).sum(-1, keepdim=True) + eps2)
    return torch.cat([s, e2, w2], dim=-1)


class SmartPoser(nn.Module):
    """window (B, T, 25) -> (joints (B, T, 9), corrected distance (B, T)).

    The corrected distance replaces the raw one (feature 0) in the pose network's input.
    """

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        self.config = config or ModelConfig()
        self.corrector = UWBCorrector(self.config)
        self.pose = PoseEstimator(self.config)

    def forward(self, window: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        distance = self.corrector(window)  # (B, T, 1)
        return self.pose_from(window, distance), distance[..., 0]

    def pose_from(self, window: torch.Tensor, distance: torch.Tensor) -> torch.Tensor:
        """The joints the pose network gives for ``window`` with ``distance`` (B, T, 1) in its distance's place
        (``forward`` passes the corrected one; ``tools/distance_oracle.py`` the true or the raw one)."""
        joints = self.pose(torch.cat([distance, window[..., layout.DISTANCE.stop :]], dim=-1))
        return project_bones(joints) if self.config.project_bones else joints


def parameter_counts(model: SmartPoser) -> dict[str, int]:
    """Trainable parameters per network and in total."""
    corrector = sum(p.numel() for p in model.corrector.parameters())
    pose = sum(p.numel() for p in model.pose.parameters())
    return {"corrector": corrector, "pose": pose, "total": corrector + pose}


def seeded_model(seed: int = 0, config: ModelConfig | None = None) -> SmartPoser:
    """A model with torch's default initialisation under a fixed seed (untrained)."""
    gen_state = torch.random.get_rng_state()
    try:
        torch.manual_seed(seed)
        return SmartPoser(config).eval()
    finally:
        torch.random.set_rng_state(gen_state)
