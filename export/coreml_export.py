"""Core ML conversion (mlprogram ``.mlpackage``) of the window model and both streaming forms.

Precision, per ``--precision``; every choice measured with ``smartposer validate --precision --choices``
(each op group alone in fp16, the rest fp32; shipped checkpoint, Core ML program interpreter, max
joint error at a 1.7 m span). The bone projection divides by the network's raw segment, so rounding anywhere
before it is amplified where that segment is short: fp16 window plumbing (slices, concats, transposes, which
rounds the input window) 2.3 mm on the window model and 3.0 mm on the stateful one, fp16 heads 13.1 / 4.8 mm,
an fp16 projection 4.8 / 1.4 mm, fp16 LSTMs (iOS 18 only) 2.3 mm (corrector alone 1.8, pose alone 1.8). None
saves time: Core ML runs LSTMs on the CPU (BNNS), and the rest is a few kilobytes of data movement; only fp16
LSTMs save memory (86 KiB), at 2.3 mm, above the 2 mm parity bound, so no precision offers them. So every
program computes in float32 at both precisions (``mixed``, the default, and ``fp32`` make the same programs on
this model). The stateful model keeps its window in two fp16 states, the window and what its rounding lost
(``config.WINDOW_STATE_LOW``), because one fp16 state moved the pose by 0.67 mm: it is fp32 everywhere.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch

from smartposer.runtime_ref.errors import ConversionError

from .config import DEFAULT_IDENTITY, ArtifactIdentity, ArtifactSpec, artifact_metadata
from .model import SmartPoser
from .wrappers import StatefulStreaming, StatelessStreaming, WindowModel


def _ct():
    try:
        import coremltools as ct
    except ImportError as exc:  # the CLI turns this into exit code 5 with the install command
        raise ModuleNotFoundError(f"coremltools is needed for the coreml target ({exc})", name="coremltools") from None
    return ct


def compute_precision(precision: str) -> object:
    if precision not in ("fp32", "mixed"):
        raise ConversionError(f"unknown precision {precision!r}; choose one of mixed, fp32")
    return _ct().precision.FLOAT32


def _module_for(spec: ArtifactSpec, model: SmartPoser) -> torch.nn.Module:
    if spec.kind == "streaming_stateful":
        return StatefulStreaming(model, split=spec.split_window).eval()
    return {"window": WindowModel, "streaming_stateless": StatelessStreaming}[spec.kind](model).eval()


def convert_coreml(
    model: SmartPoser,
    spec: ArtifactSpec,
    precision: str,
    checkpoint_sha256: str,
    identity: ArtifactIdentity = DEFAULT_IDENTITY,
):
    """Convert ``spec`` and return the in-memory ``ct.models.MLModel`` with all metadata set."""
    ct = _ct()
    module = _module_for(spec, model)
    examples = tuple(torch.zeros([int(d) for d in t.shape]) for t in spec.inputs)
    target = getattr(ct.target, spec.target)
    try:
        with warnings.catch_warnings(), torch.no_grad():
            warnings.simplefilter("ignore")
            traced = torch.jit.trace(module, examples, check_trace=False)
            kwargs = {}
            if spec.states:
                kwargs["states"] = [
                    ct.StateType(wrapped_type=ct.TensorType(shape=s.shape, dtype=np.float16), name=s.name)
                    for s in spec.states
                ]
            mlmodel = ct.convert(
                traced,
                inputs=[ct.TensorType(name=t.name, shape=t.shape, dtype=np.float32) for t in spec.inputs],
                outputs=[ct.TensorType(name=t.name, dtype=np.float32) for t in spec.outputs],
                minimum_deployment_target=target,
                compute_precision=compute_precision(precision),
                convert_to="mlprogram",
                skip_model_load=True,
                **kwargs,
            )
    except ConversionError:
        raise
    except Exception as exc:  # noqa: BLE001 - coremltools raises many types
        raise ConversionError(f"{spec.filename}: coremltools conversion failed: {type(exc).__name__}: {exc}") from None
    mlmodel.author = identity.author
    mlmodel.license = identity.license
    mlmodel.version = identity.model_version
    mlmodel.short_description = spec.description
    for t in spec.inputs:
        mlmodel.input_description[t.name] = t.description
    for t in spec.outputs:
        mlmodel.output_description[t.name] = t.description
    _describe_states(mlmodel, spec)
    meta = artifact_metadata() | {
        "com.smartposer.kind": spec.kind,
        "com.smartposer.precision": precision,
        "com.smartposer.fp32_ops": "all",
        "com.smartposer.source_checkpoint_sha256": checkpoint_sha256,
    }
    for k, v in meta.items():
        mlmodel.user_defined_metadata[k] = v
    return mlmodel


def _describe_states(mlmodel, spec: ArtifactSpec) -> None:
    """coremltools has ``input_description``/``output_description`` but no setter for states, so the state's
    ``shortDescription`` is written into the model's spec (what Xcode's model viewer and
    ``MLModelDescription.stateDescriptionsByName`` show) directly."""
    wanted = {s.name: s.description for s in spec.states}
    found = set()
    for state in mlmodel._spec.description.state:
        if state.name in wanted:
            state.shortDescription = wanted[state.name]
            found.add(state.name)
    if found != set(wanted):
        raise ConversionError(
            f"{spec.filename}: the converted program has no state named {sorted(set(wanted) - found)}"
        )


def save_coreml(mlmodel, out: Path) -> Path:
    try:
        mlmodel.save(str(out))
    except Exception as exc:  # noqa: BLE001
        raise ConversionError(f"{out.name}: saving the .mlpackage failed: {exc}") from None
    return out
