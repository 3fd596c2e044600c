"""Tidy what ``torch.onnx.export`` writes, so the shipped ONNX reads like ours and carries no work a loader
would redo on every session start.

* **Readable initializer names.** The TorchScript exporter names the LSTM and head weights it re-lays out
  ``onnx::LSTM_807``; a reader (Netron, a reduced-build log, a team auditing the file) cannot tell which
  layer is which. They are renamed from the node that uses them: ``pruned.corrector.lstm.l1.W`` is the
  second corrector layer's input weights in ONNX's ``iofc`` gate order.
* **Constants folded.** ``do_constant_folding`` leaves ``Constant`` nodes and nodes computed only from
  constants (the exporter's h0/c0 and slicing helpers). Each such node is evaluated once here with
  ``onnx.reference`` and replaced by an initializer. Nodes that depend on a graph input (``Shape`` of the
  dynamic batch) stay.

Both passes keep the graph's function: the export's parity gate checks every ONNX file after them.
"""

from __future__ import annotations

import re

import onnx
from onnx import numpy_helper

#: ONNX's own input names per op, for the weights the exporter leaves unnamed
_ROLES = {
    "LSTM": {1: "W", 2: "R", 3: "B", 4: "sequence_lens", 5: "initial_h", 6: "initial_c"},
    "MatMul": {1: "weight_t"},
    "Gemm": {1: "weight", 2: "bias"},
}
_UNNAMED = "onnx::"
#: never folded: their result is not a function of their inputs alone, or they produce no tensor we can hold
_NOT_FOLDED = {"RandomNormal", "RandomNormalLike", "RandomUniform", "RandomUniformLike", "Multinomial", "Bernoulli"}


def _schema_input_name(op_type: str, index: int) -> str:
    try:
        formal = onnx.defs.get_schema(op_type).inputs
    except onnx.defs.SchemaError:
        return f"input{index}"
    return formal[min(index, len(formal) - 1)].name if formal else f"input{index}"


def _readable(node: onnx.NodeProto, index: int) -> str:
    """``scope.l<k>.W`` for an LSTM layer's weights, ``scope.weight_t`` for a head's, else
    ``scope.<node>.<ONNX's name of that input>`` (``model.pose.lstm.Unsqueeze_3.axes``)."""
    parts = [p for p in node.name.split("/") if p] or [node.op_type]
    scope, last = parts[:-1], parts[-1]
    if node.op_type in _ROLES and index in _ROLES[node.op_type]:
        match = re.fullmatch(rf"{re.escape(node.op_type)}(?:_(\d+))?", last)
        if node.op_type == "LSTM" and match:  # the exporter names a stack's layers LSTM, LSTM_1, ...
            layer = [f"l{match.group(1) or 0}"]
        else:
            layer = [] if last == node.op_type else [last]
        return ".".join([*scope, *layer, _ROLES[node.op_type][index]])
    return ".".join([*scope, last, _schema_input_name(node.op_type, index)])


def name_initializers(model: onnx.ModelProto) -> dict[str, str]:
    """Rename every exporter-named (``onnx::...``) initializer after its first consumer; returns old -> new."""
    graph = model.graph
    taken = {i.name for i in graph.initializer} | {v.name for v in (*graph.input, *graph.output)}
    taken |= {o for n in graph.node for o in n.output}
    unnamed = {i.name for i in graph.initializer if i.name.startswith(_UNNAMED)}
    renames: dict[str, str] = {}
    for node in graph.node:
        for k, name in enumerate(node.input):
            if name in unnamed and name not in renames:
                new, n = _readable(node, k), 1
                while new in taken:
                    n += 1
                    new = f"{_readable(node, k)}_{n}"
                taken.add(new)
                renames[name] = new
    for init in graph.initializer:
        init.name = renames.get(init.name, init.name)
    for node in graph.node:
        node.input[:] = [renames.get(i, i) for i in node.input]
    return renames


def _evaluate(node: onnx.NodeProto, values: dict, opset: list) -> list:
    from onnx.reference import ReferenceEvaluator

    inputs = [numpy_helper.from_array(values[i], name=i) for i in node.input if i]
    graph = onnx.helper.make_graph(
        [node], "fold", [], [onnx.helper.make_tensor_value_info(o, 0, None) for o in node.output], inputs
    )
    model = onnx.helper.make_model(graph, opset_imports=opset)
    return list(ReferenceEvaluator(model).run(None, {}))


def fold_constants(model: onnx.ModelProto) -> int:
    """Replace ``Constant`` nodes and nodes whose inputs are all constants by initializers; returns how many
    nodes were removed. Unused initializers are dropped afterwards."""
    graph = model.graph
    values = {i.name: numpy_helper.to_array(i) for i in graph.initializer}
    graph_inputs = {v.name for v in graph.input}
    kept, folded = [], 0
    for node in graph.node:
        foldable = (
            node.domain in ("", "ai.onnx")
            and node.op_type not in _NOT_FOLDED
            and not any(a.type in (onnx.AttributeProto.GRAPH, onnx.AttributeProto.GRAPHS) for a in node.attribute)
        )
        if foldable and all((not i) or (i in values and i not in graph_inputs) for i in node.input):
            results = _evaluate(node, values, list(model.opset_import))
            for name, value in zip(node.output, results):
                values[name] = value
                graph.initializer.append(numpy_helper.from_array(value, name=name))
            folded += 1
        else:
            kept.append(node)
    del graph.node[:]
    graph.node.extend(kept)
    used = {i for n in graph.node for i in n.input} | {o.name for o in graph.output}
    unused = [i for i in graph.initializer if i.name not in used]
    for init in unused:
        graph.initializer.remove(init)
    return folded
