"""``smartposer export``: checkpoint -> weights bundle, Core ML, ONNX and .ort artifacts, parity, manifest.

Stages: load the checkpoint; write the weights bundle; convert each target; check parity of every artifact
against runtime_ref (fatal on failure); write ``manifest.json``. All of it happens in a temporary folder
beside the output, which is moved into place only when every stage passed (``runtime_ref.files.atomic_dir``).
"""

from __future__ import annotations

import datetime as _dt
import logging
import os
import platform
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from smartposer.runtime_ref import SmartPoserRuntime
from smartposer.runtime_ref.errors import ParityError, UsageError
from smartposer.runtime_ref.files import atomic_dir, check_replaceable, tree_sha256, tree_size
from smartposer.runtime_ref.manifest import (
    MANIFEST_FILENAME,
    MANIFEST_FORMAT,
    MANIFEST_VERSION,
    Manifest,
    check_replaceable_folder,
)

from . import __version__
from .checkpoint import DEFAULT_CHECKPOINT, LoadedCheckpoint, load_checkpoint, to_bundle
from .config import (
    DEFAULT_IDENTITY,
    PRECISIONS,
    TARGETS,
    WEIGHTS_FILENAME,
    ArtifactIdentity,
    ArtifactSpec,
    artifact_metadata,
    tolerance,
    tolerance_p99,
)

logger = logging.getLogger(__name__)


@dataclass
class ArtifactResult:
    spec: ArtifactSpec
    size_bytes: int = 0
    sha256: str = ""
    comparisons: list = field(default_factory=list)
    seconds: float = 0.0

    @property
    def passed(self) -> bool:
        return bool(self.comparisons) and all(c.passed for c in self.comparisons)


@dataclass
class ExportResult:
    out: Path
    checkpoint: LoadedCheckpoint
    artifacts: list[ArtifactResult]
    seconds: float
    coreml_checked_by: str


def parse_targets(text: str) -> list[str]:
    targets = [t.strip() for t in text.split(",") if t.strip()]
    unknown = [t for t in targets if t not in TARGETS]
    if unknown or not targets:
        raise UsageError(f"--targets: unknown target(s) {unknown or [text]}; choose from {','.join(TARGETS)}")
    return targets


def _io(specs) -> list[dict]:
    return [{"name": t.name, "shape": list(t.shape), "dtype": t.dtype, "description": t.description} for t in specs]


def _convert(
    spec: ArtifactSpec,
    ckpt: LoadedCheckpoint,
    precision: str,
    folder: Path,
    scratch: Path,
    identity: ArtifactIdentity = DEFAULT_IDENTITY,
) -> Path:
    path = folder / spec.filename
    if spec.format == "onnx":
        from .onnx_export import export_onnx

        return export_onnx(ckpt.model, spec, path, ckpt.sha256, identity)
    if spec.format == "ort":
        from .config import ONNX_STREAMING, ONNX_WINDOW
        from .onnx_export import convert_to_ort, export_onnx

        src_spec = ONNX_WINDOW if spec.kind == "window" else ONNX_STREAMING
        src = folder / src_spec.filename
        if not src.exists():  # ort without onnx: convert from a scratch copy that is not shipped
            src = export_onnx(ckpt.model, src_spec, scratch / src_spec.filename, ckpt.sha256, identity)
        return convert_to_ort(src, path)
    from .coreml_export import convert_coreml, save_coreml

    return save_coreml(convert_coreml(ckpt.model, spec, precision, ckpt.sha256, identity), path)


def check_replaceable_export(out: Path) -> None:
    """``--force`` replaces only what we made: an empty folder or an earlier export (its manifest parses as
    ours), and never the working directory or a folder above it. Anything else is a usage error."""
    resolved, cwd = out.resolve(), Path.cwd().resolve()
    if resolved == cwd or resolved in cwd.parents:
        raise UsageError(f"--out {out}: is the working directory or holds it; choose a folder of its own")
    check_replaceable(
        out,
        True,
        check_replaceable_folder,
        "SmartPoser export that --force may replace (only an empty folder or an earlier export holding "
        "nothing but its own files: choose another --out)",
        UsageError,
        folder=True,
    )


