"""Parity of every artifact against runtime_ref, on the same inputs: every output, every step.

Inputs: random valid windows (every weight exercised) and a random stream long enough to include the
warm-up and 125+ steps beyond it; ``validate`` adds simulated motion. Tolerances come from the manifest
(``export.config.tolerance``); a failure is fatal to the caller (export exits non-zero and writes nothing).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from smartposer.export.config import ArtifactSpec, tolerance, tolerance_p99
from smartposer.runtime_ref import SmartPoserRuntime
from smartposer.runtime_ref.synthetic import random_frames, random_windows

from . import backends as B
from .metrics import Comparison, compare


@dataclass(frozen=True)
class ParityInputs:
    """The inputs every artifact is checked on, and runtime_ref's answers to them, computed once: the
    reference stream is the slowest backend after the interpreter, and it is the same for every artifact."""

    windows: dict[str, np.ndarray] = field(default_factory=dict)  # label -> (N, 125, 25)
    streams: dict[str, np.ndarray] = field(default_factory=dict)  # label -> (T, 25)
    _answers: dict = field(default_factory=dict, compare=False, repr=False)

    def reference(self, runtime: SmartPoserRuntime, kind: str, label: str, n: int | None = None):
        """runtime_ref on ``windows[label]`` (kind "window") or ``streams[label]`` (kind "stream"), first
        ``n`` only if given; cached per runtime object (held, so its identity cannot be reused)."""
        key = (kind, label, n)
        hit = self._answers.get(key)
        if hit is not None and hit[0] is runtime:
            return hit[1]
        if kind == "window":
            data = self.windows[label][:n]
            answer = B.RuntimeRefWindow(runtime).run(data)
        else:
            answer = B.run_stream(B.RuntimeRefStep(runtime), self.streams[label][:n])
        self._answers[key] = (runtime, answer)
        return answer


def standard_inputs(seed: int = 0, n_windows: int = 8, stream_len: int = 300) -> ParityInputs:
    rng = np.random.default_rng(seed)
    return ParityInputs(
        windows={"random windows": random_windows(rng, n_windows)},
        streams={"random stream": random_frames(rng, stream_len)},
    )


def _backends(spec: ArtifactSpec, path: Path, slow_ok: bool) -> list[tuple[Any, bool]]:
    """(backend, is_reduced) pairs for an artifact; reduced backends see a few inputs only (slow)."""
    if spec.format in ("onnx", "ort"):
        out: list[tuple[Any, bool]] = [(B.OrtWindow(path) if spec.kind == "window" else B.OrtStep(path), False)]
        if spec.format == "onnx" and slow_ok:
            out.append((B.OnnxReferenceWindow(path) if spec.kind == "window" else B.OnnxReferenceStep(path), True))
        return out
    if spec.format == "coreml":
        out = [(B.CoreMLInterpreterWindow(path) if spec.kind == "window" else B.CoreMLInterpreterStep(path), False)]  # noqa: E501
        if B.coreml_native_available():
            out.append((B.CoreMLNativeWindow(path) if spec.kind == "window" else B.CoreMLNativeStep(path), False))
        return out
    raise ValueError(f"no backend for format {spec.format!r}")


REDUCED_WINDOWS = 2
REDUCED_STEPS = 12


def check_artifact(
    spec: ArtifactSpec,
    path: Path,
    runtime: SmartPoserRuntime,
    precision: str,
    inputs: ParityInputs,
    slow_ok: bool = True,
    log: Callable[[str], None] = lambda s: None,
    tolerances: dict[str, float] | None = None,
    tolerances_p99: dict[str, float] | None = None,
) -> list[Comparison]:
    """All comparisons of one artifact (each backend x input set x output), gated on max and p99.

    ``tolerances`` / ``tolerances_p99`` (output name -> bound) override the config's, e.g. with the bounds a
    manifest recorded.
    """
    results: list[Comparison] = []

    def tol(name: str) -> float:
        return tolerances[name] if tolerances and name in tolerances else tolerance(spec, precision, name)

    def tol99(name: str) -> float:
        return (
            tolerances_p99[name] if tolerances_p99 and name in tolerances_p99 else tolerance_p99(spec, precision, name)
        )

    for backend, reduced in _backends(spec, path, slow_ok):
        log(f"  {spec.filename} on {backend.name}")
        if spec.kind == "window":
            for label, windows in inputs.windows.items():
                n = REDUCED_WINDOWS if reduced else None
                w = windows[:n]
                ref_j, ref_d = inputs.reference(runtime, "window", label, n)
                got_j, got_d = backend.run(w)
                for name, ref, got in (("joints", ref_j, got_j), ("distance", ref_d, got_d)):
                    results.append(compare(spec.filename, backend.name, label, name, ref, got, tol(name), tol99(name)))
        else:
            for label, frames in inputs.streams.items():
                n = REDUCED_STEPS if reduced else None
                f = frames[:n]
                ref = inputs.reference(runtime, "stream", label, n)
                got = B.run_stream(backend, f)
                valid = np.isfinite(ref["distance"])  # the reference has no pose before frame n-5 exists
                for name in got:
                    r, g = (ref[name][valid], got[name][valid]) if name != "window_out" else (ref[name], got[name])
                    results.append(compare(spec.filename, backend.name, label, name, r, g, tol(name), tol99(name)))
    return results


def format_comparisons(rows: list[Comparison]) -> str:
    head = (
        f"{'artifact':<38} {'backend':<22} {'inputs':<16} {'output':<10} {'max abs':>10} {'p99':>10} "
        f"{'max mm':>8} {'PSNR dB':>8} {'tol':>8} {'tol p99':>8}  result"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        psnr = "inf" if r.psnr_db == float("inf") else f"{r.psnr_db:.1f}"
        lines.append(
            f"{r.artifact:<38} {r.backend:<22} {r.inputs:<16} {r.output:<10} {r.max_abs:10.2e} {r.p99_abs:10.2e} "
            f"{r.max_mm:8.4f} {psnr:>8} {r.tolerance:8.1e} {r.tolerance_p99:8.1e}  {'pass' if r.passed else 'FAIL'}"
        )
    return "\n".join(lines)
