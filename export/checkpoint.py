"""Checkpoint I/O: our own format, a plain ``state_dict`` and a PyTorch Lightning ``.ckpt``.

Checkpoints are untrusted files. Loading always uses ``torch.load(weights_only=True)``, which unpickles
only tensors and plain containers. A file that needs arbitrary classes is refused with ``CheckpointError``
unless the caller passes ``trust_code=True`` (the CLI's ``--trust-checkpoint-code``), which runs whatever
code the file carries.

Our format (``format_version`` 1) is a dict::

    {"format": "smartposer-checkpoint", "format_version": 1, "config": {ModelConfig fields},
     "state_dict": {name: tensor}, "meta": {free-form str -> str/int/float}}
"""

from __future__ import annotations

import json
import os
import pickle
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from smartposer.runtime_ref import layout
from smartposer.runtime_ref.bundle import WeightsBundle, describe_mismatch, load_bundle
from smartposer.runtime_ref.config import ModelConfig
from smartposer.runtime_ref.errors import CheckpointError, SmartPoserError, UsageError
from smartposer.runtime_ref.files import atomic_write, check_replaceable, sha256_file

from .model import SmartPoser

CHECKPOINT_FORMAT = "smartposer-checkpoint"
CHECKPOINT_FORMAT_VERSION = 1
TRUST_FLAG = "--trust-checkpoint-code"

DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / "default_checkpoint" / "smartposer_default.pt"
IMU_ONLY_CHECKPOINT = DEFAULT_CHECKPOINT.with_name("smartposer_imu_only.pt")


@dataclass
class LoadedCheckpoint:
    """A checkpoint read and checked against its config."""

    model: SmartPoser
    config: ModelConfig
    kind: str  # "smartposer", "state_dict" or "lightning"
    sha256: str
    path: Path
    meta: dict[str, Any] = field(default_factory=dict)


def save_checkpoint(model: SmartPoser, path: str | os.PathLike, meta: dict[str, Any] | None = None) -> Path:
    """Write our format atomically (temporary file in the same folder, renamed when complete)."""
    path = Path(path)
    payload = {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_FORMAT_VERSION,
        "config": model.config.to_dict(),
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "meta": dict(meta or {}),
    }

    def write(tmp: Path) -> None:
        try:
            torch.save(payload, tmp)
        except RuntimeError as exc:  # torch's zip writer reports a full disk as a RuntimeError
            raise UsageError(f"{path}: cannot write it ({str(exc)[:200]}); nothing was replaced") from None

    return atomic_write(path, write, check=load_checkpoint, replaces=load_checkpoint, what="checkpoint")


def _torch_load(path: Path, trust_code: bool) -> Any:
    try:
        return torch.load(path, map_location="cpu", weights_only=not trust_code)
    except pickle.UnpicklingError as exc:
        text = str(exc)
        lines = [ln.strip() for ln in text.splitlines() if "Unsupported global" in ln or "GLOBAL" in ln]
        if not trust_code and lines:  # the file names a class or function to call: that is running code
            why = lines[0][:200]
            raise CheckpointError(
                f"{path}: refused: loading this file would run code from inside it ({why}). "
                f"If you trust its origin, pass {TRUST_FLAG} (trust_code=True)."
            ) from None
        raise CheckpointError(
            f"{path}: not a readable torch checkpoint (truncated or corrupt?): {text[:200]}"
        ) from None
    except Exception as exc:  # noqa: BLE001 - an untrusted file can break the unpickler in any way
        raise CheckpointError(
            f"{path}: not a readable torch checkpoint (truncated or corrupt?): {str(exc)[:200]}"
        ) from None


def _strip_prefix(state: dict[str, Any], expected: set[str]) -> dict[str, Any]:
    """Lightning keys carry the LightningModule's attribute name(s) in front: drop leading components
    until the keys match the model's (``model.corrector.lstm...`` -> ``corrector.lstm...``). Entries
    outside our two networks (losses, metrics) are not ours to check and are dropped."""
    for depth in range(4):
        stripped = {".".join(k.split(".")[depth:]): v for k, v in state.items() if k.count(".") >= depth}
        ours = {k: v for k, v in stripped.items() if k.startswith(("corrector.", "pose."))}
        if expected <= set(ours):
            return ours
    return state


