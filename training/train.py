"""End-to-end training as the paper does it: corrector MSE (against the true distance) + pose MPJPE, Adam at
3e-4, non-overlapping 125-frame windows; seeded, with early stopping on held-out wearers.

``imu_only`` is the paper's ablation: the distance input is zeroed and the corrector loss dropped. Windows
reach the model through ``torch.utils.data`` (``windows``); the mean of epochs is ``swa_utils.AveragedModel``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.optim.swa_utils import AveragedModel
from torch.utils.data import DataLoader

from smartposer.export.checkpoint import save_checkpoint
from smartposer.export.model import SmartPoser
from smartposer.runtime_ref import layout
from smartposer.runtime_ref.config import ModelConfig
from smartposer.runtime_ref.errors import DatasetTooSmall, TrainingDiverged, UsageError
from smartposer.runtime_ref.recording_pipeline import ProcessedRecording

from .config import LEARNING_RATE, TrainConfig
from .distributed import DistEnv, all_sum, current, from_rank0, setup, shard_sizes, teardown
from .windows import (
    Batch,
    FolderWindows,
    GlobalBatchShards,
    RecordingWindows,
    empty,
    folder_loader,
    memory_loader,
    to_batch,
)

logger = logging.getLogger(__name__)

MIN_TRAIN_WINDOWS = 32
MIN_VAL_WINDOWS = 4


@dataclass
class TrainResult:
    model: SmartPoser
    epochs: int
    best_epoch: int
    best_val_mpjpe_span: float
    seconds_per_epoch: float
    history: list[dict] = field(default_factory=list)
    #: this process's rank in a torchrun job (0 alone): only rank 0 wrote the checkpoint and reports
    rank: int = 0
    #: with ``average_from``: how many epochs' weights the returned model averages (0: the best epoch's own)
    averaged_epochs: int = 0
    #: with ``average_from``: the average's validation error (arm-span units), kept or not (None: the run
    #: stopped before ``average_from``)
    average_val_mpjpe_span: float | None = None
    #: the ``average_from`` asked for (None: no averaging asked)
    average_from: int | None = None


def mpjpe(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean per-joint position error: mean Euclidean distance over joints and frames."""
    return (
        (pred.reshape(*pred.shape[:-1], layout.N_JOINTS, 3) - target.reshape(*target.shape[:-1], layout.N_JOINTS, 3))
        .norm(dim=-1)
        .mean()
    )


def _inputs(x: torch.Tensor, imu_only: bool) -> torch.Tensor:
    if imu_only:
        x = x.clone()
        x[..., 0] = 0.0
    return x


def _check_size(n: int, need: int, what: str, W: int) -> None:
    """Refuse a split too small to train or to stop early on, saying how much recording it takes: the
    in-memory path counts all windows, the streamed one only until ``need`` (``FolderWindows.count_at_least``)."""
    if n >= need:
        return
    if what == "training":
        raise DatasetTooSmall(
            f"training data has {n} windows of {W} frames; need at least {MIN_TRAIN_WINDOWS} "
            f"(about {MIN_TRAIN_WINDOWS * W / 25 / 60:.1f} minutes of recording after calibration)"
        )
    raise DatasetTooSmall(
        f"validation data has {n} windows; need at least {MIN_VAL_WINDOWS} ({MIN_VAL_WINDOWS * W / 25:.0f} s of "
        f"held-out recording)"
    )


#: what a training run reads: processed recordings (all windows in memory) or a folder dataset (streamed)
Source = list[ProcessedRecording] | FolderWindows


