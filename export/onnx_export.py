"""ONNX and ONNX Runtime mobile (``.ort``) conversion.

``torch.onnx.export(..., dynamo=False)``: the TorchScript exporter emits the ONNX ``LSTM`` op (the dynamo
exporter has had RNN failures). Every file is checked (``onnx.checker`` with full checks, strict shape
inference, an ``LSTM`` op present, no ``Loop``/``Scan``) before it counts as written. ``onnx_tidy`` names
the exporter's weights readably and folds its constants first.

Each ``.ort`` file keeps the ``required_operators.config`` onnxruntime's converter writes beside it: the
input of ORT's reduced-operator mobile build (``build.sh --include_ops_by_config``).
"""

from __future__ import annotations

import io
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import onnx
import torch

from smartposer.runtime_ref.errors import ConversionError

from .config import DEFAULT_IDENTITY, ONNX_OPSET, ArtifactIdentity, ArtifactSpec, artifact_metadata
from .model import SmartPoser
from .wrappers import StatelessStreaming, WindowModel


def _dynamic_axes(spec: ArtifactSpec) -> dict[str, dict[int, str]]:
    return {t.name: {i: d for i, d in enumerate(t.shape) if isinstance(d, str)} for t in spec.inputs + spec.outputs}


def _example_inputs(spec: ArtifactSpec) -> tuple[torch.Tensor, ...]:
    return tuple(torch.zeros(*[2 if isinstance(d, str) else d for d in t.shape]) for t in spec.inputs)


def check_onnx(model: onnx.ModelProto, where: str) -> None:
    """Checker, strict shape inference, and the ONNX LSTM op (not an unrolled loop)."""
    try:
        onnx.checker.check_model(model, full_check=True)
        onnx.shape_inference.infer_shapes(model, check_type=True, strict_mode=True)
    except Exception as exc:  # noqa: BLE001 - onnx raises several unrelated types
        raise ConversionError(f"{where}: ONNX check failed: {exc}") from None
    ops = {n.op_type for n in model.graph.node}
    if "LSTM" not in ops:
        raise ConversionError(f"{where}: no ONNX LSTM op in the graph (ops: {sorted(ops)})")
    if ops & {"Loop", "Scan"}:
        raise ConversionError(f"{where}: graph contains {sorted(ops & {'Loop', 'Scan'})}; expected LSTM ops only")


def _module_for(spec: ArtifactSpec, model: SmartPoser) -> torch.nn.Module:
    if spec.kind == "window":
        return WindowModel(model).eval()
    if spec.kind == "streaming_stateless":
        return StatelessStreaming(model).eval()
    raise ConversionError(f"{spec.filename}: ONNX has no form for kind {spec.kind!r}")


def _traced(model: SmartPoser, spec: ArtifactSpec) -> onnx.ModelProto:
    """``torch.onnx.export`` of ``spec``'s wrapper, constants folded and weights named (``onnx_tidy``)."""
    module = _module_for(spec, model)
    buf = io.BytesIO()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.onnx.export(
                module,
                _example_inputs(spec),
                buf,  # type: ignore[arg-type]  # torch.onnx.export writes to a file-like object too
                input_names=[t.name for t in spec.inputs],
                output_names=[t.name for t in spec.outputs],
                dynamic_axes=_dynamic_axes(spec),
                opset_version=ONNX_OPSET,
                do_constant_folding=True,
                dynamo=False,
            )
    except Exception as exc:  # noqa: BLE001
        raise ConversionError(f"{spec.filename}: torch.onnx.export failed: {exc}") from None
    proto = onnx.load_from_string(buf.getvalue())
    from .onnx_tidy import fold_constants, name_initializers

    fold_constants(proto)  # first: folded constants may carry exporter names too
    name_initializers(proto)
    return proto


def export_onnx(
    model: SmartPoser,
    spec: ArtifactSpec,
    out: Path,
    checkpoint_sha256: str,
    identity: ArtifactIdentity = DEFAULT_IDENTITY,
) -> Path:
    """Write ``spec`` as ONNX to ``out`` (a file path inside the export's temporary folder)."""
    if spec.kind == "streaming_stateless":
        from .onnx_streaming import streaming_graph

        proto = streaming_graph(model, spec)  # written op by op: see onnx_streaming (2.1x fewer nodes, ~0.7x the time)
    else:
        proto = _traced(model, spec)
    from . import __version__

    proto.producer_name = "smartposer-deploy"  # the toolkit, not torch (which torch.onnx writes)
    proto.producer_version = __version__
    proto.model_version = identity.onnx_model_version
    proto.doc_string = spec.description
    meta = artifact_metadata() | {
        "author": identity.author,
        "license": identity.license,
        "model_version": identity.model_version,
        "com.smartposer.kind": spec.kind,
        "com.smartposer.source_checkpoint_sha256": checkpoint_sha256,
    }
    for t in spec.inputs + spec.outputs:
        meta[f"com.smartposer.io.{t.name}"] = t.description
    del proto.metadata_props[:]
    for k, v in sorted(meta.items()):
        proto.metadata_props.add(key=k, value=v)
    for value in list(proto.graph.input) + list(proto.graph.output):
        for t in spec.inputs + spec.outputs:
            if t.name == value.name:
                value.doc_string = t.description
    check_onnx(proto, spec.filename)
    onnx.save(proto, out)
    return out


def required_operators_name(ort_filename: str) -> str:
    """The name of an ``.ort`` file's operator list in the export folder (onnxruntime's own naming)."""
    return Path(ort_filename).stem + ".required_operators.config"


def convert_to_ort(onnx_path: Path, out: Path) -> Path:
    """onnxruntime's own converter (``python -m onnxruntime.tools.convert_onnx_models_to_ort``); the operator
    list it writes is kept beside ``out`` with its comment naming the shipped file, not our scratch path."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [
            sys.executable,
            "-m",
            "onnxruntime.tools.convert_onnx_models_to_ort",
            str(onnx_path),
            "--output_dir",
            tmp,
            "--optimization_style",
            "Fixed",
        ]
        res = subprocess.run(cmd, capture_output=True, text=True)
        made = list(Path(tmp).glob("*.ort"))
        if res.returncode != 0 or len(made) != 1:
            tail = (res.stderr or res.stdout).strip().splitlines()[-3:]
            raise ConversionError(f"{out.name}: onnxruntime's .ort converter failed: {' | '.join(tail)}")
        configs = list(Path(tmp).glob("*.required_operators.config"))
        if len(configs) != 1:
            raise ConversionError(f"{out.name}: onnxruntime's .ort converter wrote no required_operators.config")
        lines = configs[0].read_text().splitlines()
        lines = [f"# - {out.name}" if line.startswith("# - ") else line for line in lines]
        (out.parent / required_operators_name(out.name)).write_text("\n".join(lines) + "\n")
        made[0].replace(out)
    return out
