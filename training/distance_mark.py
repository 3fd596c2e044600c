"""Modality dropout with a mark: the pose network is told which training windows had their distance dropped.

Zeroing the distance alone (``TrainConfig.distance_dropout``) hands the pose network a distance of 0, which is a
distance an arm could have, not a mark that it is missing; at a half of the windows the network learnt to ignore
the distance (the sixth recipe run, the model card). Published modality dropout also gives the network a mask.
Here the mask is a 26th pose-network input that is 1 when the distance is there and 0 when it was dropped. At run
time the distance is always there, so that input is the constant 1 and its weight column is part of the first
LSTM layer's input bias: the trained model *is* the plain ``SmartPoser`` (25 features, the frame layout as it
is), and every runtime and artifact reads it unchanged. Only training needs the other case: a dropped window
runs the pose network with that column subtracted, ``bias_ih_l0 - shift`` (and the reverse direction's), which
``DistanceMark`` holds as its own parameters.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.func import functional_call

from smartposer.export.model import SmartPoser, project_bones
from smartposer.runtime_ref import layout

BIASES = ("bias_ih_l0", "bias_ih_l0_reverse")
"""The pose network's first-layer input biases (``nn.LSTM`` names): where a constant input's weights live."""
MARK_SHIFT = "distance_mark_shift"
"""The attribute of a trained model that holds its shift, for the next stage of a recipe (not in its state)."""


class DistanceMark(nn.Module):
    """A ``SmartPoser`` in training, with the learnt bias shift of the windows whose distance was dropped.

    ``forward(window, keep)`` is ``SmartPoser.forward`` for kept windows (``keep`` 1) exactly; a dropped window
    (``keep`` 0) reaches the pose network with the distance zeroed *and* ``shift`` taken off its first-layer
    input biases. ``shift`` starts at zero (the plain dropout) or at ``start`` (the previous stage's), so a
    recipe's stages carry it on.
    """

    def __init__(self, model: SmartPoser, start: tuple[torch.Tensor, torch.Tensor] | None = None) -> None:
        super().__init__()
        self.model = model
        sizes = [getattr(model.pose.lstm, name).shape for name in BIASES]
        first = start or tuple(torch.zeros(s) for s in sizes)
        self.shift = nn.ParameterList([nn.Parameter(t.detach().clone().to(torch.float32)) for t in first])

    def shifts(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The shift as plain tensors (what a next stage starts from)."""
        a, b = (p.detach().clone() for p in self.shift)
        return a, b

    def forward(self, window: torch.Tensor, keep: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        model = self.model
        if keep is None:
            return model(window)
        # the corrector on the whole batch, as SmartPoser.forward runs it (a split batch rounds differently)
        distance = model.corrector(window)  # (B, T, 1)
        given = distance * keep
        inputs = torch.cat([given, window[..., layout.DISTANCE.stop :]], dim=-1)
        kept = keep[:, 0, 0] > 0.5
        joints = torch.empty(*inputs.shape[:2], model.config.n_outputs, dtype=inputs.dtype, device=inputs.device)
        if bool(kept.any()):
            joints[kept] = model.pose(inputs[kept])
        if not bool(kept.all()):
            lstm = model.pose.lstm
            moved = {f"lstm.{name}": getattr(lstm, name) - shift for name, shift in zip(BIASES, self.shift)}
            joints[~kept] = functional_call(model.pose, moved, (inputs[~kept],))
        out = project_bones(joints) if model.config.project_bones else joints
        return out, distance[..., 0]
