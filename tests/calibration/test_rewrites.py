"""calibration/rewrites.py: the ConvTranspose rewrite is exact; the float and signed rules pick
their nodes."""

from __future__ import annotations

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import TensorProto, helper, numpy_helper

from calibration.rewrites import convtranspose_to_shuffle, cpu_float_nodes, signed_operands
from calibration.twin import dfm_nodes


def _convtranspose_model(rng: np.random.Generator) -> onnx.ModelProto:
    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, [2, 6, 5, 7])
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, [2, 3, 10, 14])
    inits = [numpy_helper.from_array(rng.standard_normal((6, 4, 2, 2)).astype(np.float32), "w"),
             numpy_helper.from_array(rng.standard_normal(4).astype(np.float32), "b"),
             numpy_helper.from_array(rng.standard_normal((4, 3, 3, 3)).astype(np.float32),
                                     "w3")]
    nodes = [
        helper.make_node("ConvTranspose", ["x", "w", "b"], ["up"], name="up", strides=[2, 2],
                         kernel_shape=[2, 2]),
        helper.make_node("Relu", ["up"], ["r"], name="relu"),
        # kernel 3, stride 1: not the k2 s2 pattern, left alone
        helper.make_node("ConvTranspose", ["r", "w3"], ["y"], name="other",
                         kernel_shape=[3, 3], pads=[1, 1, 1, 1]),
    ]
    graph = helper.make_graph(nodes, "g", [x], [y], inits)
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])


def _run(model: onnx.ModelProto, feed: dict[str, np.ndarray]) -> np.ndarray:
    sess = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    return sess.run(None, feed)[0]


@pytest.mark.parametrize("nhwc, shuffle", [
    (True, ["Transpose", "Reshape", "Transpose", "Reshape", "Transpose"]),
    (False, ["DepthToSpace"])])
def test_convtranspose_k2s2_becomes_conv_and_shuffle_exactly(nhwc, shuffle):
    rng = np.random.default_rng(0)
    model = _convtranspose_model(rng)
    result = convtranspose_to_shuffle(model, nhwc=nhwc)
    ops = [n.op_type for n in result.model.graph.node]
    assert ops == ["Conv", *shuffle, "Relu", "ConvTranspose"]
    last = "up/to_nchw" if nhwc else "up/depth_to_space"
    assert result.replaced == {"up": ("up/phase_conv", last)}
    names = {i.name for i in result.model.graph.initializer}
    assert "w" not in names and "b" not in names and "w3" in names   # unused weights dropped
    assert [n.op_type for n in model.graph.node][0] == "ConvTranspose"  # input untouched
    onnx.checker.check_model(result.model, full_check=True)
    feed = {"x": rng.standard_normal((2, 6, 5, 7)).astype(np.float32)}
    ref, got = _run(model, feed), _run(result.model, feed)
    assert got.shape == ref.shape == (2, 3, 10, 14)
    assert np.allclose(got, ref, rtol=1e-5, atol=1e-5)


def test_a_graph_without_the_pattern_is_returned_unchanged():
    model = _convtranspose_model(np.random.default_rng(1))
    model.graph.node[0].attribute[0].ints[:] = [1, 1]   # stride 1: not the pattern
    result = convtranspose_to_shuffle(model)
    assert not result.replaced
    assert [n.op_type for n in result.model.graph.node] == [n.op_type for n in model.graph.node]


@pytest.fixture(scope="module")
def custom(smoke_model):
    return onnx.load(str(smoke_model.onnx))


def test_cpu_float_rules_on_the_smoke_model(custom):
    rewritten = convtranspose_to_shuffle(custom)
    assert len(rewritten.replaced) == 10                  # RTFNet-18's decoder upsampling
    picked = cpu_float_nodes(rewritten.model)
    nodes = {n.name: n for n in custom.graph.node}
    producer = {o: n for n in custom.graph.node for o in n.output}
    pools = [n for n in picked if nodes[n].op_type == "MaxPool"]
    assert pools and all(producer[nodes[p].input[0]].op_type == "Add" for p in pools)
    kernels = [n for n in picked if nodes[n].op_type == "Conv"]
    assert sorted(kernels) == sorted(producer[d.input[1]].name for d in dfm_nodes(custom))


def test_signed_operands_are_the_right_inputs_of_activation_matmuls():
    """Rule 4: a MatMul's second input when it is no weight, followed back through a
    Reshape whose input has no other use; a weight operand, and a reshaped tensor that
    something else reads too, are left alone."""
    f = TensorProto.FLOAT
    inputs = [helper.make_tensor_value_info(n, f, s) for n, s in
              (("a", [1, 4, 6]), ("x", [1, 6, 2, 3]), ("u", [1, 6, 6]))]
    y = helper.make_tensor_value_info("y", f, [1, 4, 6])
    inits = [numpy_helper.from_array(np.array([1, 6, 6], np.int64), "shape"),
             numpy_helper.from_array(np.ones((6, 6), np.float32), "w")]
    nodes = [
        helper.make_node("Relu", ["x"], ["fx"], name="relu"),
        helper.make_node("Reshape", ["fx", "shape"], ["flat"], name="flat"),
        helper.make_node("MatMul", ["a", "flat"], ["m1"], name="m1"),      # both activations
        helper.make_node("MatMul", ["m1", "w"], ["m2"], name="m2"),        # a weight: no
        helper.make_node("Relu", ["u"], ["ru"], name="relu_u"),
        helper.make_node("Reshape", ["ru", "shape"], ["ru2"], name="ru2"),
        helper.make_node("MatMul", ["m2", "ru2"], ["m3"], name="m3"),
        helper.make_node("Add", ["m3", "ru"], ["y"], name="add"),          # ru read twice
    ]
    model = helper.make_model(helper.make_graph(nodes, "g", inputs, [y], inits))
    assert signed_operands(model) == ["flat", "fx", "ru2"]


def test_folding_the_dfm_norms_into_the_banks_is_exact_on_the_smoke_model(
        custom, smoke_model, tmp_path):
    """Rule 5 on the trained smoke model (setup E: five DFMs): every fusion's output BN
    becomes an Add, and the logits stay those of the export."""
    from calibration.rewrites import fold_mixture_norm
    from edge.runtime import OrtRunner

    result = fold_mixture_norm(custom)
    norms = [n for n in custom.graph.node if n.op_type == "BatchNormalization"
             and n.name in result.replaced]
    assert len(norms) == 5 == len(dfm_nodes(custom))
    ops = [n.op_type for n in result.model.graph.node]
    assert ops.count("BatchNormalization") == sum(
        n.op_type == "BatchNormalization" for n in custom.graph.node) - 5
    assert not fold_mixture_norm(result.model).replaced              # nothing left to fold
    onnx.save(result.model, str(tmp_path / "folded.onnx"))
    ref, got = OrtRunner(smoke_model.onnx), OrtRunner(tmp_path / "folded.onnx")
    rng = np.random.default_rng(5)
    for _ in range(2):
        feed = {s.name: rng.standard_normal(s.shape).astype(np.float32) for s in ref.inputs}
        a, b = ref.infer(feed)["logits"], got.infer(feed)["logits"]
        assert np.max(np.abs(a - b)) <= 1e-4 * max(1.0, float(np.max(np.abs(a))))