def check_output(out: Path, force: bool) -> Path:
    """Stage 0: the output folder can be made (or replaced, with ``force``) and its parent is writable."""
    out = Path(out)
    try:
        out.resolve()
        out.exists()
    except (OSError, RuntimeError) as exc:  # RuntimeError: Path.resolve in a symbolic-link loop
        raise UsageError(f"--out {out}: not a usable path ({getattr(exc, 'strerror', None) or exc})") from None
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    if out.exists() and not force:
        raise UsageError(f"--out {out}: already exists; pass --force to replace it")
    if out.exists():
        check_replaceable_export(out)
    parent = out.resolve().parent
    try:  # probe: can the temporary build folder be made beside the output?
        parent.mkdir(parents=True, exist_ok=True)
        os.rmdir(tempfile.mkdtemp(prefix=".probe-", dir=parent))
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot write in {parent} ({exc.strerror}); choose a writable folder") from None
    return out


def convert_all(
    specs: list[ArtifactSpec],
    ckpt: LoadedCheckpoint,
    precision: str,
    folder: Path,
    log: Callable[[str], None],
    identity: ArtifactIdentity = DEFAULT_IDENTITY,
) -> list[ArtifactResult]:
    """Stage 3: every artifact converted into ``folder`` (a scratch folder beside it for intermediates)."""
    scratch = folder / ".scratch"
    scratch.mkdir()
    log(f"[3/5] convert  {', '.join(s.filename for s in specs)}  (precision {precision})")
    results = []
    for spec in specs:
        t0 = time.perf_counter()
        path = _convert(spec, ckpt, precision, folder, scratch, identity)
        results.append(ArtifactResult(spec, tree_size(path), tree_sha256(path), seconds=time.perf_counter() - t0))
        log(f"       {spec.filename}: {results[-1].size_bytes / 1024:.1f} KiB in {results[-1].seconds:.1f} s")
    for f in scratch.iterdir():
        f.unlink()
    scratch.rmdir()
    return results


def check_parity(
    results: list[ArtifactResult], folder: Path, runtime: SmartPoserRuntime, precision: str, log: Callable[[str], None]
) -> None:
    """Stage 4: every artifact against runtime_ref on every backend here; any failure is fatal."""
    from .parity import check_artifact, format_comparisons, standard_inputs

    log("[4/5] parity vs runtime_ref")
    inputs = standard_inputs()
    for res in results:
        res.comparisons = check_artifact(res.spec, folder / res.spec.filename, runtime, precision, inputs, log=log)
    failed = [c for r in results for c in r.comparisons if not c.passed]
    if failed:
        raise ParityError(f"{len(failed)} parity check(s) failed; nothing was written:\n{format_comparisons(failed)}")


def write_manifest(
    folder: Path,
    ckpt_path: Path,
    ckpt: LoadedCheckpoint,
    precision: str,
    results: list[ArtifactResult],
    log: Callable[[str], None],
    identity: ArtifactIdentity = DEFAULT_IDENTITY,
) -> None:
    """Stage 5: the manifest (hashes, sizes, I/O, tolerances, every parity figure) beside the artifacts."""
    log(f"[5/5] manifest  {MANIFEST_FILENAME}")
    manifest = {
        "format": MANIFEST_FORMAT,
        "format_version": MANIFEST_VERSION,
        "toolkit_version": __version__,
        "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "platform": f"{platform.system()} {platform.machine()}",
        "source_checkpoint": {"file": ckpt_path.name, "sha256": ckpt.sha256, "kind": ckpt.kind, "meta": ckpt.meta},
        "model_config": ckpt.config.to_dict(),
        "metadata": artifact_metadata(),
        "identity": {"author": identity.author, "license": identity.license, "model_version": identity.model_version},
        "precision": precision,
        "coreml_parity_checked_by": _coreml_checker(),
        "weights": {
            "file": WEIGHTS_FILENAME,
            "format": "npz",
            "sha256": tree_sha256(folder / WEIGHTS_FILENAME),
            "size_bytes": tree_size(folder / WEIGHTS_FILENAME),
        },
        "artifacts": [_entry(r, precision) for r in results],
        "companions": _companions(folder, results),
    }
    Manifest.from_dict(manifest, f"{folder / MANIFEST_FILENAME} (being written)").write(
        folder
    )  # what we write must read back