class Windows:
    """One split's windows as this rank trains or validates on them: each epoch's shards of the global batches
    (with each batch's global size), and the validation batches."""

    def __init__(self, source: Source, options: TrainConfig, window: int, env: DistEnv, val_batch: int = 256) -> None:
        self.options, self.window, self.env, self.val_batch = options, window, env, val_batch
        self.folder = source if isinstance(source, FolderWindows) else None
        self.memory = None if self.folder is not None else RecordingWindows(list(source), window)

    def count_at_least(self, n: int) -> int:
        return self.folder.count_at_least(n) if self.folder is not None else len(self.memory or ())

    def epoch(self, offset: int, rng: np.random.Generator, seed: list[int]) -> Iterator[tuple[Batch, int]]:
        """This rank's share of every global batch of the epoch, and that batch's global size."""
        bs, env = self.options.batch_size, self.env
        if self.memory is not None:
            self.memory.set_offset(offset)
            sampler = GlobalBatchShards(len(self.memory), bs, env.rank, env.world_size)
            sampler.order = rng.permutation(len(self.memory))
            yield from zip(memory_loader(self.memory, sampler, self.options.workers), sampler.global_sizes())
            return
        assert self.folder is not None
        self.folder.set_epoch(offset, seed)
        yield from self._aligned(
            folder_loader(self.folder, shard_sizes(bs, env.world_size)[env.rank], self.options.workers)
        )

    def validation(self) -> Iterator[Batch]:
        """This rank's validation windows (offset 0), in batches: partial sums add up over ranks."""
        if self.memory is not None:
            self.memory.set_offset(0)
            n = self.val_batch * self.env.world_size
            sampler = GlobalBatchShards(len(self.memory), n, self.env.rank, self.env.world_size)
            return iter(memory_loader(self.memory, sampler))
        assert self.folder is not None
        self.folder.set_epoch(0, None)
        return iter(folder_loader(self.folder, self.val_batch))

    def _aligned(self, loader: DataLoader) -> Iterator[tuple[Batch, int]]:
        """Each rank batches its own files' windows; ranks whose files ran out send empty shards until every
        rank has, so all take the same number of steps (DDP needs every rank in each)."""
        it = iter(loader)
        while True:
            part = next(it, None) or to_batch(empty(self.window))
            n = int(all_sum(self.env, [len(part["features"])])[0])
            if n == 0:
                return
            yield part, n


def _val_sums(
    model: torch.nn.Module, batches: Iterator[Batch], imu_only: bool, device: torch.device
) -> tuple[float, float]:
    """(sum of per-joint errors, number of them) over ``batches``."""
    total, count = 0.0, 0
    with torch.no_grad():
        for b in batches:
            if len(b["features"]) == 0:
                continue
            pj = model(_inputs(b["features"].to(device), imu_only))[0]
            j = b["joints"].to(device)
            err = (pj.reshape(*pj.shape[:-1], layout.N_JOINTS, 3) - j.reshape(*j.shape[:-1], layout.N_JOINTS, 3)).norm(
                dim=-1
            )
            total += float(err.double().sum())
            count += err.numel()
    return total, count


def validation_mpjpe(model: SmartPoser, recs: list[ProcessedRecording], imu_only: bool, batch_size: int = 256) -> float:
    """The validation error ``train`` selects epochs by (MPJPE in arm-span units over the non-overlapping windows
    at offset 0), for a model trained elsewhere: checkpoints compared on the same recordings as training did."""
    val = Windows(recs, TrainConfig(), model.config.window, DistEnv(), val_batch=batch_size)
    total, count = _val_sums(model.eval(), val.validation(), imu_only, torch.device("cpu"))
    return total / max(count, 1)


class EarlyStopping:
    """The best validation error so far and its weights; ``step`` says when ``patience`` epochs brought none."""

    def __init__(self, patience: int) -> None:
        self.patience, self.stale = patience, 0
        self.best, self.best_epoch = float("inf"), -1
        self.best_state: dict[str, torch.Tensor] | None = None

    def step(self, epoch: int, val: float, model: torch.nn.Module) -> bool:
        if val < self.best - 1e-5:
            self.best, self.best_epoch, self.stale = val, epoch, 0
            self.best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
            return False
        self.stale += 1
        return self.stale >= self.patience


