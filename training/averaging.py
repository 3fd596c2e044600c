"""Checkpoint averaging (a "model soup", Wortsman et al. 2022): the element-wise mean of the weights of
checkpoints fine-tuned from one parent, written as one checkpoint of the same shape.

Why: stages from one parent with different seeds land on different sides of one basin, and on motion no
one trained on their errors differ widely (the punch clip moved 4 cm between two stages on identical data,
README "What changed"). Their mean is one model, so it exports, streams and runs on a phone as any other
checkpoint does, where an ensemble would cost a second network per frame. Whether the mean beats its parts
is decided on the default validation set (``--validate``), never on a test set: averaging checkpoints that
share no parent gives a model worse than either, and the scores show it.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch.optim.swa_utils import AveragedModel

from smartposer.export.checkpoint import LoadedCheckpoint, load_checkpoint, save_checkpoint
from smartposer.export.model import SmartPoser
from smartposer.runtime_ref import layout
from smartposer.runtime_ref.errors import CheckpointError, UsageError
from smartposer.runtime_ref.files import check_replaceable

logger = logging.getLogger(__name__)

#: a mean of one checkpoint is that checkpoint; more than this many is a typo or a glob gone wide
MAX_INPUTS = 16


@dataclass
class AverageResult:
    """What ``run_average`` wrote, and each model's validation error (cm at the 1.7 m span) when asked."""

    out: Path
    inputs: list[Path]
    imu_only: bool
    validation_cm: dict[str, float] = field(default_factory=dict)  # input path (or "average") -> error

    def table(self) -> str:
        if not self.validation_cm:
            return ""
        width = max(len(k) for k in [*self.validation_cm, "checkpoint"])
        rows = [f"{'checkpoint':<{width}}  validation MPJPE, cm ({layout.REPORT_ARM_SPAN_M} m span)"]
        rows += [f"{k:<{width}}  {v:.3f}" for k, v in self.validation_cm.items()]
        return "\n".join(rows)


def _imu_only(ck: LoadedCheckpoint) -> bool | None:
    """The objective the checkpoint was trained for; None when it does not say (a plain ``state_dict`` or a
    Lightning file carries no metadata)."""
    v = ck.meta.get("imu_only")
    if v is None:
        return None
    if not isinstance(v, bool):  # "False" is true to bool(): read strictly, never guessed
        raise CheckpointError(f"{ck.path}: field 'meta.imu_only' is {v!r} ({type(v).__name__}); expected true or false")
    return v


def _weights_digest(ck: LoadedCheckpoint) -> str:
    """A digest of the weights alone (names, shapes, values): the same weights saved with other metadata are
    the same model."""
    from smartposer.runtime_ref.bundle import weights_digest

    return weights_digest({k: v.detach().cpu().numpy() for k, v in ck.model.state_dict().items()})


def average_models(checkpoints: list[LoadedCheckpoint]) -> SmartPoser:
    """The element-wise mean of the checkpoints' weights (``mean_model``), as a new model.

    All must share the model config (every tensor's shape follows from it) and the training objective
    (the IMU-only ablation's weights never mix with the UWB model's): a ``UsageError`` names the first
    that differs."""
    if len(checkpoints) < 2:
        raise UsageError(f"averaging needs at least 2 checkpoints, got {len(checkpoints)}")
    first = checkpoints[0]
    seen: dict[str, Path] = {}
    for ck in checkpoints:  # the same weights twice (a copy, a hard link, a re-save with other meta) count double
        if ck.sha256 in seen:
            raise UsageError(
                f"{ck.path}: the same file as {seen[ck.sha256]} (sha256 {ck.sha256[:16]}); each input counts once"
            )
        seen[ck.sha256] = ck.path
    by_weights: dict[str, Path] = {}
    for ck in checkpoints:
        digest = _weights_digest(ck)
        if digest in by_weights:
            raise UsageError(
                f"{ck.path}: the same weights as {by_weights[digest]} (saved with other metadata); "
                "each model counts once"
            )
        by_weights[digest] = ck.path
    for ck in checkpoints[1:]:
        if ck.config != first.config:
            raise UsageError(
                f"{ck.path}: model config {ck.config.to_dict()} differs from {first.path}'s {first.config.to_dict()}"
            )
        if _imu_only(ck) != _imu_only(first):

            def says(c: LoadedCheckpoint) -> str:
                return "no imu_only in its metadata" if _imu_only(c) is None else f"imu_only {_imu_only(c)}"

            raise UsageError(
                f"{ck.path}: {says(ck)}, {first.path}: {says(first)}; the ablation and the UWB model are not "
                "averaged together (nor one whose objective is unknown)"
            )
    return mean_model([ck.model for ck in checkpoints])


