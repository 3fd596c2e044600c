"""Training windows streamed from a folder of recordings, so memory follows a buffer, not the data set.

The in-memory path (``data.windows``) holds every window of every recording; with hours of motion capture
that no longer fits. ``WindowStream`` reads one recording at a time with the project's bounded loader
(``runtime_ref.recording.load_recording``), processes it like the live app does, cuts the same
non-overlapping windows as ``data.windows`` and passes them through a shuffle buffer of ``buffer``
windows: at most that many are held (``peak_held`` counts them), plus the one recording being cut.

Ranks of a torchrun job each read a disjoint share of the files (``rank::world_size`` of the epoch's file
order), so every window of an epoch is seen by exactly one rank.
"""

from __future__ import annotations

import zipfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from smartposer.runtime_ref import layout
from smartposer.runtime_ref.errors import RecordingError
from smartposer.runtime_ref.recording import load_recording

from .config import DEFAULT_BUFFER
from .data import processed, windows

_MAX_WEARER_BYTES = 4096


@dataclass
class Window:
    """One training window in float32 (the dtype the model trains in): features, targets in arm-span units."""

    features: np.ndarray  # (W, 25)
    joints: np.ndarray  # (W, 9)
    distance: np.ndarray  # (W,)
    phone: np.ndarray  # (W, 3); NaN where the recording has no gt_phone_m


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
    from .data import split_keys

    wearer = {f: wearer_of(f) for f in files}
    return split_keys(list(files), lambda f: wearer[f], val_fraction, seed)


@dataclass
class WindowStream:
    """Windows of ``files``, one recording in memory at a time; this rank's share only.

    ``buffer``: how many windows the shuffle buffer holds (the memory bound). ``peak_held``: the most it
    ever held, for tests and logs.
    """

    files: Sequence[Path]
    window: int
    buffer: int = DEFAULT_BUFFER
    rank: int = 0
    world_size: int = 1
    peak_held: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if self.buffer < 1:
            raise RecordingError(f"shuffle buffer of {self.buffer} windows: need at least 1")

    def my_files(self, rng: np.random.Generator | None) -> list[Path]:
        """This rank's files, in the epoch's order: ``rng`` (the same on every rank) permutes all files and
        rank r takes every world_size-th from r; no ``rng``: sorted order."""
        order = list(self.files) if rng is None else [self.files[i] for i in rng.permutation(len(self.files))]
        return order[self.rank :: self.world_size]

    def recording_windows(self, path: Path, offset: int) -> Iterator[Window]:
        """A file's windows, cut exactly as ``data.windows`` cuts them (same starts, same scaling)."""
        rec = processed([load_recording(path)])[0]
        win = windows([rec], self.window, offset)
        del rec
        for k in range(len(win["features"])):
            yield Window(
                win["features"][k].astype(np.float32),
                win["joints"][k].astype(np.float32),
                win["distance"][k].astype(np.float32),
                win["phone"][k].astype(np.float32),
            )

    def stream(self, offset: int = 0, rng: np.random.Generator | None = None) -> Iterator[Window]:
        """One pass over this rank's files. With ``rng``: files in a shuffled order and windows through the
        shuffle buffer (a window waits in it until drawn at random). Without: file order, window order."""
        files = self.my_files(rng)
        if rng is None:
            for path in files:
                yield from self.recording_windows(path, offset)
            return
        held: list[Window] = []
        for path in files:
            for w in self.recording_windows(path, offset):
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
            for _ in self.recording_windows(path, 0):
                seen += 1
                if seen >= n:
                    return seen
        return seen


def stack(batch: Sequence[Window], window: int) -> dict[str, np.ndarray]:
    """A list of windows as the arrays a training step takes (empty: zero-length arrays of the right shape)."""
    if not batch:
        return {
            "features": np.zeros((0, window, layout.N_FEATURES), np.float32),
            "joints": np.zeros((0, window, layout.N_OUTPUTS), np.float32),
            "distance": np.zeros((0, window), np.float32),
            "phone": np.zeros((0, window, 3), np.float32),
        }
    return {
        "features": np.stack([w.features for w in batch]),
        "joints": np.stack([w.joints for w in batch]),
        "distance": np.stack([w.distance for w in batch]),
        "phone": np.stack([w.phone for w in batch]),
    }
