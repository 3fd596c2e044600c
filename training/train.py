"""End-to-end training as the paper does it: corrector MSE (against the true distance) + pose MPJPE, Adam at
3e-4, non-overlapping 125-frame windows; seeded, with early stopping on held-out wearers.

``imu_only`` is the paper's ablation: the distance input is zeroed and the corrector loss dropped.
"""

from __future__ import annotations

import itertools
import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from smartposer.export.checkpoint import save_checkpoint
from smartposer.export.model import SmartPoser
from smartposer.runtime_ref import layout
from smartposer.runtime_ref.config import ModelConfig
from smartposer.runtime_ref.errors import DatasetTooSmall, TrainingDiverged, UsageError
from smartposer.runtime_ref.recording_pipeline import ProcessedRecording

from .config import LEARNING_RATE, TrainConfig
from .data import windows
from .distance_mark import MARK_SHIFT, DistanceMark
from .distributed import DistEnv, all_sum, current, from_rank0, setup, shard_sizes, teardown
from .folder_windows import WindowStream, stack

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


def geometry_error(pred: torch.Tensor, target: torch.Tensor, phone: torch.Tensor) -> torch.Tensor:
    """Mean absolute error of the predicted wrist's distance to the phone against the true wrist's (arm-span
    units), over the frames whose phone position is known (``phone`` (..., 3), NaN where not; 0 if none is).

    Why a loss of its own: the wrist-phone distance is the one thing the UWB reading measures, a fact of
    geometry that holds on any motion; the pose loss spreads the wrist's error over every direction, so the
    network can do well on the simulator's motions while placing the wrist off the sphere the distance
    draws about the phone."""
    known = torch.isfinite(phone).all(-1)
    anchor = torch.where(known[..., None], phone, torch.zeros_like(phone))
    got = (pred[..., 6:9] - anchor).norm(dim=-1)
    want = (target[..., 6:9] - anchor).norm(dim=-1)
    err = torch.where(known, (got - want).abs(), torch.zeros_like(got))
    return err.sum() / known.sum().clamp(min=1)


def _inputs(x: torch.Tensor, imu_only: bool) -> torch.Tensor:
    if imu_only:
        x = x.clone()
        x[..., 0] = 0.0
    return x


def _check_size(n: int, need: int, what: str, W: int) -> None:
    """Refuse a split too small to train or to stop early on, saying how much recording it takes: the
    in-memory path counts all windows, the streamed one only until ``need`` (``WindowStream.count_at_least``)."""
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


#: a batch as one rank trains on it: (its arrays, how many windows the whole global batch has)
Shard = tuple[dict[str, np.ndarray], int]


def _memory_shards(data: dict[str, np.ndarray], order: np.ndarray, batch_size: int, env: DistEnv) -> Iterator[Shard]:
    """Global batches of ``batch_size`` in ``order``; each rank takes its ``np.array_split`` share, so the
    ranks together see each global batch once, whatever the world size."""
    for start in range(0, len(order), batch_size):
        b = order[start : start + batch_size]
        mine = b if env.world_size == 1 else np.array_split(b, env.world_size)[env.rank]
        yield {k: v[mine] for k, v in data.items()}, len(b)


def _stream_shards(
    stream: WindowStream, offset: int, rng: np.random.Generator, batch_size: int, env: DistEnv
) -> Iterator[Shard]:
    """Each rank batches its own files' windows, ``shard_sizes(batch_size)[rank]`` at a time; the global
    batch size is their sum over ranks (one small all-reduce a step). Ranks whose files ran out send empty
    shards until every rank has, so all take the same number of steps (DDP needs every rank in each)."""
    mine = shard_sizes(batch_size, env.world_size)[env.rank]
    it = stream.stream(offset, rng)
    while True:
        local = list(itertools.islice(it, mine))
        n = int(all_sum(env, [len(local)])[0])
        if n == 0:
            return
        yield stack(local, stream.window), n


def _chunks(it: Iterator, n: int) -> Iterator[list]:
    """Consecutive lists of ``n`` items (the last one shorter): validation in batches, memory bounded."""
    while chunk := list(itertools.islice(it, n)):
        yield chunk