def mean_model(models: list[SmartPoser]) -> SmartPoser:
    """The element-wise mean of ``models``' weights (``swa_utils.AveragedModel``'s running mean), as a new model."""
    mean = AveragedModel(models[0])
    for m in models:
        mean.update_parameters(m)
    model = SmartPoser(models[0].config)
    model.load_state_dict(mean.module.state_dict())
    return model.eval()


def run_average(
    inputs: list[Path],
    out: Path,
    force: bool = False,
    validate: bool = False,
    threads: int = 2,
    log: Callable[[str], None] = logger.info,
    data: Path | None = None,
    seed: int = 0,
) -> AverageResult:
    """The ``smartposer average`` pipeline: load (untrusted, weights only), check, average, optionally score
    every input and the mean on a validation set, write ``out`` with its provenance.

    The validation set is the default mix's (``data.default_validation_set``) or, with ``data``, the wearers
    that ``smartposer train --data DATA --seed SEED`` held out of that folder (the same split)."""
    if not 2 <= len(inputs) <= MAX_INPUTS:
        raise UsageError(f"average: {len(inputs)} checkpoints given; pass 2 to {MAX_INPUTS}")
    if threads < 1:
        raise UsageError(f"--threads {threads}: needs to be at least 1")
    if data is not None and not validate:
        raise UsageError("--data names the validation recordings: it goes with --validate")
    for p in inputs:  # an input given twice, by any path or as a copy, is refused by content in average_models
        if out.exists() and p.exists() and os.path.samefile(out, p):
            raise UsageError(f"--out {out}: is the input {p}; write the average to a new file")
    check_replaceable(out, force, load_checkpoint, "checkpoint", UsageError)
    checkpoints = [load_checkpoint(p) for p in inputs]
    model = average_models(checkpoints)
    imu_only = _imu_only(checkpoints[0])
    if validate and imu_only is None:
        raise UsageError(
            f"--validate: {checkpoints[0].path} has no imu_only in its metadata (a plain state_dict or a Lightning "
            "file), so it is not known whether to score it with the distance input; average without --validate"
        )
    result = AverageResult(out=out, inputs=list(inputs), imu_only=bool(imu_only))
    if validate:
        from .data import default_validation_set, load_dir, processed, split_by_wearer
        from .train import validation_mpjpe

        torch.set_num_threads(threads)
        t0 = time.perf_counter()
        if data is None:
            val, where = processed(default_validation_set()), "of the default mix"
        else:
            val, where = processed(split_by_wearer(load_dir(data), 0.2, seed)[1]), f"held out of {data} (seed {seed})"
        log(f"validation: {len(val)} sessions {where}, prepared in {time.perf_counter() - t0:.1f} s")
        to_cm = layout.REPORT_ARM_SPAN_M * 100
        for ck in checkpoints:
            result.validation_cm[str(ck.path)] = validation_mpjpe(ck.model, val, result.imu_only) * to_cm
        result.validation_cm["average"] = validation_mpjpe(model, val, result.imu_only) * to_cm
    # provenance says only what every input says: trained if all were, their data if they share it
    sources = sorted({str(ck.meta.get("data", "not recorded")) for ck in checkpoints})
    meta: dict[str, Any] = {
        "trained": "yes"
        if all(ck.meta.get("trained") == "yes" for ck in checkpoints)
        else "not recorded for every input",
        "command": "smartposer average "
        + " ".join(str(p) for p in inputs)
        + (" --validate" if validate else "")
        + (f" --data {data} --seed {seed}" if data is not None else ""),
        "averaged": "; ".join(
            f"{ck.path.name} sha256 {ck.sha256[:16]} ({ck.meta.get('command', 'no command recorded')})"
            for ck in checkpoints
        ),
        "data": sources[0] if len(sources) == 1 else " | ".join(sources),
    }
    if imu_only is not None:
        meta["imu_only"] = imu_only
    if validate:
        meta["best_val_mpjpe_cm_at_1p7m"] = round(result.validation_cm["average"], 2)
    save_checkpoint(model, out, meta=meta)
    return result
