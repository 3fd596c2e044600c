"""Training windows through ``torch.utils.data``: a ``Dataset`` of recordings in memory, an ``IterableDataset``
of a folder of recordings streamed one at a time, and the batch sampler that shards every global batch over
the ranks of a torchrun job.

Both datasets cut the same non-overlapping 125-frame windows (``data.windows``) at the epoch's offset, so a
new phase each epoch reaches the model either way. Why a batch sampler of our own rather than
``DistributedSampler``: that one pads the epoch with repeated windows and gives each rank a batch of its own,
so N processes train other weights than one; ``GlobalBatchShards`` splits each global batch as
``np.array_split`` does, and N processes train the weights one process trains (tests check it with torchrun).

The folder dataset holds at most ``buffer`` windows (its shuffle buffer) plus the recording being cut; each
rank reads ``rank::world_size`` of the epoch's file order and each ``DataLoader`` worker a share of that.
"""

from __future__ import annotations

import zipfile
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, IterableDataset, Sampler, get_worker_info

from smartposer.runtime_ref import layout
from smartposer.runtime_ref.errors import RecordingError
from smartposer.runtime_ref.recording import load_recording
from smartposer.runtime_ref.recording_pipeline import ProcessedRecording

from .data import processed, split_keys, windows

#: a batch as the model trains on it: features (B, W, 25), joints (B, W, 9), distance (B, W), phone (B, W, 3)
Batch = dict[str, torch.Tensor]
KEYS = ("features", "joints", "distance", "phone")
_MAX_WEARER_BYTES = 4096


