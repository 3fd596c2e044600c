"""End-to-end training as the paper does it: corrector MSE (against the true distance) + pose MPJPE, Adam at
3e-4, non-overlapping 125-frame windows; seeded, with early stopping on held-out wearers.

``imu_only`` is the paper's ablation: the distance input is zeroed and the corrector loss dropped.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from smartposer.export.checkpoint import save_checkpoint
from smartposer.export.model import SmartPoser
from smartposer.runtime_ref import layout
from smartposer.runtime_ref.config import ModelConfig
from smartposer.runtime_ref.errors import SmartPoserError
from smartposer.runtime_ref.session import ProcessedRecording

from .data import windows

LEARNING_RATE = 3e-4
MIN_TRAIN_WINDOWS = 32
MIN_VAL_WINDOWS = 4


class DatasetTooSmall(SmartPoserError):
    pass


@dataclass
class TrainResult:
    model: SmartPoser
    epochs: int
    best_epoch: int
    best_val_mpjpe_span: float
    seconds_per_epoch: float
    history: list[dict] = field(default_factory=list)


def mpjpe(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean per-joint position error: mean Euclidean distance over joints and frames."""
    return (pred.reshape(*pred.shape[:-1], layout.N_JOINTS, 3) - target.reshape(*target.shape[:-1], layout.N_JOINTS, 3)).norm(dim=-1).mean()


def _inputs(x: torch.Tensor, imu_only: bool) -> torch.Tensor:
    if imu_only:
        x = x.clone()
        x[..., 0] = 0.0
    return x


def train(
    train_recs: list[ProcessedRecording],
    val_recs: list[ProcessedRecording],
    epochs: int = 60,
    seed: int = 0,
    batch_size: int = 32,
    patience: int = 12,
    imu_only: bool = False,
    config: ModelConfig | None = None,
    progress: bool = True,
    log: Callable[[str], None] = print,
    init: SmartPoser | None = None,
) -> TrainResult:
    """Adam at the paper's learning rate on non-overlapping windows (a new phase each epoch), early stopping on
    validation MPJPE; the best epoch's weights are returned. ``init``: start from these weights (continue a
    run whose validation error was still falling) instead of a fresh initialisation."""
    config = config or ModelConfig()
    W = config.window
    val = windows(val_recs, W)
    n_train = len(windows(train_recs, W)["features"])
    if n_train < MIN_TRAIN_WINDOWS:
        raise DatasetTooSmall(
            f"training data has {n_train} windows of {W} frames; need at least {MIN_TRAIN_WINDOWS} "
            f"(about {MIN_TRAIN_WINDOWS * W / 25 / 60:.1f} minutes of recording after calibration)"
        )
    if len(val["features"]) < MIN_VAL_WINDOWS:
        raise DatasetTooSmall(
            f"validation data has {len(val['features'])} windows; need at least {MIN_VAL_WINDOWS} "
            f"({MIN_VAL_WINDOWS * W / 25:.0f} s of held-out recording)"
        )
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = SmartPoser(config)
    if init is not None:
        model.load_state_dict(init.state_dict())
    opt = torch.optim.Adam(model.parameters(), lr=LEARNING_RATE)
    vx = _inputs(torch.as_tensor(val["features"], dtype=torch.float32), imu_only)
    vj = torch.as_tensor(val["joints"], dtype=torch.float32)
    best, best_state, best_epoch, stale = float("inf"), None, -1, 0
    history = []
    t_start = time.perf_counter()
    from tqdm import tqdm

    # tqdm draws a bar on a terminal; in a log (CI) it is off and a line every 10 epochs says the same
    bar = tqdm(range(epochs), disable=None if progress else True, desc="train", unit="epoch")
    quiet_log = progress and bar.disable
    epoch = -1
    for epoch in bar:
        data = windows(train_recs, W, offset=int(rng.integers(W)))  # non-overlapping, new phase each epoch
        order = rng.permutation(len(data["features"]))
        model.train()
        losses = []
        for start in range(0, len(order), batch_size):
            b = order[start : start + batch_size]
            x = _inputs(torch.as_tensor(data["features"][b], dtype=torch.float32), imu_only)
            j = torch.as_tensor(data["joints"][b], dtype=torch.float32)
            d = torch.as_tensor(data["distance"][b], dtype=torch.float32)
            pj, pd = model(x)
            loss = mpjpe(pj, j) + (0.0 if imu_only else torch.mean((pd - d) ** 2))
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss))
        model.eval()
        with torch.no_grad():
            val_mpjpe = float(mpjpe(model(vx)[0], vj))
        history.append({"epoch": epoch, "train_loss": float(np.mean(losses)), "val_mpjpe_span": val_mpjpe})
        bar.set_postfix(loss=f"{np.mean(losses):.4f}", val_mpjpe_cm=f"{val_mpjpe * layout.REPORT_ARM_SPAN_M * 100:.1f}")
        if quiet_log and epoch % 10 == 0:
            log(f"epoch {epoch}: train loss {np.mean(losses):.4f}, validation MPJPE {val_mpjpe * layout.REPORT_ARM_SPAN_M * 100:.2f} cm (1.7 m span)")
        if val_mpjpe < best - 1e-5:
            best, best_epoch, stale = val_mpjpe, epoch, 0
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        else:
            stale += 1
            if stale >= patience:
                log(f"early stop at epoch {epoch}: no validation improvement for {patience} epochs")
                break
    seconds = time.perf_counter() - t_start
    model.load_state_dict(best_state)
    return TrainResult(model.eval(), epoch + 1, best_epoch, best, seconds / max(epoch + 1, 1), history)