def _is_tensor_dict(obj: Any) -> bool:
    return isinstance(obj, dict) and bool(obj) and all(isinstance(v, torch.Tensor) for v in obj.values())


def _check_state(state: dict[Any, Any], path: Path) -> dict[str, torch.Tensor]:
    """Weights as the model can take them: string keys, dense finite-size CPU float tensors (a meta-device,
    sparse or integer tensor, or an integer key, is a malformed file, not a crash)."""
    for key, value in state.items():
        if not isinstance(key, str):
            raise CheckpointError(f"{path}: state_dict key {key!r} is not a string")
        if value.layout != torch.strided or value.device.type != "cpu" or not value.is_floating_point():
            raise CheckpointError(
                f"{path}: state_dict[{key!r}] is not a dense CPU float tensor "
                f"({value.layout}, {value.device.type}, {value.dtype})"
            )
    return state


def _check_meta(meta: Any, path: Path) -> dict[str, Any]:
    """A checkpoint's provenance: a mapping of string keys to JSON values (it is copied into manifests)."""
    if meta is None:
        return {}
    if not isinstance(meta, dict) or not all(isinstance(k, str) for k in meta):
        raise CheckpointError(f"{path}: field 'meta' must be a mapping with string keys, got {type(meta).__name__}")
    depth = _depth(meta, MAX_META_DEPTH)
    if depth > MAX_META_DEPTH:  # json.dumps (and every reader after it) recurses: a RecursionError otherwise
        raise CheckpointError(f"{path}: field 'meta' is nested deeper than {MAX_META_DEPTH} levels; refused")
    try:
        json.dumps(meta, allow_nan=False)
    except (TypeError, ValueError, RecursionError) as exc:
        raise CheckpointError(f"{path}: field 'meta' holds a value that is not plain JSON ({str(exc)[:200]})") from None
    return dict(meta)


#: a checkpoint's provenance is flat (strings and numbers, a JSON list of stages): deeper is not ours
MAX_META_DEPTH = 16


def _depth(obj: Any, limit: int) -> int:
    """Nesting depth of lists, tuples and dicts in ``obj``, walked without recursion and stopping past
    ``limit`` (a 100 000-deep structure costs nothing beyond ``limit`` levels)."""
    deepest, stack = 0, [(obj, 1)]
    while stack:
        item, d = stack.pop()
        if not isinstance(item, (dict, list, tuple)):
            continue
        deepest = max(deepest, d)
        if deepest > limit:
            return deepest
        stack.extend((v, d + 1) for v in (item.values() if isinstance(item, dict) else item))
    return deepest