def _to(device: torch.device, a: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(a, dtype=torch.float32).to(device)


def _val_sums(
    model: SmartPoser, batches: Iterator[dict[str, np.ndarray]], imu_only: bool, device: torch.device
) -> tuple[float, float]:
    """(sum of per-joint errors, number of them) over ``batches``: partial sums add up over ranks."""
    total, count = 0.0, 0
    with torch.no_grad():
        for b in batches:
            if len(b["features"]) == 0:
                continue
            pj = model(_inputs(_to(device, b["features"]), imu_only))[0]
            j = _to(device, b["joints"])
            err = (pj.reshape(*pj.shape[:-1], layout.N_JOINTS, 3) - j.reshape(*j.shape[:-1], layout.N_JOINTS, 3)).norm(
                dim=-1
            )
            total += float(err.double().sum())
            count += err.numel()
    return total, count


def validation_mpjpe(model: SmartPoser, recs: list[ProcessedRecording], imu_only: bool, batch_size: int = 256) -> float:
    """The validation error ``train`` selects epochs by (MPJPE in arm-span units over the non-overlapping windows
    at offset 0), for a model trained elsewhere: checkpoints compared on the same recordings as training did."""
    data = windows(recs, model.config.window)
    n = len(data["features"])
    batches = ({k: v[i : i + batch_size] for k, v in data.items()} for i in range(0, n, batch_size))
    total, count = _val_sums(model.eval(), batches, imu_only, torch.device("cpu"))
    return total / max(count, 1)


def train(
    train_recs: list[ProcessedRecording] | WindowStream,
    val_recs: list[ProcessedRecording] | WindowStream,
    options: TrainConfig = TrainConfig(epochs=60, patience=12),
    config: ModelConfig | None = None,
    progress: bool = True,
    log: Callable[[str], None] = logger.info,
    init: SmartPoser | None = None,
    device: str | torch.device = "cpu",
    env: DistEnv | None = None,
    keep_init: bool = False,
) -> TrainResult:
    """``options`` (``TrainConfig``) gives epochs, patience, seed, batch size, step size (``lr``), the IMU-only
    objective and ``average_from``; ``config`` the model's sizes. Adam at the paper's learning rate on
    non-overlapping windows (a new phase each epoch), early stopping on validation MPJPE; the best epoch's
    weights are returned, on the CPU. ``init``: start from these weights (continue a run whose validation error
    was still falling) instead of a fresh initialisation. ``lr``: Adam's step size (the paper's 3e-4 by default;
    a lower one for a last stage that settles a continued run).
    ``average_from``: also keep the running mean of the weights after every epoch from this one on (stochastic
    weight averaging, Izmailov et al. 2018: at a constant step size the epochs scatter around a minimum that
    their mean sits nearer); at the end the mean is validated like an epoch and returned if it beats the best
    epoch, which is returned otherwise.

    ``train_recs``/``val_recs``: processed recordings (all windows in memory) or ``WindowStream``s (one
    recording at a time through a shuffle buffer). ``device``: where the model, batches and validation run
    (``env``'s when given).
    ``keep_init``: ``init`` validated before the first epoch counts as an epoch, so it is returned if no
    epoch beats it (a model that learns a new input keeps what it had unless the input helps).
    ``distance_dropout`` (options): this share of each epoch's windows, drawn afresh, reach the pose network
    with the distance zeroed (``SmartPoser.forward``'s ``distance_keep``); the corrector's loss counts them all.
    ``distance_mark`` (options): the dropped windows also reach the pose network marked as dropped
    (``distance_mark.DistanceMark``: a learnt shift of its first-layer biases, carried from ``init`` to the
    returned model's ``MARK_SHIFT`` attribute); the model returned is the plain one, for a distance that is there.
    ``geometry_loss`` (options): the weight of ``geometry_error`` in the loss (both objectives: the IMU-only
    ablation is trained on the same loss, so the two differ only in the distance input).
    ``env``: this process's rank in a torchrun job (default: ``distributed.current``, one process unless a
    process group is joined). With several ranks, each trains on its share of every global batch of
    ``batch_size`` and DDP averages the gradients; each share's loss is weighted by its part of the global
    batch, so the average is the global batch's mean, as one process computes it (also for the last,
    smaller batch, and for a rank whose share is empty). Validation sums are added over ranks and rank 0's
    result is sent to all, so every rank stops at the same epoch.
    """
    epochs, seed, batch_size, patience = options.epochs, options.seed, options.batch_size, options.patience
    imu_only, lr, average_from = options.imu_only, options.lr, options.average_from
    if options.distance_dropout and imu_only:
        raise UsageError("distance dropout drops the distance of a UWB+IMU model: not with the IMU-only objective")
    config = config or ModelConfig()
    env = env or current(device)
    device = env.device
    W = config.window
    streaming = isinstance(train_recs, WindowStream)
    if streaming:
        if not isinstance(val_recs, WindowStream):
            raise TypeError("streamed training takes a WindowStream for validation too")
        _check_size(train_recs.count_at_least(MIN_TRAIN_WINDOWS), MIN_TRAIN_WINDOWS, "training", W)
        _check_size(val_recs.count_at_least(MIN_VAL_WINDOWS), MIN_VAL_WINDOWS, "validation", W)
    else:
        val = windows(val_recs, W)
        _check_size(len(windows(train_recs, W)["features"]), MIN_TRAIN_WINDOWS, "training", W)
        _check_size(len(val["features"]), MIN_VAL_WINDOWS, "validation", W)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = SmartPoser(config)
    if init is not None:
        model.load_state_dict(init.state_dict())
    model.to(device)
    net: torch.nn.Module = model
    marked: DistanceMark | None = None
    if options.distance_mark:
        marked = DistanceMark(model, getattr(init, MARK_SHIFT, None)).to(device)
        net = marked
    if env.world_size > 1:
        from torch.nn.parallel import DistributedDataParallel

        net = DistributedDataParallel(net, device_ids=[device.index] if device.type == "cuda" else None)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    dropout = options.distance_dropout
    geometry = options.geometry_loss
    # its own stream, drawn only when asked: a run without dropout draws exactly what it did before
    drop_rng = np.random.default_rng([seed, 0xD15]) if dropout else None
    if not streaming:
        vx = _inputs(_to(device, val["features"]), imu_only)
        vj = _to(device, val["joints"])

    def validate(m: SmartPoser) -> float:
        m.eval()
        if streaming or env.world_size > 1:
            if streaming:
                vb = (stack(c, W) for c in _chunks(val_recs.stream(0), batch_size))
            else:
                mine = np.array_split(np.arange(len(val["features"])), env.world_size)[env.rank]
                vb = iter([{k: v[mine] for k, v in val.items()}])
            total, count = all_sum(env, _val_sums(m, vb, imu_only, device))
            return from_rank0(env, total / max(count, 1))
        with torch.no_grad():
            return float(mpjpe(m(vx)[0], vj))

    mean_state: dict[str, torch.Tensor] | None = None
    n_mean = 0
    best, best_state, best_epoch, stale = float("inf"), None, -1, 0
    best_shift = None
    history = []
    t_start = time.perf_counter()
    from tqdm import tqdm

    # tqdm draws a bar on a terminal; in a log (CI) it is off and a line every 10 epochs says the same
    bar = tqdm(range(epochs), disable=None if progress and env.is_main else True, desc="train", unit="epoch")
    quiet_log = progress and bar.disable
    say = log if env.is_main else (lambda _msg: None)
    if keep_init and init is not None and np.isfinite(start := validate(model)):
        best, best_state = start, {k: v.detach().clone() for k, v in model.state_dict().items()}
        say(f"the start validates at {start * layout.REPORT_ARM_SPAN_M * 100:.2f} cm (1.7 m span)")
    epoch = -1
    for epoch in bar:
        offset = int(rng.integers(W))  # non-overlapping, new phase each epoch
        if streaming:
            shards = _stream_shards(train_recs, offset, np.random.default_rng([seed, epoch]), batch_size, env)
        else:
            data = windows(train_recs, W, offset=offset)
            shards = _memory_shards(data, rng.permutation(len(data["features"])), batch_size, env)
        net.train()
        losses, seen = [], 0
        for part, n_global in shards:
            seen += n_global
            share = len(part["features"]) / n_global
            if share == 0:  # a rank with nothing in this batch still takes part in DDP's all-reduce
                part = {k: np.zeros((1, *v.shape[1:]), np.float32) for k, v in part.items()}
            x = _inputs(_to(device, part["features"]), imu_only)
            j = _to(device, part["joints"])
            d = _to(device, part["distance"])
            keep = None
            if drop_rng is not None:
                kept = drop_rng.random(len(x)) >= dropout
                keep = torch.as_tensor(kept, dtype=x.dtype, device=device)[:, None, None]
            pj, pd = net(x, keep)
            loss = mpjpe(pj, j) + (0.0 if imu_only else torch.mean((pd - d) ** 2))
            if geometry:
                loss = loss + geometry * geometry_error(pj, j, _to(device, part["phone"]))
            if env.world_size > 1:  # DDP divides the summed gradients by world_size: undo it, weight by share
                loss = loss * (share * env.world_size)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss))
        if env.world_size > 1:  # each batch's global mean loss: the weighted shares summed over ranks
            losses = [v / env.world_size for v in all_sum(env, losses)]
        val_mpjpe = validate(model)
        if average_from is not None and epoch >= average_from:
            n_mean += 1
            state = model.state_dict()
            if mean_state is None:
                mean_state = {k: v.detach().double().clone() for k, v in state.items()}
            else:
                for k, v in state.items():
                    mean_state[k] += (v.detach().double() - mean_state[k]) / n_mean
        history.append(
            {"epoch": epoch, "train_loss": float(np.mean(losses)), "val_mpjpe_span": val_mpjpe, "windows": seen}
        )
        bar.set_postfix(loss=f"{np.mean(losses):.4f}", val_mpjpe_cm=f"{val_mpjpe * layout.REPORT_ARM_SPAN_M * 100:.1f}")
        if quiet_log and epoch % 10 == 0:
            say(
                f"epoch {epoch}: train loss {np.mean(losses):.4f}, validation MPJPE "
                f"{val_mpjpe * layout.REPORT_ARM_SPAN_M * 100:.2f} cm (1.7 m span)"
            )
        if val_mpjpe < best - 1e-5:
            best, best_epoch, stale = val_mpjpe, epoch, 0
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
            best_shift = marked.shifts() if marked is not None else None
        else:
            stale += 1
            if stale >= patience:
                say(f"early stop at epoch {epoch}: no validation improvement for {patience} epochs")
                break
    seconds = time.perf_counter() - t_start
    if best_state is None:
        raise TrainingDiverged(
            f"training diverged: no epoch of {epoch + 1} had a finite validation error (step size {lr:g}; "
            f"try a lower --lr, the paper's is {LEARNING_RATE:g})"
        )
    averaged, mean_val = 0, None
    if average_from is not None and mean_state is None:
        say(
            f"the run stopped at epoch {epoch}, before --average-from {average_from}: nothing averaged, the best "
            f"epoch kept"
        )
    if mean_state is not None:
        model.load_state_dict({k: v.to(best_state[k].dtype) for k, v in mean_state.items()})
        mean_val = validate(model)
        say(
            f"the mean of epochs {average_from}-{epoch} ({n_mean}): validation MPJPE "
            f"{mean_val * layout.REPORT_ARM_SPAN_M * 100:.2f} cm "
            f"against the best epoch's {best * layout.REPORT_ARM_SPAN_M * 100:.2f}; keeping "
            f"{'the mean' if mean_val < best else 'the best epoch'}"
        )
        if mean_val < best:
            best, averaged = mean_val, n_mean
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    model.load_state_dict(best_state)
    model.cpu()
    if marked is not None:  # the kept epoch's shift, for the next stage (the mean of epochs keeps the last one's)
        shift = best_shift if best_shift is not None and not averaged else marked.shifts()
        setattr(model, MARK_SHIFT, tuple(t.cpu() for t in shift))
    return TrainResult(
        model.eval(),
        epoch + 1,
        best_epoch,
        best,
        seconds / max(epoch + 1, 1),
        history,
        averaged_epochs=averaged,
        average_val_mpjpe_span=mean_val,
        average_from=average_from,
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
    ``cfg.buffer`` windows (``folder_windows.WindowStream``) instead of loading it all. Under torchrun
    (``WORLD_SIZE`` in the environment) every process runs this; they train together (``distributed.setup``)
    and rank 0 alone logs and writes ``cfg.out``. ``cfg.split_seed`` fixes the wearer split, so stages with
    different seeds validate on the same wearers and their scores (and ``smartposer average``'s) compare.
    """
    import time

    from smartposer.export.checkpoint import load_checkpoint
    from smartposer.runtime_ref.files import check_replaceable

    from .data import default_training_sets, load_dir, processed, recording_files, split_by_wearer
    from .folder_windows import split_files_by_wearer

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
            tr = WindowStream(train_files, W, buffer, env.rank, env.world_size)
            va = WindowStream(val_files, W, buffer, env.rank, env.world_size)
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