def _float32(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {k: np.ascontiguousarray(arrays[k], dtype=np.float32) for k in KEYS}


def empty(window: int) -> dict[str, np.ndarray]:
    """Zero windows of the right shapes (a rank with nothing in a global batch still steps with DDP)."""
    return {
        "features": np.zeros((0, window, layout.N_FEATURES), np.float32),
        "joints": np.zeros((0, window, layout.N_OUTPUTS), np.float32),
        "distance": np.zeros((0, window), np.float32),
        "phone": np.zeros((0, window, 3), np.float32),
    }


def to_batch(arrays: dict[str, np.ndarray] | list[dict[str, np.ndarray]]) -> Batch:
    """The ``collate_fn`` of both datasets: stacked windows (or a list of single windows) as tensors."""
    if isinstance(arrays, list):
        arrays = {k: np.stack([a[k] for a in arrays]) for k in KEYS} if arrays else empty(0)
    return {k: torch.from_numpy(np.asarray(v, dtype=np.float32)) for k, v in arrays.items()}


class RecordingWindows(Dataset):
    """The windows of processed recordings held in memory; ``set_offset`` cuts them at an epoch's phase."""

    def __init__(self, recs: list[ProcessedRecording], window: int) -> None:
        self.recs, self.window = recs, window
        self.set_offset(0)

    def set_offset(self, offset: int) -> None:
        self.arrays = _float32(windows(self.recs, self.window, offset))

    def __len__(self) -> int:
        return len(self.arrays["features"])

    def __getitem__(self, i: int) -> dict[str, np.ndarray]:
        return {k: v[i] for k, v in self.arrays.items()}

    def __getitems__(self, idx: list[int]) -> dict[str, np.ndarray]:
        """A whole batch with one fancy index per array (the ``DataLoader`` fetcher calls this)."""
        return {k: v[idx] for k, v in self.arrays.items()}


class GlobalBatchShards(Sampler[list[int]]):
    """Global batches of ``batch_size`` windows in the epoch's ``order``; each rank takes its
    ``np.array_split`` share, so the ranks together see each global batch once, whatever the world size.
    ``global_sizes`` gives each batch's global size (the loss of a share is weighted by its part of it)."""

    def __init__(self, n: int, batch_size: int, rank: int = 0, world_size: int = 1) -> None:
        self.order: np.ndarray = np.arange(n)
        self.batch_size, self.rank, self.world_size = batch_size, rank, world_size

    def __iter__(self) -> Iterator[list[int]]:
        for start in range(0, len(self.order), self.batch_size):
            b = self.order[start : start + self.batch_size]
            yield (b if self.world_size == 1 else np.array_split(b, self.world_size)[self.rank]).tolist()

    def __len__(self) -> int:
        return -(-len(self.order) // self.batch_size)

    def global_sizes(self) -> list[int]:
        n = len(self.order)
        return [min(self.batch_size, n - s) for s in range(0, n, self.batch_size)]


def wearer_of(path: Path) -> str:
    """A recording's wearer id without loading its streams: only the small ``wearer`` member is read (a
    declared size above a few KB is refused, like ``read_npz`` refuses oversized archives). No member: the
    path, as ``Recording.source`` is (``data.split_by_wearer`` uses ``wearer or source``)."""
    where = str(path)
    if path.is_symlink() or not path.is_file():
        raise RecordingError(f"{where}: recording is not a regular file")
    try:
        with zipfile.ZipFile(path) as zf:
            info = next((i for i in zf.infolist() if i.filename == "wearer.npy"), None)
            if info is None:
                return where
            if info.file_size > _MAX_WEARER_BYTES:
                raise RecordingError(f"{where}: array 'wearer' declares {info.file_size} bytes; refused")
        with np.load(path, allow_pickle=False) as npz:
            return str(npz["wearer"]) or where
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise RecordingError(
            f"{where}: not a readable recording (.npz, truncated, corrupt or pickled?): {exc}"
        ) from None


def split_files_by_wearer(files: Sequence[Path], val_fraction: float, seed: int) -> tuple[list[Path], list[Path]]:
    """``data.split_by_wearer`` for files: the same wearers go to validation for the same seed."""
    wearer = {f: wearer_of(f) for f in files}
    return split_keys(list(files), lambda f: wearer[f], val_fraction, seed)


class FolderWindows(IterableDataset):
    """Windows of recording ``files``, one recording in memory at a time; this rank's (and worker's) share.

    ``set_epoch(offset, seed)``: the epoch's phase and shuffle (``seed`` None: file order, no buffer).
    ``buffer``: how many windows the shuffle buffer holds (the memory bound); ``peak_held`` the most it held.
    """

    def __init__(self, files: Sequence[Path], window: int, buffer: int, rank: int = 0, world_size: int = 1) -> None:
        if buffer < 1:
            raise RecordingError(f"shuffle buffer of {buffer} windows: need at least 1")
        self.files, self.window, self.buffer = list(files), window, buffer
        self.rank, self.world_size = rank, world_size
        self.offset = 0
        self.seed: int | list[int] | None = None
        self.peak_held = 0

    def set_epoch(self, offset: int, seed: int | list[int] | None) -> None:
        self.offset, self.seed = offset, seed

    def my_files(self) -> list[Path]:
        """This rank's files in the epoch's order (the same permutation on every rank), then this worker's."""
        rng = None if self.seed is None else np.random.default_rng(self.seed)
        order = self.files if rng is None else [self.files[i] for i in rng.permutation(len(self.files))]
        mine = order[self.rank :: self.world_size]
        worker = get_worker_info()
        return mine if worker is None else mine[worker.id :: worker.num_workers]

    def recording_windows(self, path: Path) -> Iterator[dict[str, np.ndarray]]:
        """A file's windows, cut exactly as ``data.windows`` cuts them (same starts, same scaling)."""
        win = _float32(windows(processed([load_recording(path)]), self.window, self.offset))
        for k in range(len(win["features"])):
            yield {key: v[k] for key, v in win.items()}

    def __iter__(self) -> Iterator[dict[str, np.ndarray]]:
        files = self.my_files()
        if self.seed is None:
            for path in files:
                yield from self.recording_windows(path)
            return
        worker = get_worker_info()
        rng = np.random.default_rng([*np.atleast_1d(self.seed), self.rank, 0 if worker is None else worker.id])
        held: list[dict[str, np.ndarray]] = []
        for path in files:
            for w in self.recording_windows(path):
                if len(held) < self.buffer:
                    held.append(w)
                    self.peak_held = max(self.peak_held, len(held))
                    continue
                k = int(rng.integers(self.buffer))
                out, held[k] = held[k], w
                yield out
        for k in rng.permutation(len(held)):
            yield held[k]

    def count_at_least(self, n: int) -> int:
        """Windows over all files (every rank's), reading only until ``n`` are found: the too-small check
        costs one or two recordings on a big data set."""
        seen = 0
        for path in self.files:
            for _ in self.recording_windows(path):
                seen += 1
                if seen >= n:
                    return seen
        return seen


def memory_loader(ds: RecordingWindows, sampler: GlobalBatchShards, workers: int = 0) -> DataLoader:
    return DataLoader(ds, batch_sampler=sampler, collate_fn=to_batch, num_workers=workers)


def folder_loader(ds: FolderWindows, batch_size: int, workers: int = 0) -> DataLoader:
    return DataLoader(ds, batch_size=batch_size, collate_fn=to_batch, num_workers=workers)
