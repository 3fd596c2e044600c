"""`export.onnx_tidy`: folding evaluates constant subgraphs exactly and leaves input-dependent nodes; renaming
follows the consumer and keeps names unique."""

from __future__ import annotations

import numpy as np
import onnx
from onnx import helper, numpy_helper
from onnx.reference import ReferenceEvaluator

from smartposer.export.onnx_tidy import fold_constants, name_initializers


def _model() -> onnx.ModelProto:
    two = helper.make_node(
        "Constant", [], ["/c/two"], name="/c/Constant", value=numpy_helper.from_array(np.array([2.0], np.float32))
    )
    sq = helper.make_node("Mul", ["/c/two", "onnx::Mul_7"], ["/c/four"], name="/c/Mul")  # constant * initializer: folds
    use = helper.make_node("Mul", ["x", "/c/four"], ["y0"], name="/model/head/Mul")  # depends on x: stays
    mm = helper.make_node("MatMul", ["y0", "onnx::MatMul_9"], ["y"], name="/model/head/MatMul")
    graph = helper.make_graph(
        [two, sq, use, mm],
        "g",
        [helper.make_tensor_value_info("x", onnx.TensorProto.FLOAT, [1, 3])],
        [helper.make_tensor_value_info("y", onnx.TensorProto.FLOAT, [1, 2])],
        [
            numpy_helper.from_array(np.array([2.0], np.float32), "onnx::Mul_7"),
            numpy_helper.from_array(np.arange(6, dtype=np.float32).reshape(3, 2), "onnx::MatMul_9"),
        ],
    )
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])


def test_fold_then_name_keeps_the_function():
    model = _model()
    x = np.array([[1.0, -2.0, 0.5]], np.float32)
    want = ReferenceEvaluator(model).run(None, {"x": x})[0]
    assert fold_constants(model) == 2
    assert [n.op_type for n in model.graph.node] == ["Mul", "MatMul"]
    renames = name_initializers(model)
    assert renames == {"onnx::MatMul_9": "model.head.weight_t"}
    assert {i.name for i in model.graph.initializer} == {"/c/four", "model.head.weight_t"}
    onnx.checker.check_model(model, full_check=True)
    np.testing.assert_array_equal(ReferenceEvaluator(model).run(None, {"x": x})[0], want)
    np.testing.assert_array_equal(want, (x * 4.0) @ np.arange(6, dtype=np.float32).reshape(3, 2))


def test_names_stay_unique():
    model = _model()
    # a second head MatMul in the same scope: its weight must not take the first one's name
    model.graph.initializer.append(numpy_helper.from_array(np.ones((2, 2), np.float32), "onnx::MatMul_11"))
    model.graph.node.append(helper.make_node("MatMul", ["y", "onnx::MatMul_11"], ["z"], name="/model/head/MatMul_1"))
    model.graph.output[0].name = "z"
    model.graph.output[0].type.tensor_type.shape.dim[1].dim_value = 2
    renames = name_initializers(model)
    assert len(set(renames.values())) == 3 and renames["onnx::MatMul_11"] == "model.head.MatMul_1.weight_t"
