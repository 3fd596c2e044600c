"""The mixed-precision study behind ``export.coreml_export.MIXED_FP32_OPS`` and the Core ML tolerances.

``python -m smartposer.validation.precision [--checkpoint CKPT]`` converts every Core ML variant at fp32, mixed and fp16,
runs each through the Core ML program interpreter on random windows, a random stream and a simulated stream,
and prints the distribution (max, p99) of the joint error in mm (1.7 m arm span) against runtime_ref (fp64),
with the weight size of each package.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from smartposer.export import backends as B
from smartposer.export.config import REPORT_ARM_SPAN_M, TARGETS
from smartposer.export.parity import standard_inputs
from smartposer.runtime_ref import SmartPoserRuntime

from .validate import simulated_inputs


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m smartposer.validation.precision", description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", type=Path, default=None)
    args = p.parse_args(argv)
    from smartposer.export.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint, to_bundle
    from smartposer.export.coreml_export import convert_coreml, save_coreml
    from smartposer.runtime_ref.files import tree_size

    ck = load_checkpoint(args.checkpoint or DEFAULT_CHECKPOINT)
    runtime = SmartPoserRuntime(to_bundle(ck))
    std, sim = standard_inputs(seed=21), simulated_inputs()
    mm = 1000 * REPORT_ARM_SPAN_M
    print(f"{'artifact':<40} {'precision':<9} {'lstm dtype':<10} {'weights KiB':>11} {'max mm':>8} {'p99 mm':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        for spec in TARGETS["coreml"]:
            for precision in ("fp32", "mixed", "fp16"):
                path = save_coreml(convert_coreml(ck.model, spec, precision, ck.sha256), Path(tmp) / f"{precision}-{spec.filename}")
                errs = []
                if spec.kind == "window":
                    be = B.CoreMLInterpreterWindow(path)
                    for w in (std.windows["random windows"], sim.windows["held-out recording"][:6]):
                        ref, _ = B.RuntimeRefWindow(runtime).run(w)
                        got, _ = be.run(w)
                        errs.append(np.abs(got - ref).ravel())
                    lstm = be.program.op_types()["lstm"]
                else:
                    be = B.CoreMLInterpreterStep(path)
                    for f in (std.streams["random stream"], sim.streams["simulated stream"][:400]):
                        ref = B.run_stream(B.RuntimeRefStep(runtime), f)
                        got = B.run_stream(be, f)
                        ok = np.isfinite(ref["distance"])
                        errs.append(np.abs(got["joints"][ok] - ref["joints"][ok]).ravel())
                    lstm = be.program.op_types()["lstm"]
                e = np.concatenate(errs) * mm
                weights = tree_size(path / "Data" / "com.apple.CoreML" / "weights")
                print(f"{spec.filename:<40} {precision:<9} {','.join(sorted(lstm)):<10} {weights / 1024:11.1f} {e.max():8.3f} {np.percentile(e, 99):8.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