def _train_epoch(
    net: torch.nn.Module, opt: torch.optim.Optimizer, shards: Iterator[tuple[Batch, int]], imu_only: bool, env: DistEnv
) -> tuple[float, int]:
    """One pass of Adam steps; (the mean of the global batches' losses, windows seen). Each share's loss is
    weighted by its part of the global batch (DDP divides the summed gradients by the world size: undone), so
    N ranks step as one process does on the whole batch, also for a rank whose share is empty."""
    net.train()
    losses, seen = [], 0
    for part, n_global in shards:
        seen += n_global
        share = len(part["features"]) / n_global
        if share == 0:  # a rank with nothing in this batch still takes part in DDP's all-reduce
            part = {k: torch.zeros((1, *v.shape[1:])) for k, v in part.items()}
        x = _inputs(part["features"].to(env.device), imu_only)
        pj, pd = net(x)
        loss = mpjpe(pj, part["joints"].to(env.device))
        if not imu_only:
            loss = loss + torch.mean((pd - part["distance"].to(env.device)) ** 2)
        if env.world_size > 1:
            loss = loss * (share * env.world_size)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss))
    if env.world_size > 1:  # each batch's global mean loss: the weighted shares summed over ranks
        losses = [v / env.world_size for v in all_sum(env, losses)]
    return float(np.mean(losses)), seen


def _averaged(
    swa: AveragedModel | None, stop: EarlyStopping, validate: Callable[[torch.nn.Module], float]
) -> tuple[int, float | None]:
    """With weight averaging: validate the mean of the epochs (``swa_utils.AveragedModel``) and keep it in
    ``stop`` if it beats the best epoch; (epochs averaged if kept else 0, the mean's validation error)."""
    if swa is None:
        return 0, None
    mean_val = validate(swa.module)
    if mean_val >= stop.best:
        return 0, mean_val
    stop.best, stop.best_state = mean_val, {k: v.detach().clone() for k, v in swa.module.state_dict().items()}
    return int(swa.n_averaged), mean_val


def train(
    train_data: Source,
    val_data: Source,
    options: TrainConfig = TrainConfig(epochs=60, patience=12),
    config: ModelConfig | None = None,
    progress: bool = True,
    log: Callable[[str], None] = logger.info,
    init: SmartPoser | None = None,
    env: DistEnv | None = None,
) -> TrainResult:
    """Adam at ``options.lr`` on non-overlapping windows (a new phase each epoch), early stopping on validation
    MPJPE; the best epoch's weights (or, with ``average_from``, the mean of the epochs from it on if that
    validates better: stochastic weight averaging, Izmailov et al. 2018) are returned, on the CPU. ``init``:
    start from these weights instead of a fresh initialisation. Under torchrun (``env``, default
    ``distributed.current``) each rank trains on its share of every global batch and DDP averages the
    gradients; validation sums are added over ranks and rank 0's result sent to all, so all stop together."""
    config, env = config or ModelConfig(), env or current(options.device)
    tr, va = (Windows(d, options, config.window, env) for d in (train_data, val_data))
    _check_size(tr.count_at_least(MIN_TRAIN_WINDOWS), MIN_TRAIN_WINDOWS, "training", config.window)
    _check_size(va.count_at_least(MIN_VAL_WINDOWS), MIN_VAL_WINDOWS, "validation", config.window)
    torch.manual_seed(options.seed)
    rng = np.random.default_rng(options.seed)
    model = SmartPoser(config)
    if init is not None:
        model.load_state_dict(init.state_dict())
    model.to(env.device)
    net: torch.nn.Module = model
    if env.world_size > 1:
        from torch.nn.parallel import DistributedDataParallel

        net = DistributedDataParallel(model, device_ids=[env.device.index] if env.device.type == "cuda" else None)
    opt = torch.optim.Adam(net.parameters(), lr=options.lr)
    swa = AveragedModel(model) if options.average_from is not None else None

    def validate(m: torch.nn.Module) -> float:
        total, count = all_sum(env, _val_sums(m.eval(), va.validation(), options.imu_only, env.device))
        return from_rank0(env, total / max(count, 1))

    stop, history, report = EarlyStopping(options.patience), [], _Reporter(options, progress, log, env)
    t_start, epoch = time.perf_counter(), -1
    for epoch in report.epochs():
        offset = int(rng.integers(config.window))  # non-overlapping, new phase each epoch
        loss, seen = _train_epoch(net, opt, tr.epoch(offset, rng, [options.seed, epoch]), options.imu_only, env)
        val = validate(model)
        if swa is not None and epoch >= (options.average_from or 0):
            swa.update_parameters(model)
        history.append({"epoch": epoch, "train_loss": loss, "val_mpjpe_span": val, "windows": seen})
        report.epoch(epoch, loss, val)
        if stop.step(epoch, val, model):
            report.say(f"early stop at epoch {epoch}: no validation improvement for {options.patience} epochs")
            break
    seconds = time.perf_counter() - t_start
    if stop.best_state is None:
        raise TrainingDiverged(
            f"training diverged: no epoch of {epoch + 1} had a finite validation error (step size {options.lr:g}; "
            f"try a lower --lr, the paper's is {LEARNING_RATE:g})"
        )
    if swa is not None and int(swa.n_averaged) == 0:
        report.nothing_averaged(epoch)
        swa = None
    best_epoch_val = stop.best
    averaged, mean_val = _averaged(swa, stop, validate)
    report.mean(swa, epoch, mean_val, best_epoch_val, averaged)
    model.load_state_dict(stop.best_state)
    return TrainResult(
        model.cpu().eval(),
        epoch + 1,
        stop.best_epoch,
        stop.best,
        seconds / max(epoch + 1, 1),
        history,
        averaged_epochs=averaged,
        average_val_mpjpe_span=mean_val,
        average_from=options.average_from,
    )


