"""Core ML conversion (mlprogram ``.mlpackage``) of the window model and both streaming forms.

Precision, per ``--precision``:

* ``fp32``: every op in float32.
* ``fp16``: every op in float16 that the target allows. Before the iOS 17 opset the MIL ``lstm`` op is
  fp32-only, so on the iOS 16 targets (window, stateless streaming) the LSTMs stay fp32 regardless.
* ``mixed`` (default): float16 everywhere except the ops in ``MIXED_FP32_OPS``, kept in fp32. Measured
  with ``python -m smartposer.validation.precision`` (shipped checkpoint, Core ML program interpreter): on the iOS 18
  stateful model fp16 LSTMs raise the max joint error from 0.33 mm to 0.55 mm (p99 0.22 -> 0.33 mm), and
  they buy no speed: Core ML runs LSTMs on the CPU (BNNS), not the Neural Engine. So the LSTMs stay fp32 on
  every target, and so do the linear heads and the bone projection (``MIXED_FP32_OPS``); the slices,
  concats, selects and the stateful model's window state (Core ML requires fp16 state) are fp16.
  ``--precision fp16`` gives fp16 LSTMs on iOS 18 and halves that model's weights
  (89 KiB vs 175 KiB); on the iOS 16 targets the LSTMs are fp32 whatever the precision.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from smartposer.runtime_ref.errors import ConversionError

from .config import DEFAULT_IDENTITY, ArtifactIdentity, ArtifactSpec, artifact_metadata
from .model import SmartPoser
from .wrappers import StatefulStreaming, StatelessStreaming, WindowModel

#: kept in fp32 under ``mixed``: the LSTMs, the linear heads and the bone projection's arithmetic. The projection
#: normalises each segment, so a head output rounded to fp16 would be amplified where the network's raw
#: segment is short (measured on random windows: 1.6 mm max joint error with fp16 heads and projection,
#: against a 1.0 mm tolerance). What stays fp16 is the window plumbing: slices, concats, selects, the state.
MIXED_FP32_OPS = frozenset({"lstm", "linear", "sub", "mul", "add", "reduce_sum", "sqrt", "rsqrt", "real_div"})


def _ct():
    try:
        import coremltools as ct
    except ImportError as exc:  # the CLI turns this into exit code 5 with the install command
        raise ModuleNotFoundError(f"coremltools is needed for the coreml target ({exc})", name="coremltools") from None
    return ct


def compute_precision(precision: str) -> object:
    ct = _ct()
    if precision == "fp32":
        return ct.precision.FLOAT32
    if precision == "fp16":
        return ct.precision.FLOAT16
    if precision == "mixed":
        keep: Callable[[Any], bool] = lambda op: op.op_type not in MIXED_FP32_OPS  # noqa: E731
        return ct.transform.FP16ComputePrecision(op_selector=keep)
    raise ConversionError(f"unknown precision {precision!r}; choose one of mixed, fp16, fp32")


def _module_for(spec: ArtifactSpec, model: SmartPoser) -> torch.nn.Module:
    return {
        "window": WindowModel,
        "streaming_stateless": StatelessStreaming,
        "streaming_stateful": StatefulStreaming,
    }[spec.kind](model).eval()


def convert_coreml(model: SmartPoser, spec: ArtifactSpec, precision: str, checkpoint_sha256: str,
                   identity: ArtifactIdentity = DEFAULT_IDENTITY):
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
        "com.smartposer.fp32_ops": ",".join(sorted(MIXED_FP32_OPS)) if precision == "mixed" else ("all" if precision == "fp32" else "lstm before iOS17"),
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
        raise ConversionError(f"{spec.filename}: the converted program has no state named {sorted(set(wanted) - found)}")


def save_coreml(mlmodel, out: Path) -> Path:
    try:
        mlmodel.save(str(out))
    except Exception as exc:  # noqa: BLE001
        raise ConversionError(f"{out.name}: saving the .mlpackage failed: {exc}") from None
    return out