def run_export(
    out: Path,
    checkpoint: Path | None = None,
    targets: list[str] | None = None,
    precision: str = "mixed",
    force: bool = False,
    trust_code: bool = False,
    log: Callable[[str], None] = logger.info,
    identity: ArtifactIdentity = DEFAULT_IDENTITY,
) -> ExportResult:
    """Run every stage in a temporary folder; raise on the first failure with nothing written.

    Stages: check the output, load the checkpoint [1/5], write the weights bundle [2/5], convert [3/5],
    parity [4/5], manifest [5/5]; the folder is renamed into place only after all passed.
    """
    t_start = time.perf_counter()
    if precision == "fp16":
        raise UsageError(
            "--precision fp16: not offered: fp16 LSTMs move the pose by 2.3 mm, above the 2 mm parity bound "
            "(docs/export.md, Precision); choose mixed (the default) or fp32"
        )
    if precision not in PRECISIONS:
        raise UsageError(f"--precision: unknown precision {precision!r}; choose from {','.join(PRECISIONS)}")
    targets = targets or list(TARGETS)
    out = check_output(out, force)
    ckpt_path = Path(checkpoint) if checkpoint else DEFAULT_CHECKPOINT
    log(f"[1/5] checkpoint  {ckpt_path}")
    ckpt = load_checkpoint(ckpt_path, trust_code=trust_code)
    log(f"       kind {ckpt.kind}, sha256 {ckpt.sha256[:12]}..., trained: {ckpt.meta.get('trained', 'unknown')}")
    bundle = to_bundle(ckpt)
    runtime = SmartPoserRuntime(bundle)
    specs = [s for t in targets for s in TARGETS[t]]
    results: list[ArtifactResult] = []

    def build(folder: Path) -> None:
        log(f"[2/5] weights bundle  {WEIGHTS_FILENAME}")
        bundle.save(folder / WEIGHTS_FILENAME)
        results.extend(convert_all(specs, ckpt, precision, folder, log, identity))
        check_parity(results, folder, runtime, precision, log)
        write_manifest(folder, ckpt_path, ckpt, precision, results, log, identity)

    # checked again at the rename: without --force, a folder that appeared meanwhile is kept; with it, the
    # folder replaced must still be an export of ours, holding only its own files
    atomic_dir(out, build, force=force, replaces=check_replaceable_folder)
    return ExportResult(out, ckpt, results, time.perf_counter() - t_start, _coreml_checker())


def _coreml_checker() -> str:
    from .backends import coreml_native_available

    if coreml_native_available():
        return "Core ML program interpreter + MLModel.predict (macOS)"
    return "Core ML program interpreter (MLModel.predict needs macOS: not run on this platform)"


#: the kind of an ``.ort`` file's companion: onnxruntime's operator list for a reduced mobile build
REQUIRED_OPERATORS = "ort_required_operators"


def _companions(folder: Path, results: list[ArtifactResult]) -> list[dict]:
    from .onnx_export import required_operators_name

    out = []
    for r in results:
        if r.spec.format == "ort":
            path = folder / required_operators_name(r.spec.filename)
            out.append(
                {
                    "file": path.name,
                    "kind": REQUIRED_OPERATORS,
                    "of": r.spec.filename,
                    "sha256": tree_sha256(path),
                    "size_bytes": tree_size(path),
                    "use": "onnxruntime reduced build: build.sh --minimal_build --include_ops_by_config <this file>",
                }
            )
    return out


def _entry(r: ArtifactResult, precision: str) -> dict:
    spec = r.spec
    outputs = sorted({c.output for c in r.comparisons})
    return {
        "key": spec.key,
        "file": spec.filename,
        "format": spec.format,
        "kind": spec.kind,
        "target": spec.target,
        "precision": precision if spec.format == "coreml" else "fp32",
        "sha256": r.sha256,
        "size_bytes": r.size_bytes,
        "inputs": _io(spec.inputs),
        "outputs": _io(spec.outputs),
        "states": _io(spec.states),
        "tolerance": {o: tolerance(spec, precision, o) for o in outputs},
        "tolerance_p99": {o: tolerance_p99(spec, precision, o) for o in outputs},
        "parity": [c.to_dict() for c in r.comparisons],
    }
