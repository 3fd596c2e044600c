"""Numeric options, checked at the command line: every number a command takes has a range, and one outside
it (``inf``, ``nan``, ``1e9``, a negative seed) is a usage error naming the option, before any work."""

from __future__ import annotations

import math

from smartposer.runtime_ref.errors import UsageError

#: the longest simulated session any command makes (an hour at 25 Hz: 90 000 frames)
MAX_SIM_SECONDS = 3600.0
#: the most simulated wearers one command makes
MAX_WEARERS = 1000
#: seeds are numpy ``default_rng`` seeds: non-negative, and seed + wearers within 32 bits
MAX_SEED = 2**32 - 1 - MAX_WEARERS


def check_range(value: float, option: str, lo: float, hi: float, *, lo_open: bool = False, unit: str = "") -> float:
    """``value`` finite and within [lo, hi] (``lo_open``: above lo), else a ``UsageError`` naming ``option``."""
    above = value > lo if lo_open else value >= lo
    if not (math.isfinite(value) and above and value <= hi):
        low = f"more than {lo:g}" if lo_open else f"{lo:g}"
        raise UsageError(f"{option} {value!r}: expected {low} to {hi:g}{unit}")
    return value


def check_sim(
    wearers: int,
    seconds: float,
    seed: int = 0,
    min_seconds: float = 10.0,
    at_least: bool = False,
    max_wearers: int = MAX_WEARERS,
) -> None:
    """The simulating commands' shared options: wearers, seconds per session (more than ``min_seconds``, or
    at least it with ``at_least``) and the first seed."""
    check_range(wearers, "--wearers", 1, max_wearers)
    check_range(seconds, "--seconds", min_seconds, MAX_SIM_SECONDS, lo_open=not at_least, unit=" s")
    check_range(seed, "--seed", 0, MAX_SEED)
