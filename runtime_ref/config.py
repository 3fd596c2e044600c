"""The model's size: one config object that torch, the weights bundle and every runtime read."""

from __future__ import annotations

import dataclasses
import json
from typing import Any

from . import layout
from .errors import SmartPoserError

#: Documented ranges of every field, checked before anything is allocated: a small file claiming a
#: 4000-unit LSTM is refused here, not after gigabytes (hidden 256 is ~8x the paper's pose network).
BOUNDS: dict[str, tuple[int, int]] = {
    "n_features": (1, 64),
    "corrector_hidden": (1, 256),
    "corrector_layers": (1, 4),
    "pose_hidden": (1, 256),
    "pose_layers": (2, 4),
    "n_outputs": (1, 64),
    "window": (2, 1000),
    "output_index": (0, 999),
    "layout_version": (1, 1000),
    "project_bones": (0, 1),
}


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """Sizes of the two bidirectional LSTMs (the paper's: corrector 2x8, pose 2x32)."""

    n_features: int = layout.N_FEATURES
    corrector_hidden: int = 8
    corrector_layers: int = 2
    pose_hidden: int = 32
    pose_layers: int = 2
    n_outputs: int = layout.N_OUTPUTS
    window: int = layout.WINDOW
    output_index: int = layout.OUTPUT_INDEX
    layout_version: int = layout.LAYOUT_VERSION
    #: 1: the pose network's joints are projected onto the wearer's bone lengths (``layout.UPPER_ARM_PER_SPAN``,
    #: ``FOREARM_PER_SPAN``) inside the model, so every backend outputs a valid arm; 0: raw joints (the
    #: behaviour of checkpoints before bone projection, for comparison only). A config without the field
    #: (every older checkpoint and bundle) gets 1: the projection adds no weights.
    project_bones: int = 1

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            lo, hi = BOUNDS[field.name]
            if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
                raise SmartPoserError(
                    f"model config field {field.name!r} must be an integer in {lo}..{hi}, got {value!r}"
                )
        if self.n_features != layout.N_FEATURES or self.n_outputs != layout.N_OUTPUTS:
            raise SmartPoserError(
                f"model config: n_features {self.n_features} / n_outputs {self.n_outputs} must be "
                f"{layout.N_FEATURES} / {layout.N_OUTPUTS} (the frame layout)"
            )
        if self.pose_layers < 2:
            raise SmartPoserError("model config field 'pose_layers' must be >= 2 (the pruned path needs two layers)")
        if not self.output_index < self.window:
            raise SmartPoserError(f"model config: output_index {self.output_index} must be < window {self.window}")

    @property
    def lag(self) -> int:
        """Frames between a window's newest frame and the frame whose pose it reports (derived, not a field)."""
        return self.window - 1 - self.output_index

    def to_dict(self) -> dict[str, int]:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "config") -> ModelConfig:
        if not isinstance(data, dict):
            raise SmartPoserError(f"{where}: expected a mapping of config fields, got {type(data).__name__}")
        bad_keys = [k for k in data if not isinstance(k, str)]
        if bad_keys:
            raise SmartPoserError(f"{where}: field names must be strings, got {bad_keys[:4]!r}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise SmartPoserError(f"{where}: unknown model config field(s) {unknown}; known: {sorted(known)}")
        try:
            return cls(**data)
        except (TypeError, ValueError, OverflowError) as exc:
            raise SmartPoserError(f"{where}: {exc}") from None