def save_trained(result: TrainResult, out: Path, meta: dict) -> Path:
    return save_checkpoint(result.model, out, meta=meta | {
        "trained": "yes",
        "epochs_run": result.epochs,
        "best_epoch": result.best_epoch,
        "best_val_mpjpe_cm_at_1p7m": round(result.best_val_mpjpe_span * layout.REPORT_ARM_SPAN_M * 100, 2),
        "seconds_per_epoch": round(result.seconds_per_epoch, 2),
    })


def run_training(data: Path | None, out: Path, epochs: int = 200, patience: int = 25, seed: int = 0,
                 imu_only: bool = False, threads: int = 2, log: Callable[[str], None] = print, mocap: bool = True,
                 init: Path | None = None) -> TrainResult:
    """The ``smartposer train`` pipeline: split by wearer, prepare, train, save with the data's provenance.

    ``data`` is a folder of recordings (20 % of its wearers held out for validation) or None for the
    default mix (``data.default_training_sets``: procedural wearers and motion-capture sessions; ``mocap``
    False for the procedural wearers alone).
    """
    import time

    from .data import default_training_sets, load_dir, processed, split_by_wearer

    torch.set_num_threads(threads)
    t0 = time.perf_counter()
    if data:
        train_recs, val_recs = split_by_wearer(load_dir(data), 0.2, seed)
        data_note = f"recordings in {data} (validation: 20% of wearers, seed {seed})"
    else:
        train_recs, val_recs, data_note = default_training_sets(mocap=mocap)
    tr, va = processed(train_recs), processed(val_recs)
    log(f"data: {len(tr)} training and {len(va)} validation sessions, {sum(len(r.t) for r in tr)} training frames, "
        f"prepared in {time.perf_counter() - t0:.1f} s")
    init_model = None
    if init is not None:
        from smartposer.export.checkpoint import load_checkpoint

        init_model = load_checkpoint(init).model
    result = train(tr, va, epochs=epochs, seed=seed, patience=patience, imu_only=imu_only, log=log, init=init_model)
    command = "smartposer train " + " ".join(
        x for x in [f"--data {data}" if data else "", f"--epochs {epochs}", f"--patience {patience}",
                    f"--seed {seed}", "--imu-only" if imu_only else "", "" if mocap or data else "--procedural-only",
                    f"--init {init}" if init else ""] if x)
    save_trained(result, out, {"command": command, "seed": seed, "data": data_note, "imu_only": bool(imu_only),
                               "train_seconds": round(time.perf_counter() - t0, 1)})
    return result
