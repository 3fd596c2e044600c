"""``TrainConfig``: every option of a training run in one object, checked once, named in the checkpoint.

``smartposer train`` builds one from its arguments; ``train`` reads the optimisation fields, ``run_training``
the data and output fields. ``command()`` writes the equivalent command line into the checkpoint's provenance.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from smartposer.runtime_ref.errors import UsageError

#: the paper's Adam step size
LEARNING_RATE = 3e-4
MAX_LEARNING_RATE = 0.1  # over 300x the paper's step: a typo, refused before the data is made
#: default shuffle buffer of ``--from-disk``: 2,048 windows of 125 frames (about 2.8 hours, ~36 MB in float32)
DEFAULT_BUFFER = 2048
MAX_EPOCHS = 100_000
MAX_BUFFER = 1_000_000
MAX_BATCH = 65_536
MAX_THREADS = 256
MAX_WORKERS = 64


@dataclass(frozen=True)
class TrainConfig:
    """One training run (defaults: ``smartposer train``'s)."""

    data: Path | None = None
    """A folder of recordings (20 % of its wearers validate), or None for the default mix."""
    out: Path = Path("smartposer.pt")
    epochs: int = 200
    patience: int = 25
    """Early stopping: epochs without a validation improvement."""
    seed: int = 0
    imu_only: bool = False
    """The paper's ablation: no distance input, no corrector loss."""
    threads: int = 2
    mocap: bool = True
    """With the default mix: include the motion-capture sessions (False: procedural wearers alone)."""
    init: Path | None = None
    device: str = "cpu"
    from_disk: bool = False
    """Read ``data`` one recording at a time through a shuffle buffer of ``buffer`` windows."""
    batch_size: int = 32
    buffer: int = DEFAULT_BUFFER
    force: bool = False
    val_clips: tuple[str, ...] = ()
    lr: float = LEARNING_RATE
    average_from: int | None = None
    """Also average every epoch's weights from this one on; keep the mean if it validates better."""
    split_seed: int | None = None
    """The seed of ``data``'s wearer split (default ``seed``)."""
    workers: int = 0
    """``DataLoader`` worker processes that cut (and, with ``from_disk``, read) windows beside training."""

    @property
    def wearer_split_seed(self) -> int:
        return self.seed if self.split_seed is None else self.split_seed

    def check(self) -> TrainConfig:
        """Refuse options that cannot work, before any data is made (a usage error, exit 2)."""
        for name, value, hi in (
            ("epochs", self.epochs, MAX_EPOCHS),
            ("threads", self.threads, MAX_THREADS),
            ("batch-size", self.batch_size, MAX_BATCH),
            ("buffer", self.buffer, MAX_BUFFER),
        ):
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= hi:
                raise UsageError(f"--{name} {value}: needs to be a whole number from 1 to {hi:,}")
        if isinstance(self.patience, bool) or not isinstance(self.patience, int) or self.patience < 0:
            raise UsageError(f"--patience {self.patience}: needs to be 0 or more")
        if self.average_from is not None and not 0 <= self.average_from < self.epochs:
            raise UsageError(
                f"--average-from {self.average_from}: needs to be an epoch from 0 to --epochs - 1 ({self.epochs - 1})"
            )
        if not 0 < self.lr <= MAX_LEARNING_RATE:
            raise UsageError(f"--lr {self.lr}: needs to be above 0 and at most {MAX_LEARNING_RATE}")
        if self.from_disk and not self.data:
            raise UsageError("--from-disk reads a folder of recordings: pass --data DIR")
        if self.split_seed is not None and not self.data:
            raise UsageError("--split-seed draws the wearer split of --data DIR; the default mix's split is fixed")
        if self.val_clips and self.data:
            raise UsageError("--val-clips chooses among the default mix's DeepMimic clips: not with --data")
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or not 0 <= self.workers <= MAX_WORKERS:
            raise UsageError(f"--workers {self.workers}: needs to be a whole number from 0 to {MAX_WORKERS}")
        if self.device not in ("auto", "cpu", "cuda"):
            raise UsageError(f"--device {self.device}: choose auto, cpu or cuda")
        return self

    def command(self) -> str:
        """The ``smartposer train`` line that repeats this run (recorded in the checkpoint)."""
        parts = [
            f"--data {self.data}" if self.data else "",
            f"--epochs {self.epochs}",
            f"--patience {self.patience}",
            f"--seed {self.seed}",
            "--imu-only" if self.imu_only else "",
            "" if self.mocap or self.data else "--procedural-only",
            f"--init {self.init}" if self.init else "",
            f"--val-clips {','.join(self.val_clips)}" if self.val_clips else "",
            f"--batch-size {self.batch_size}" if self.batch_size != 32 else "",
            f"--lr {self.lr!r}" if self.lr != LEARNING_RATE else "",
            f"--average-from {self.average_from}" if self.average_from is not None else "",
            f"--split-seed {self.split_seed}" if self.split_seed is not None else "",
            f"--from-disk --buffer {self.buffer}" if self.from_disk else "",
            f"--workers {self.workers}" if self.workers else "",
        ]
        return "smartposer train " + " ".join(x for x in parts if x)
