"""Parity metrics between an artifact's output and the reference: max abs, p99, millimetres, PSNR."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from smartposer.export.config import REPORT_ARM_SPAN_M


def psnr(reference: np.ndarray, other: np.ndarray) -> float:
    """PSNR in dB with the reference's peak magnitude as signal (as Apple's and Argmax's tools compute it)."""
    ref = np.asarray(reference, np.float64)
    mse = float(np.mean((np.asarray(other, np.float64) - ref) ** 2))
    peak = float(np.abs(ref).max())
    if mse == 0.0:
        return math.inf
    if peak == 0.0:
        return -math.inf
    return 20 * math.log10(peak) - 10 * math.log10(mse)


@dataclass(frozen=True)
class Comparison:
    """One output of one artifact on one input set, against the reference."""

    artifact: str
    backend: str
    inputs: str
    output: str
    n_values: int
    max_abs: float
    p99_abs: float
    max_mm: float  # in millimetres on a REPORT_ARM_SPAN_M arm span (outputs are in arm-span units)
    p99_mm: float
    psnr_db: float
    tolerance: float  # bound on max_abs
    passed: bool  # max_abs <= tolerance and p99_abs <= tolerance_p99
    tolerance_p99: float = math.inf  # bound on p99_abs

    def to_dict(self) -> dict:
        d = asdict(self)
        d["psnr_db"] = None if math.isinf(self.psnr_db) else self.psnr_db  # JSON has no inf
        return d


def compare(
    artifact: str,
    backend: str,
    inputs: str,
    output: str,
    reference,
    other,
    tolerance: float,
    tolerance_p99: float | None = None,
) -> Comparison:
    """Max and p99 of the abs error, gated on both (``tolerance_p99`` defaults to ``tolerance``)."""
    ref = np.asarray(reference, np.float64)
    got = np.asarray(other, np.float64)
    if ref.shape != got.shape:
        raise ValueError(f"{artifact} [{backend}] output {output!r}: shape {got.shape}, reference {ref.shape}")
    diff = np.abs(got - ref)
    finite = bool(np.isfinite(got).all())
    max_abs = float(diff.max()) if finite else math.inf
    p99 = float(np.percentile(diff, 99)) if finite else math.inf
    mm = 1000.0 * REPORT_ARM_SPAN_M
    p99_bound = tolerance if tolerance_p99 is None else tolerance_p99
    return Comparison(
        artifact=artifact,
        backend=backend,
        inputs=inputs,
        output=output,
        n_values=int(diff.size),
        max_abs=max_abs,
        p99_abs=p99,
        max_mm=max_abs * mm,
        p99_mm=p99 * mm,
        psnr_db=psnr(ref, got) if finite else -math.inf,
        tolerance=tolerance,
        passed=finite and max_abs <= tolerance and p99 <= p99_bound,
        tolerance_p99=p99_bound,
    )
