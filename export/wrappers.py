"""Export wrappers around a trained ``SmartPoser``: the window model, the pruned frame-119 graph and the
streaming forms (stateless: the window travels in and out; stateful: the window is a Core ML state).

The pruned graph computes only what the reported frame needs. The corrector runs in full (the pose
network's first layer reads every frame's corrected distance), and so does the pose network's first layer;
its last layer runs forward over frames 0..119 and backward over 124..119 as two one-directional LSTMs
with the original weights. That is exact: a bidirectional layer's output at frame t depends on frames
0..t (forward) and t..T-1 (backward) only.

Warm-up, the same as ``runtime_ref.StreamingPoser``: a window whose oldest frame has an all-zero phone
rotation block (impossible for a real frame, whose rotation rows have unit norm) is empty, and the first
frame pushed into it fills all 125 rows. So zeros start or reset a stream: a new Core ML state, or
``window_in = 0`` for the stateless forms.
"""

from __future__ import annotations

import torch
from torch import nn

from smartposer.runtime_ref import layout

from .model import SmartPoser, project_bones


def _one_direction(src: nn.LSTM, layer: int, reverse: bool) -> nn.LSTM:
    """A one-layer, one-direction LSTM holding ``src``'s weights of ``layer`` (and direction)."""
    suffix = f"_l{layer}" + ("_reverse" if reverse else "")
    n_in = getattr(src, "weight_ih" + suffix).shape[1]
    dst = nn.LSTM(n_in, src.hidden_size, num_layers=1, batch_first=True)
    with torch.no_grad():
        for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"):
            getattr(dst, name + "_l0").copy_(getattr(src, name + suffix))
    return dst


def _lower_layers(src: nn.LSTM, layers: int) -> nn.LSTM:
    """The first ``layers`` layers of a bidirectional stack as their own module."""
    dst = nn.LSTM(src.input_size, src.hidden_size, num_layers=layers, bidirectional=True, batch_first=True)
    dst.load_state_dict({k: v for k, v in src.state_dict().items() if int(k.split("_l")[1].split("_")[0]) < layers})
    return dst


class WindowModel(nn.Module):
    """The window model as exported: ``window`` in, ``(joints, distance)`` out (named for the converters)."""

    def __init__(self, model: SmartPoser) -> None:
        super().__init__()
        self.model = model

    def forward(self, window: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.model(window)


class PrunedSmartPoser(nn.Module):
    """window (B, 125, 25) -> joints (B, 9) and corrected distance (B,) of window index 119 only."""

    def __init__(self, model: SmartPoser) -> None:
        super().__init__()
        cfg = model.config
        self.index = cfg.output_index
        self.window = cfg.window
        self.corrector = model.corrector
        pose_lstm = model.pose.lstm
        last = cfg.pose_layers - 1
        self.pose_lower = _lower_layers(pose_lstm, last)
        self.pose_last_fwd = _one_direction(pose_lstm, last, reverse=False)
        self.pose_last_bwd = _one_direction(pose_lstm, last, reverse=True)
        self.pose_head = model.pose.head
        self.project = bool(cfg.project_bones)

    def forward(self, window: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        distance = self.corrector(window)  # (B, T, 1)
        pose_in = torch.cat([distance, window[..., layout.DISTANCE.stop :]], dim=-1)
        hidden = self.pose_lower(pose_in)[0]  # (B, T, 2H)
        i = self.index
        fwd = self.pose_last_fwd(hidden[:, : i + 1])[0][:, -1]  # forward state after frame i
        bwd_in = torch.flip(hidden[:, i:], dims=[1])  # frames T-1 .. i
        bwd = self.pose_last_bwd(bwd_in)[0][:, -1]
        joints = self.pose_head(torch.cat([fwd, bwd], dim=-1))
        return (project_bones(joints) if self.project else joints), distance[:, i, 0]


def roll_in(window: torch.Tensor, frame: torch.Tensor) -> torch.Tensor:
    """The next window: drop the oldest frame, append ``frame``; an empty (all-zero) window is filled with it."""
    shifted = torch.cat([window[:, 1:], frame[:, None]], dim=1)
    filled = frame[:, None].expand_as(window)
    rot = window[:, 0, layout.PHONE_ROT]
    empty = (rot * rot).sum(dim=-1) < 0.5  # a real rotation block has squared norm 3
    return torch.where(empty[:, None, None], filled, shifted)


class StatelessStreaming(nn.Module):
    """(frame (B, 25), window_in (B, 125, 25)) -> (joints (B, 9), distance (B,), window_out (B, 125, 25))."""

    def __init__(self, model: SmartPoser) -> None:
        super().__init__()
        self.pruned = PrunedSmartPoser(model)

    def forward(self, frame: torch.Tensor, window_in: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        window = roll_in(window_in, frame)
        joints, distance = self.pruned(window)
        return joints, distance, window


class StatefulStreaming(nn.Module):
    """frame (1, 25) -> (joints (1, 9), distance (1,)); the window is the registered buffer ``window``.

    The buffers are updated with in-place slice assignment, the form coremltools turns into a Core ML state
    write (``copy_`` into a state does not convert). Core ML states are fp16; with ``split`` the window is
    held as two of them, ``window`` (the fp16 rounding) and ``window_low`` (what the rounding lost), whose sum
    is the fp32 window to about 2^-22 relative.
    """

    def __init__(self, model: SmartPoser, split: bool = False) -> None:
        super().__init__()
        self.pruned = PrunedSmartPoser(model)
        self.split = split
        shape = (1, model.config.window, model.config.n_features)
        self.register_buffer("window", torch.zeros(shape))
        if split:
            self.register_buffer("window_low", torch.zeros(shape))

    def forward(self, frame: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        window: torch.Tensor = self.window  # type: ignore[assignment]  # a registered buffer
        if not self.split:
            new = roll_in(window, frame)
            window[:, :, :] = new
            return self.pruned(window)
        low: torch.Tensor = self.window_low  # type: ignore[assignment]
        new = roll_in(window + low, frame)
        high = new.to(torch.float16).to(torch.float32)
        window[:, :, :] = high
        low[:, :, :] = new - high
        return self.pruned(new)
