"""Latency measurement helpers: per-call wall times and their percentiles, against the 25 Hz budget."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from smartposer.runtime_ref import layout

T = TypeVar("T")

BUDGET_MS: float = 1000.0 / layout.RATE_HZ
"""One frame's time at the system rate: 40 ms."""


@dataclass(frozen=True)
class Latency:
    name: str
    samples_ms: np.ndarray

    @property
    def p50(self) -> float:
        return float(np.percentile(self.samples_ms, 50))

    @property
    def p99(self) -> float:
        return float(np.percentile(self.samples_ms, 99))

    @property
    def max(self) -> float:
        return float(self.samples_ms.max())

    def summary(self) -> dict[str, float]:
        return {
            "steps": int(self.samples_ms.size),
            "p50_ms": self.p50,
            "p99_ms": self.p99,
            "max_ms": self.max,
            "p99_over_budget": self.p99 / BUDGET_MS,
        }


def time_calls(name: str, step: Callable[[T], object], inputs: Sequence[T], warmup: int) -> Latency:
    """Call ``step`` on each input; the first ``warmup`` calls are run but not recorded."""
    samples = []
    clock = time.perf_counter
    for k, x in enumerate(inputs):
        t0 = clock()
        step(x)
        dt = clock() - t0
        if k >= warmup:
            samples.append(dt * 1e3)
    return Latency(name, np.asarray(samples))


def format_table(rows: Sequence[Latency]) -> str:
    head = f"{'backend':<34} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} {'p99/40ms':>9}"
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r.name:<34} {r.p50:8.3f} {r.p99:8.3f} {r.max:8.3f} {r.p99 / BUDGET_MS:9.4f}")
    return "\n".join(lines)
