"""The precision study behind ``export.coreml_export``'s precisions and ``export.config.COREML_TOLERANCES``.

``smartposer validate --precision [--checkpoint CKPT] [--choices]`` converts every Core ML variant
at fp32 and mixed, runs each through the Core ML program interpreter on the inputs every gate uses
(random windows and streams of the export's, validate's and a third seed, and a simulated wearer), and prints
per output the max and p99 of the abs error in mm (1.7 m arm span) against runtime_ref (fp64), the bounds
``export.config`` sets and the weight size of each package. ``--choices`` adds each fp16 choice alone (one op
group in fp16, the rest fp32): what each would save and how far it moves the pose. For a team with its own
checkpoint: how far ``smartposer export --precision mixed`` or ``fp32`` moves its model's poses.
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from unittest import mock

import numpy as np

from smartposer.export import backends as B
from smartposer.export.config import COREML_STATEFUL, REPORT_ARM_SPAN_M, TARGETS, tolerance, tolerance_p99
from smartposer.export.parity import ParityInputs, standard_inputs
from smartposer.runtime_ref import SmartPoserRuntime

from .validate import simulated_inputs

#: op groups of the converted programs, for ``--choices``
_MOVES = {
    "slice_by_index",
    "concat",
    "transpose",
    "reverse",
    "select",
    "tile",
    "expand_dims",
    "squeeze",
    "reshape",
    "slice_update",
    "less",
    "cast",
}
_PROJECTION = {"sub", "mul", "add", "reduce_sum", "sqrt", "rsqrt", "real_div"}
#: the row of the stateful model with its window in one fp16 state (as 0.2.0 exported it)
ONE_STATE = "one fp16 state"
CHOICES = ("window plumbing", "heads", "projection", "corrector lstms", "pose lstms", "all lstms")


def _group(op) -> str:
    if op.op_type == "lstm":
        return "corrector lstms" if op.weight_hh.shape[1] < 16 else "pose lstms"  # the paper's sizes: 8 vs 32 units
    if op.op_type == "linear":
        return "heads"
    if op.op_type in _MOVES:
        return "window plumbing"
    return "projection" if op.op_type in _PROJECTION else op.op_type


def choice_precision(choice: str):
    """A compute precision with one op group in fp16 and every other op in fp32."""
    import coremltools as ct

    wanted = {"corrector lstms", "pose lstms"} if choice == "all lstms" else {choice}
    return ct.transform.FP16ComputePrecision(op_selector=lambda op: _group(op) in wanted)


def gate_inputs() -> list[ParityInputs]:
    """The export's (seed 0), validate's (seed 11) and a third (seed 21) random inputs, and the simulated wearer."""
    sim = simulated_inputs()
    sim = ParityInputs(
        windows={"held-out recording": sim.windows["held-out recording"][:6]},
        streams={"simulated stream": sim.streams["simulated stream"][:400]},
    )
    return [standard_inputs(seed=0), standard_inputs(seed=11), standard_inputs(seed=21), sim]


def measure(path: Path, spec, runtime: SmartPoserRuntime, inputs: list[ParityInputs]) -> dict[str, np.ndarray]:
    """Abs errors against runtime_ref per output (joints, distance), over every input set."""
    errs: dict[str, list[np.ndarray]] = {"joints": [], "distance": []}
    for data in inputs:
        if spec.kind == "window":
            window = B.CoreMLInterpreterWindow(path)
            for w in data.windows.values():
                rj, rd = B.RuntimeRefWindow(runtime).run(w)
                gj, gd = window.run(w)
                errs["joints"].append(np.abs(gj - rj).ravel())
                errs["distance"].append(np.abs(gd - rd).ravel())
        else:
            step = B.CoreMLInterpreterStep(path)
            for f in data.streams.values():
                ref = B.run_stream(B.RuntimeRefStep(runtime), f)
                got = B.run_stream(step, f)
                ok = np.isfinite(ref["distance"])
                for name in errs:
                    errs[name].append(np.abs(got[name][ok] - ref[name][ok]).ravel())
    return {k: np.concatenate(v) for k, v in errs.items()}


@dataclass(frozen=True)
class PrecisionRow:
    """One converted package's errors against runtime_ref, in mm at a 1.7 m arm span."""

    artifact: str
    precision: str  # fp32, mixed, ONE_STATE, or "fp16 <choice>"
    lstm_dtype: str
    weights_kib: float
    joints_max_mm: float
    joints_p99_mm: float
    distance_max_mm: float
    distance_p99_mm: float
    #: export.config's (max, p99) bounds per output; None for a choice alone (no export makes it)
    bounds_mm: dict[str, tuple[float, float]] | None


def _fp16_only(choice: str | None) -> contextlib.AbstractContextManager[object]:
    """``coreml_export`` converting with ``choice`` alone in fp16 (unchanged for None), restored after: the
    exporter offers only fp32 and mixed, so a choice is measured by swapping its precision function."""
    if choice is None:
        return contextlib.nullcontext()
    from smartposer.export import coreml_export

    return mock.patch.object(coreml_export, "compute_precision", lambda _precision: choice_precision(choice))


def precision_rows(checkpoint: Path | None = None, choices: bool = False) -> Iterator[PrecisionRow]:
    """Every Core ML variant at fp32 and mixed, the stateful model with its window in one fp16 state, and with
    ``choices`` each fp16 choice alone, converted from ``checkpoint`` (default: the shipped one) and measured
    one after the other (each row as soon as it is measured: a conversion takes seconds)."""
    from smartposer.export.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint, to_bundle
    from smartposer.export.coreml_export import convert_coreml, save_coreml
    from smartposer.export.coreml_interpreter import CoreMLProgram
    from smartposer.runtime_ref.files import tree_size

    ck = load_checkpoint(checkpoint or DEFAULT_CHECKPOINT)
    runtime = SmartPoserRuntime(to_bundle(ck))
    inputs = gate_inputs()
    mm = 1000 * REPORT_ARM_SPAN_M
    rows = [(spec, prec) for spec in TARGETS["coreml"] for prec in ("fp32", "mixed")]
    rows.append((COREML_STATEFUL.with_one_window_state(), ONE_STATE))
    if choices:
        rows += [(spec, f"fp16 {c}") for spec in TARGETS["coreml"] for c in CHOICES]
    with tempfile.TemporaryDirectory() as tmp:
        for k, (spec, precision) in enumerate(rows):
            choice = precision.removeprefix("fp16 ") if precision.startswith("fp16 ") else None
            made_at = "mixed" if choice or precision == ONE_STATE else precision
            with _fp16_only(choice):
                mlmodel = convert_coreml(ck.model, spec, made_at, ck.sha256)
            path = save_coreml(mlmodel, Path(tmp) / f"{k}-{spec.filename}")
            e = {out: err * mm for out, err in measure(path, spec, runtime, inputs).items()}
            yield PrecisionRow(
                artifact=spec.filename,
                precision=precision,
                lstm_dtype=",".join(sorted(CoreMLProgram(path).op_types()["lstm"])),
                weights_kib=tree_size(path / "Data" / "com.apple.CoreML" / "weights") / 1024,
                joints_max_mm=float(e["joints"].max()),
                joints_p99_mm=float(np.percentile(e["joints"], 99)),
                distance_max_mm=float(e["distance"].max()),
                distance_p99_mm=float(np.percentile(e["distance"], 99)),
                bounds_mm=None
                if choice
                else {
                    out: (tolerance(spec, made_at, out) * mm, tolerance_p99(spec, made_at, out) * mm)
                    for out in ("joints", "distance")
                },
            )
