"""The latency benchmark: one streaming step per backend, p50/p99 against the 40 ms budget.

A benchmark, never a test: it prints figures and does not fail because a machine is slow. Run it as
``python -m validation.bench`` (the default checkpoint) or ``smartposer bench [DIR]``.
"""

from __future__ import annotations

import argparse
import os
import platform
from pathlib import Path

import numpy as np

from runtime_ref import SmartPoserRuntime, StreamingPoser
from runtime_ref.synthetic import random_frames

from .timing import BUDGET_MS, Latency, format_table, time_calls


def bench_runtime_ref(runtime: SmartPoserRuntime, frames: np.ndarray, warmup: int) -> Latency:
    stream = StreamingPoser(runtime, 1.7)
    return time_calls("runtime_ref streaming step", stream.push, list(frames), warmup)


def bench_torch_eager(model, frames: np.ndarray, warmup: int) -> Latency:
    """torch eager re-running the whole 125-frame window per frame (what a plain PyTorch app does)."""
    import torch

    window = np.repeat(frames[:1], 125, axis=0)
    buf = torch.as_tensor(window, dtype=torch.float32)[None].clone()

    def step(frame: np.ndarray) -> None:
        buf[0, :-1] = buf[0, 1:].clone()
        buf[0, -1] = torch.as_tensor(frame, dtype=torch.float32)
        with torch.no_grad():
            model(buf)

    return time_calls("torch eager, full window per step", step, list(frames), warmup)


def machine_line() -> str:
    return f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}, numpy {np.__version__}".replace("  ", " ")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m validation.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, default=None, help="checkpoint (default: the shipped one)")
    parser.add_argument("--steps", type=int, default=2000, help="timed steps per backend (default 2000)")
    parser.add_argument("--warmup", type=int, default=200)
    args = parser.parse_args(argv)

    import torch

    from export.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint, to_bundle

    torch.set_num_threads(1)
    ckpt = load_checkpoint(args.checkpoint or DEFAULT_CHECKPOINT)
    runtime = SmartPoserRuntime(to_bundle(ckpt))
    frames = random_frames(np.random.default_rng(0), args.steps + args.warmup)
    rows = [bench_runtime_ref(runtime, frames, args.warmup), bench_torch_eager(ckpt.model, frames, args.warmup)]
    print(f"machine: {machine_line()}; one thread (torch.set_num_threads(1)); budget {BUDGET_MS:.0f} ms per frame")
    print(format_table(rows))
    print(f"runtime_ref vs torch eager, p50 ratio: {rows[0].p50 / rows[1].p50:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
