"""Where training runs: one device per process, and several processes under ``torchrun``.

``torchrun --nproc_per_node N -m smartposer.cli train ...`` starts N copies of the command with ``RANK``,
``WORLD_SIZE``, ``LOCAL_RANK`` and the rendezvous address in the environment; ``setup`` sees them and joins
the process group (gloo on CPU, nccl on CUDA). Without them training is one process and nothing here talks
to anyone, so the single-process path stays exactly what it was.

The collectives below are the only ones training needs besides DDP's own gradient averaging: a sum of a
few numbers (batch sizes, losses, validation errors) and rank 0's value sent to all, so that decisions
such as early stopping are taken from one number on every rank.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from smartposer.runtime_ref.errors import UsageError

DEVICES = ("auto", "cpu", "cuda")


@dataclass(frozen=True)
class DistEnv:
    """This process's place in the run: ``rank`` of ``world_size`` processes, on ``device``."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    device: torch.device = torch.device("cpu")
    #: True when ``setup`` joined a process group (and ``teardown`` must leave it)
    owns_group: bool = False

    @property
    def is_main(self) -> bool:
        """Rank 0: the one that logs and writes the checkpoint."""
        return self.rank == 0


def resolve_device(name: str | torch.device, local_rank: int = 0) -> torch.device:
    """``auto`` -> CUDA when this torch sees a GPU, else CPU; ``cuda`` without one is a usage error (exit 2),
    said before any data is read, instead of a torch traceback in the first batch."""
    if isinstance(name, torch.device):
        return name
    if name not in DEVICES:
        raise UsageError(f"--device {name}: choose one of {', '.join(DEVICES)}")
    has_cuda = torch.cuda.is_available()
    if name == "cuda" and not has_cuda:
        raise UsageError(
            f"--device cuda: this torch ({torch.__version__}) sees no CUDA device; use --device cpu or auto"
        )
    if name == "cpu" or not has_cuda:
        return torch.device("cpu")
    return torch.device("cuda", local_rank)


def _env_int(name: str, default: int) -> int:
    value = os.environ.get(name, "")
    try:
        return int(value) if value else default
    except ValueError:
        raise UsageError(f"environment {name}={value!r}: not an integer (set by torchrun)") from None


def setup(device: str | torch.device = "cpu") -> DistEnv:
    """This process's ``DistEnv``; under torchrun (``WORLD_SIZE`` > 1) also joins the process group."""
    world = _env_int("WORLD_SIZE", 1)
    rank, local_rank = _env_int("RANK", 0), _env_int("LOCAL_RANK", 0)
    dev = resolve_device(device, local_rank)
    if world <= 1:
        return DistEnv(device=dev)
    import torch.distributed as dist

    if dev.type == "cuda":
        torch.cuda.set_device(dev)
    owns = not dist.is_initialized()
    if owns:
        dist.init_process_group(backend="nccl" if dev.type == "cuda" else "gloo", init_method="env://")
    return DistEnv(rank=rank, world_size=world, local_rank=local_rank, device=dev, owns_group=owns)


def teardown(env: DistEnv) -> None:
    """Leave the process group ``setup`` joined (a no-op for one process)."""
    if env.owns_group:
        import torch.distributed as dist

        dist.destroy_process_group()


def current(device: str | torch.device = "cpu") -> DistEnv:
    """The ``DistEnv`` of an already joined process group (a caller such as a test spawned the processes
    and called ``init_process_group`` itself), or one process."""
    import torch.distributed as dist

    if not (dist.is_available() and dist.is_initialized()) or dist.get_world_size() == 1:
        return DistEnv(device=resolve_device(device))
    local = _env_int("LOCAL_RANK", dist.get_rank())
    return DistEnv(
        rank=dist.get_rank(), world_size=dist.get_world_size(), local_rank=local, device=resolve_device(device, local)
    )


def _comm_device(env: DistEnv) -> torch.device:
    # nccl reduces CUDA tensors only; gloo CPU ones
    return env.device if env.device.type == "cuda" else torch.device("cpu")


def all_sum(env: DistEnv, values: Sequence[float]) -> list[float]:
    """Element-wise sum over ranks, in float64 (sizes and loss sums stay exact enough to compare runs)."""
    if env.world_size == 1:
        return [float(v) for v in values]
    import torch.distributed as dist

    t = torch.tensor(list(values), dtype=torch.float64, device=_comm_device(env))
    dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return t.cpu().tolist()


def from_rank0(env: DistEnv, value: float) -> float:
    """Rank 0's ``value`` on every rank: the one number every rank's decision is taken from."""
    if env.world_size == 1:
        return float(value)
    import torch.distributed as dist

    t = torch.tensor([value], dtype=torch.float64, device=_comm_device(env))
    dist.broadcast(t, src=0)
    return float(t.item())


def shard_sizes(n: int, world_size: int) -> list[int]:
    """How ``n`` items split over ranks: sizes differ by at most one, the larger first (``np.array_split``)."""
    base, extra = divmod(n, world_size)
    return [base + (r < extra) for r in range(world_size)]