class _Reporter:
    """What a run says: a tqdm bar on a terminal; in a log (CI) a line every 10 epochs says the same."""

    def __init__(self, options: TrainConfig, progress: bool, log: Callable[[str], None], env: DistEnv) -> None:
        from tqdm import tqdm

        self.options = options
        self.bar = tqdm(
            range(options.epochs), disable=None if progress and env.is_main else True, desc="train", unit="epoch"
        )
        self.quiet_log = progress and self.bar.disable
        self.say = log if env.is_main else (lambda _msg: None)

    def epochs(self) -> Iterator[int]:
        return iter(self.bar)

    def epoch(self, epoch: int, loss: float, val: float) -> None:
        cm = val * layout.REPORT_ARM_SPAN_M * 100
        self.bar.set_postfix(loss=f"{loss:.4f}", val_mpjpe_cm=f"{cm:.1f}")
        if self.quiet_log and epoch % 10 == 0:
            self.say(f"epoch {epoch}: train loss {loss:.4f}, validation MPJPE {cm:.2f} cm (1.7 m span)")

    def nothing_averaged(self, epoch: int) -> None:
        self.say(
            f"the run stopped at epoch {epoch}, before --average-from {self.options.average_from}: nothing "
            "averaged, the best epoch kept"
        )

    def mean(self, swa: AveragedModel | None, epoch: int, mean_val: float | None, best: float, averaged: int) -> None:
        if swa is None or mean_val is None:
            return
        cm = layout.REPORT_ARM_SPAN_M * 100
        self.say(
            f"the mean of epochs {self.options.average_from}-{epoch} ({int(swa.n_averaged)}): validation MPJPE "
            f"{mean_val * cm:.2f} cm against the best epoch's {best * cm:.2f}; keeping "
            f"{'the mean' if averaged else 'the best epoch'}"
        )


def save_trained(result: TrainResult, out: Path, meta: dict) -> Path:
    """``best_epoch`` names what the weights are: one epoch's, or (``--average-from``, when the mean won) the mean
    of a range of epochs; ``averaged_epochs`` is how many (0: the best epoch kept) whenever averaging was asked."""
    kept = (
        result.best_epoch
        if not result.averaged_epochs
        else f"the mean of epochs {result.average_from}-{result.epochs - 1}"
    )
    return save_checkpoint(
        result.model,
        out,
        meta=meta
        | {
            "trained": "yes",
            "epochs_run": result.epochs,
            "best_epoch": kept,
            "best_val_mpjpe_cm_at_1p7m": round(result.best_val_mpjpe_span * layout.REPORT_ARM_SPAN_M * 100, 2),
            "seconds_per_epoch": round(result.seconds_per_epoch, 2),
        }
        | ({"averaged_epochs": result.averaged_epochs} if result.average_from is not None else {}),
    )