def load_checkpoint(
    path: str | os.PathLike, config: ModelConfig | None = None, trust_code: bool = False
) -> LoadedCheckpoint:
    """Read any of the three kinds and return the model in eval mode; problems are ``CheckpointError``."""
    path = Path(path)
    if not path.exists():
        raise CheckpointError(f"{path}: checkpoint file not found")
    if not path.is_file():
        raise CheckpointError(f"{path}: not a file")
    obj = _torch_load(path, trust_code)
    meta: dict[str, Any] = {}
    if isinstance(obj, dict) and obj.get("format") == CHECKPOINT_FORMAT:
        version = obj.get("format_version")
        if isinstance(version, bool) or not isinstance(version, int) or version != CHECKPOINT_FORMAT_VERSION:
            raise CheckpointError(
                f"{path}: checkpoint format version {version!r}, this toolkit reads {CHECKPOINT_FORMAT_VERSION}"
            )
        try:
            file_config = ModelConfig.from_dict(obj.get("config"), where=f"{path}: field 'config'")  # type: ignore[arg-type]
        except SmartPoserError as exc:
            raise CheckpointError(str(exc)) from None
        if file_config.layout_version != layout.LAYOUT_VERSION:
            raise CheckpointError(
                f"{path}: feature layout version {file_config.layout_version}, this toolkit uses "
                f"{layout.LAYOUT_VERSION}; "
                "re-train or convert it for the current layout"
            )
        state, kind, meta = obj.get("state_dict"), "smartposer", _check_meta(obj.get("meta"), Path(path))
        config = file_config
    elif isinstance(obj, dict) and isinstance(obj.get("state_dict"), dict):
        state, kind = obj["state_dict"], "lightning"
    elif _is_tensor_dict(obj):
        state, kind = obj, "state_dict"
    else:
        raise CheckpointError(
            f"{path}: not a SmartPoser checkpoint, a state_dict or a Lightning .ckpt (top level is {type(obj).__name__}"
            + (f" with keys {sorted(map(str, obj))[:8]}" if isinstance(obj, dict) else "")
            + ")"
        )
    config = config or ModelConfig()
    if not isinstance(state, dict) or not _is_tensor_dict(state):
        raise CheckpointError(f"{path}: field 'state_dict' does not hold tensors")
    state = _check_state(state, Path(path))
    model = SmartPoser(config)
    expected = set(model.state_dict())
    if kind == "lightning":
        state = _strip_prefix(state, expected)
    problem = describe_mismatch(config, {k: tuple(v.shape) for k, v in state.items()})
    if problem:
        raise CheckpointError(f"{path}: {problem}")
    model.load_state_dict(state)
    for name, p in model.state_dict().items():
        if not torch.isfinite(p).all():
            raise CheckpointError(f"{path}: weight {name!r} contains NaN or inf")
    return LoadedCheckpoint(
        model=model.eval(), config=config, kind=kind, sha256=sha256_file(path), path=path, meta=meta
    )


def bundle_from_model(model: SmartPoser, source_sha256: str) -> WeightsBundle:
    """A model's weights as a numpy bundle for ``runtime_ref`` (float32, torch's names)."""
    arrays = {k: v.detach().cpu().numpy().astype("float32") for k, v in model.state_dict().items()}
    return WeightsBundle(config=model.config, arrays=arrays, source_sha256=source_sha256)


def to_bundle(checkpoint: LoadedCheckpoint) -> WeightsBundle:
    """The checkpoint's weights as a numpy bundle, recording the checkpoint file's sha256."""
    return bundle_from_model(checkpoint.model, checkpoint.sha256)


def write_bundle(
    checkpoint_path: str | os.PathLike, out: str | os.PathLike, trust_code: bool = False, force: bool = False
) -> Path:
    """One call: checkpoint file -> ``.npz`` weights bundle. An existing ``out`` is refused; with ``force`` it
    is replaced only if it loads as a weights bundle (``files.check_replaceable``)."""
    check_replaceable(out, force, load_bundle, "weights bundle", UsageError)
    return to_bundle(load_checkpoint(checkpoint_path, trust_code=trust_code)).save(out)


def load_runtime(path: str | os.PathLike | None = None, trust_code: bool = False, backend: str = "numpy"):
    """A runtime for a checkpoint (default: the shipped one): ``runtime_ref.SmartPoserRuntime`` (numpy, the
    reference), or with ``backend="torch"`` the model itself behind the same offline API
    (``torch_runtime.TorchRuntime``: ``predict_recording`` only, for evaluation at scale)."""
    from smartposer.runtime_ref import SmartPoserRuntime

    ckpt = load_checkpoint(path or DEFAULT_CHECKPOINT, trust_code=trust_code)
    if backend == "torch":
        from .torch_runtime import TorchRuntime

        return TorchRuntime(ckpt.model, ckpt.sha256)
    if backend != "numpy":
        raise UsageError(f"runtime {backend!r}: choose numpy or torch")
    return SmartPoserRuntime(to_bundle(ckpt))
