"""The model's size: one config object that torch, the weights bundle and every runtime read."""

from __future__ import annotations

import dataclasses
import json
from typing import Any

from . import layout
from .errors import SmartPoserError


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

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
                raise SmartPoserError(f"model config field {field.name!r} must be a positive integer, got {value!r}")
        if self.pose_layers < 2:
            raise SmartPoserError("model config field 'pose_layers' must be >= 2 (the pruned path needs two layers)")
        if not self.output_index < self.window:
            raise SmartPoserError(f"model config: output_index {self.output_index} must be < window {self.window}")

    def to_dict(self) -> dict[str, int]:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "config") -> ModelConfig:
        if not isinstance(data, dict):
            raise SmartPoserError(f"{where}: expected a mapping of config fields, got {type(data).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise SmartPoserError(f"{where}: unknown model config field(s) {unknown}; known: {sorted(known)}")
        return cls(**data)