def run_training(cfg: TrainConfig, log: Callable[[str], None] = logger.info) -> TrainResult:
    """The ``smartposer train`` pipeline: split by wearer, prepare, train, save with the data's provenance.

    ``cfg.data`` is a folder of recordings (20 % of its wearers held out for validation) or None for the
    default mix (``data.default_training_sets``: procedural wearers and motion-capture sessions; ``cfg.mocap``
    False for the procedural wearers alone; ``cfg.val_clips``: validate on these DeepMimic training clips, held
    out of training). ``cfg.from_disk``: read ``data`` one recording at a time through a shuffle buffer of
    ``cfg.buffer`` windows (``windows.FolderWindows``) instead of loading it all. Under torchrun
    (``WORLD_SIZE`` in the environment) every process runs this; they train together (``distributed.setup``)
    and rank 0 alone logs and writes ``cfg.out``. ``cfg.split_seed`` fixes the wearer split, so stages with
    different seeds validate on the same wearers and their scores (and ``smartposer average``'s) compare.
    """
    import time

    from smartposer.export.checkpoint import load_checkpoint
    from smartposer.runtime_ref.files import check_replaceable

    from .data import default_training_sets, load_dir, processed, recording_files, split_by_wearer
    from .windows import split_files_by_wearer

    cfg.check()
    check_replaceable(cfg.out, cfg.force, load_checkpoint, "checkpoint", UsageError)  # before hours of training
    data, out, split, buffer = cfg.data, cfg.out, cfg.wearer_split_seed, cfg.buffer
    torch.set_num_threads(cfg.threads)
    env = setup(cfg.device)
    try:
        if not env.is_main:
            log = lambda _msg: None  # noqa: E731 - one voice in the job's output: rank 0's
        t0 = time.perf_counter()
        W = ModelConfig().window
        if cfg.from_disk:
            assert data is not None  # cfg.check: --from-disk needs --data
            train_files, val_files = split_files_by_wearer(recording_files(data), 0.2, split)
            tr: Source = FolderWindows(train_files, W, buffer, env.rank, env.world_size)
            va: Source = FolderWindows(val_files, W, buffer, env.rank, env.world_size)
            data_note = f"recordings in {data}, streamed (validation: 20% of wearers, seed {split})"
            log(
                f"data: {len(train_files)} training and {len(val_files)} validation recordings, streamed through a "
                f"{buffer}-window shuffle buffer"
            )
        else:
            if data:
                train_recs, val_recs = split_by_wearer(load_dir(data), 0.2, split)
                data_note = f"recordings in {data} (validation: 20% of wearers, seed {split})"
            else:
                train_recs, val_recs, data_note = default_training_sets(mocap=cfg.mocap, val_clips=cfg.val_clips)
            tr, va = processed(train_recs), processed(val_recs)
            log(
                f"data: {len(tr)} training and {len(va)} validation sessions, {sum(len(r.t) for r in tr)} training "
                f"frames, "
                f"prepared in {time.perf_counter() - t0:.1f} s"
            )
        if env.world_size > 1:
            log(f"{env.world_size} processes ({env.device.type}), global batch {cfg.batch_size}")
        init_model = None
        if cfg.init is not None:
            init_model = load_checkpoint(cfg.init).model
        result = train(tr, va, cfg, log=log, init=init_model, env=env)
        command = cfg.command()
        if env.world_size > 1:
            command = (
                f"torchrun --nproc_per_node {env.world_size} -m smartposer.cli {command.removeprefix('smartposer ')}"
            )
        extra = (
            {}
            if env.world_size == 1 and env.device.type == "cpu"
            else {"device": env.device.type, "processes": env.world_size}
        )
        if env.is_main:
            save_trained(
                result,
                out,
                {
                    "command": command,
                    "seed": cfg.seed,
                    "data": data_note,
                    "imu_only": bool(cfg.imu_only),
                    "train_seconds": round(time.perf_counter() - t0, 1),
                }
                | extra,
            )
        result.rank = env.rank
        return result
    finally:
        teardown(env)
