"""The precision study behind ``export.coreml_export``'s precisions and ``export.config.COREML_TOLERANCES``.

``python -m smartposer.validation.precision [--checkpoint CKPT] [--choices]`` converts every Core ML variant
at fp32 and mixed, runs each through the Core ML program interpreter on the inputs every gate uses
(random windows and streams of the export's, validate's and a third seed, and a simulated wearer), and prints
per output the max and p99 of the abs error in mm (1.7 m arm span) against runtime_ref (fp64), the bounds
``export.config`` sets and the weight size of each package. ``--choices`` adds each fp16 choice alone (one op
group in fp16, the rest fp32): what each would save and how far it moves the pose.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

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
            be = B.CoreMLInterpreterWindow(path)
            for w in data.windows.values():
                rj, rd = B.RuntimeRefWindow(runtime).run(w)
                gj, gd = be.run(w)
                errs["joints"].append(np.abs(gj - rj).ravel())
                errs["distance"].append(np.abs(gd - rd).ravel())
        else:
            be = B.CoreMLInterpreterStep(path)
            for f in data.streams.values():
                ref = B.run_stream(B.RuntimeRefStep(runtime), f)
                got = B.run_stream(be, f)
                ok = np.isfinite(ref["distance"])
                for name in errs:
                    errs[name].append(np.abs(got[name][ok] - ref[name][ok]).ravel())
    return {k: np.concatenate(v) for k, v in errs.items()}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m smartposer.validation.precision", description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", type=Path, default=None)
    p.add_argument(
        "--choices", action="store_true", help="also each fp16 choice alone (one op group fp16, the rest fp32)"
    )
    args = p.parse_args(argv)
    from smartposer.export import coreml_export
    from smartposer.export.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint, to_bundle
    from smartposer.export.coreml_export import convert_coreml, save_coreml
    from smartposer.export.coreml_interpreter import CoreMLProgram
    from smartposer.runtime_ref.files import tree_size

    ck = load_checkpoint(args.checkpoint or DEFAULT_CHECKPOINT)
    runtime = SmartPoserRuntime(to_bundle(ck))
    inputs = gate_inputs()
    mm = 1000 * REPORT_ARM_SPAN_M
    print("Core ML program interpreter vs runtime_ref; mm at a 1.7 m span; bounds from export/config.py")
    print(
        f"{'artifact':<38} {'precision':<17} {'lstm dtype':<15} {'KiB':>6} {'joints max':>10} {'p99':>6} {'bound':>11} "
        f"{'dist max':>8} {'p99':>6} {'bound':>11}"
    )
    rows = [(spec, prec) for spec in TARGETS["coreml"] for prec in ("fp32", "mixed")]
    rows.append((COREML_STATEFUL.with_one_window_state(), ONE_STATE))
    if args.choices:
        rows += [(spec, f"fp16 {c}") for spec in TARGETS["coreml"] for c in CHOICES]
    original = coreml_export.compute_precision
    with tempfile.TemporaryDirectory() as tmp:
        for k, (spec, precision) in enumerate(rows):
            choice = precision.removeprefix("fp16 ") if precision.startswith("fp16 ") else None
            made_at = "mixed" if choice or precision == ONE_STATE else precision
            try:
                if choice:
                    coreml_export.compute_precision = lambda _p, c=choice: choice_precision(c)  # type: ignore[assignment]
                mlmodel = convert_coreml(ck.model, spec, made_at, ck.sha256)
            finally:
                coreml_export.compute_precision = original
            path = save_coreml(mlmodel, Path(tmp) / f"{k}-{spec.filename}")
            e = measure(path, spec, runtime, inputs)
            lstm = ",".join(sorted(CoreMLProgram(path).op_types()["lstm"]))
            weights = tree_size(path / "Data" / "com.apple.CoreML" / "weights") / 1024
            cells = []
            for out in ("joints", "distance"):
                x = e[out] * mm
                bound = (
                    ""
                    if choice
                    else f"{tolerance(spec, made_at, out) * mm:.3f}/{tolerance_p99(spec, made_at, out) * mm:.3f}"
                )
                cells.append(f"{x.max():{10 if out == 'joints' else 8}.3f} {np.percentile(x, 99):6.3f} {bound:>11}")
            print(f"{spec.filename:<38} {precision:<17} {lstm:<15} {weights:6.1f} {cells[0]} {cells[1]}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
