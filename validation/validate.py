"""``smartposer validate DIR``: every artifact of an export against runtime_ref, one report.

Order: the manifest is read and every file verified against its hashes first (a mismatch is fatal before
anything runs); the reference runtime loads the export's own ``weights.npz``; then each artifact runs on
every backend that can execute it (onnxruntime for ``.onnx``/``.ort``, the ONNX reference evaluator, the
Core ML program interpreter for all three Core ML variants, real Core ML on macOS) plus torch rebuilt from
the same weights, on random windows, a long simulated stream (warm-up included) and windows of a held-out
simulated recording. Tolerances are the ones recorded in the manifest. Writes ``parity.json`` and
``parity.md``; any failure makes the command exit non-zero.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

from smartposer.export import backends as B
from smartposer.export.config import ARTIFACTS, PRECISIONS, WINDOW_STATE, tolerance, tolerance_p99
from smartposer.export.metrics import Comparison, compare
from smartposer.export.parity import ParityInputs, check_artifact, standard_inputs
from smartposer.runtime_ref import SmartPoserRuntime, load_bundle
from smartposer.runtime_ref.files import (
    atomic_write,
    check_fixed_output,
    json_with_keys,
    text_starting_with,
    write_json,
)
from smartposer.runtime_ref.manifest import (
    MANIFEST_FILENAME,
    REPORT_FILES,
    Manifest,
    ManifestError,
    check_member,
    verify,
)

logger = logging.getLogger(__name__)


def simulated_inputs(seed: int = 3000, seconds: float = 45.0) -> ParityInputs:
    """A held-out simulated wearer (test seeds): its stream from the first frame, and its windows."""
    from smartposer.runtime_ref.recording_pipeline import process_recording
    from smartposer.training.simulator.procedural import simulate_session

    feats = process_recording(simulate_session(seed, seconds)).features
    n = len(feats) // 125
    return ParityInputs(
        windows={"held-out recording": feats[: n * 125].reshape(n, 125, -1)},
        streams={"simulated stream": feats},
    )


def _torch_from_bundle(bundle):
    import torch

    from smartposer.export.model import SmartPoser

    model = SmartPoser(bundle.config)
    model.load_state_dict({k: torch.as_tensor(v) for k, v in bundle.arrays.items()})
    return model.eval()


def _name(entry: object) -> object:
    return entry.get("name") if isinstance(entry, dict) else None


def _bounds(recorded: object, spec, precision: str, ours, folder: Path, file: str) -> dict[str, float]:
    """Per output: the smaller of the manifest's recorded bound (where it records one) and the toolkit's."""
    table = recorded if isinstance(recorded, dict) else {}
    out = {}
    for o in spec.outputs:
        bound = ours(spec, precision, o.name)
        value = table.get(o.name, bound)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
            raise ManifestError(f"{folder}: {file}: tolerance of {o.name!r} is not a number of 0 or more: {value!r}")
        out[o.name] = min(float(value), bound)
    return out


def run_validate(folder: Path, log: Callable[[str], None] = logger.info) -> tuple[list[Comparison], Path]:
    folder = Path(folder)
    manifest = Manifest.read(folder)
    problems = verify(folder, manifest)
    if problems:
        raise ManifestError(f"{folder}: files do not match the manifest: " + "; ".join(map(str, problems)))
    check_fixed_output(folder / PARITY_JSON, PARITY_RECOGNISER, "parity report")  # before minutes of checks
    check_fixed_output(folder / PARITY_MD, PARITY_MD_RECOGNISER, "parity report")
    # verify has just hashed every listed file: each is opened by its checked path, not hashed again
    where = str(folder / MANIFEST_FILENAME)
    paths = {e.file: check_member(folder, e.file, where) for e in manifest.entries}
    bundle = load_bundle(paths[manifest.weights.file])
    runtime = SmartPoserRuntime(bundle)
    std = standard_inputs(seed=11)
    sim = simulated_inputs()
    inputs = ParityInputs(windows={**std.windows, **sim.windows}, streams={**std.streams, **sim.streams})
    by_file = {a.filename: a for a in ARTIFACTS}
    rows: list[Comparison] = []
    # torch, rebuilt from the export's weights, is a backend too
    model = _torch_from_bundle(bundle)
    for label, w in inputs.windows.items():
        rj, rd = inputs.reference(runtime, "window", label)
        tj, td = B.TorchWindow(model).run(w)
        rows += [
            compare("checkpoint (torch)", "torch", label, "joints", rj, tj, 1e-5),
            compare("checkpoint (torch)", "torch", label, "distance", rd, td, 1e-5),
        ]
    for entry in manifest.artifacts:
        spec = by_file.get(entry.file)
        if spec is None:
            raise ManifestError(f"{folder}: manifest lists {entry.file!r}, which this toolkit does not know")
        path = paths[entry.file]
        precision = entry.fields.get("precision", "fp32")
        if precision == "fp16":
            raise ManifestError(
                f"{folder}: {entry.file}: precision 'fp16' (an earlier release's fp16 LSTMs) is outside the 2 mm "
                "parity bound this toolkit gates on; export again with --precision mixed or fp32"
            )
        if precision not in PRECISIONS:
            raise ManifestError(f"{folder}: {entry.file}: precision {precision!r} is not one this toolkit writes")
        states = entry.fields.get("states")
        if spec.split_window and isinstance(states, list) and [_name(s) for s in states] == [WINDOW_STATE.name]:
            spec = spec.with_one_window_state()  # an 0.2.0 export: the window in one fp16 state
        # the toolkit's bounds gate; a manifest's recorded bound can tighten one, never loosen it
        tol = _bounds(entry.fields.get("tolerance"), spec, precision, tolerance, folder, entry.file)
        tol99 = _bounds(entry.fields.get("tolerance_p99"), spec, precision, tolerance_p99, folder, entry.file)
        log(f"validating {entry.file}")
        rows += check_artifact(spec, path, runtime, precision, inputs, log=log, tolerances=tol, tolerances_p99=tol99)
    report = {
        "folder": str(folder),
        "source_checkpoint_sha256": (manifest.fields.get("source_checkpoint") or {}).get("sha256"),
        "coreml_native": B.coreml_native_available(),
        "passed": all(r.passed for r in rows),
        "comparisons": [r.to_dict() for r in rows],
    }
    out = folder / PARITY_JSON  # beside the artifacts; not listed in the manifest, so verify ignores it
    write_json(out, report, PARITY_RECOGNISER, "parity report")
    atomic_write(
        folder / PARITY_MD,
        lambda tmp: tmp.write_text(markdown(rows), encoding="utf-8"),
        replaces=PARITY_MD_RECOGNISER,
        what="parity report",
    )
    return rows, out


PARITY_JSON, PARITY_MD = REPORT_FILES
MARKDOWN_HEAD = "| artifact | backend | inputs | output |"
#: earlier reports, by content: the only files of those names validate replaces
PARITY_RECOGNISER = json_with_keys("folder", "passed", "comparisons")
PARITY_MD_RECOGNISER = text_starting_with(MARKDOWN_HEAD)


def markdown(rows: list[Comparison]) -> str:
    lines = [
        MARKDOWN_HEAD + " max abs | p99 | max mm (1.7 m) | PSNR dB | tolerance max / p99 | result |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        psnr = "inf" if r.psnr_db == float("inf") else f"{r.psnr_db:.1f}"
        lines.append(
            f"| {r.artifact} | {r.backend} | {r.inputs} | {r.output} | {r.max_abs:.2e} | {r.p99_abs:.2e} | "
            f"{r.max_mm:.4f} | {psnr} | {r.tolerance:.1e} / {r.tolerance_p99:.1e} | "
            f"{'pass' if r.passed else '**FAIL**'} |"
        )
    return "\n".join(lines) + "\n"


def summary_table(rows: list[Comparison]) -> str:
    """One line per artifact x backend: the worst joints error over all inputs."""
    seen: dict[tuple[str, str], list[Comparison]] = {}
    for r in rows:
        seen.setdefault((r.artifact, r.backend), []).append(r)
    lines = [f"{'artifact':<40} {'backend':<22} {'outputs':>7} {'max joint mm':>12} {'min PSNR':>9}  result"]
    for (art, be), rs in seen.items():
        joints = [r for r in rs if r.output == "joints"]
        worst = max(r.max_mm for r in joints)
        psnr = min(r.psnr_db for r in joints)
        ok = all(r.passed for r in rs)
        lines.append(f"{art:<40} {be:<22} {len(rs):7d} {worst:12.5f} {psnr:9.1f}  {'pass' if ok else 'FAIL'}")
    return "\n".join(lines)
