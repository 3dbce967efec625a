"""calibration/rewrites.py: the ConvTranspose and mean rewrites are exact; the float and signed
rules pick their nodes; a float pool reads the float tensor after quantisation; wide filters
split into chunks, the QLinear dfm node and the QLinearMixture node give ORT's very 8-bit
values."""

from __future__ import annotations

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import TensorProto, helper, numpy_helper

from calibration.rewrites import (
    QLINEAR_DFM_OP,
    QLINEAR_MIXTURE_OP,
    convtranspose_to_shuffle,
    cpu_float_nodes,
    fuse_qlinear_dfm,
    fuse_qlinear_mixture,
    mean_to_global_pool,
    pools_after_float,
    pools_read_float,
    qlinear_dfm_nodes,
    qlinear_mixture_nodes,
    signed_operands,
    split_wide_filters,
    wide_filters,
)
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


def _means_model() -> onnx.ModelProto:
    f = TensorProto.FLOAT
    x = helper.make_tensor_value_info("x", f, [2, 3, 4, 5])
    outs = [helper.make_tensor_value_info(n, f, s) for n, s in
            (("hw", [2, 3, 1, 1]), ("c", [2, 1, 4, 5]), ("flat", [2, 3]), ("old", [2, 3, 1, 1]))]
    inits = [numpy_helper.from_array(np.array(a, np.int64), n) for n, a in
             (("hw_axes", [-1, -2]), ("c_axis", [1]), ("wh_axes", [3, 2]))]
    nodes = [
        helper.make_node("ReduceMean", ["x", "hw_axes"], ["hw"], name="hw"),
        helper.make_node("ReduceMean", ["x", "c_axis"], ["c"], name="c"),          # channels
        helper.make_node("ReduceMean", ["x", "wh_axes"], ["flat"], name="flat",
                         keepdims=0),                                              # (2, 3)
        helper.make_node("ReduceMean", ["x", "wh_axes"], ["old"], name="old"),     # H, W too
    ]
    return helper.make_model(helper.make_graph(nodes, "g", [x], outs, inits),
                             opset_imports=[helper.make_opsetid("", 18)])


def test_spatial_means_become_global_pools_exactly():
    """Rule 6: a ReduceMean over H and W that keeps its dims becomes GlobalAveragePool (same
    output name and values); a channel mean and one that drops the dims are left alone."""
    model = _means_model()
    result = mean_to_global_pool(model)
    assert result.replaced == {"hw": ("hw/global_pool", "hw"), "old": ("old/global_pool",
                                                                         "old")}
    ops = [n.op_type for n in result.model.graph.node]
    assert ops == ["GlobalAveragePool", "ReduceMean", "ReduceMean", "GlobalAveragePool"]
    assert {i.name for i in result.model.graph.initializer} == {"c_axis", "wh_axes"}
    onnx.checker.check_model(result.model, full_check=True)
    feed = {"x": np.random.default_rng(2).standard_normal((2, 3, 4, 5)).astype(np.float32)}
    sess = [ort.InferenceSession(m.SerializeToString(), providers=["CPUExecutionProvider"])
            for m in (model, result.model)]
    ref, got = (s.run(None, feed) for s in sess)
    expected = feed["x"].mean(axis=(2, 3), keepdims=True)
    assert got[0].shape == (2, 3, 1, 1) and np.allclose(got[0], expected, atol=1e-6)
    for a, b in zip(ref, got):
        assert a.shape == b.shape and np.allclose(a, b, atol=1e-6)


def test_spatial_means_of_the_smoke_model_become_global_pools(custom, smoke_model, tmp_path):
    """Rule 6 on the smoke model (setup E): the five DFM routers' means, logits unchanged."""
    from edge.runtime import OrtRunner

    result = mean_to_global_pool(custom)
    assert len(result.replaced) == 5 == len(dfm_nodes(custom))
    assert not any(n.op_type == "ReduceMean" for n in result.model.graph.node)
    onnx.save(result.model, str(tmp_path / "pooled.onnx"))
    ref, got = OrtRunner(smoke_model.onnx), OrtRunner(tmp_path / "pooled.onnx")
    feed = {s.name: np.random.default_rng(6).standard_normal(s.shape).astype(np.float32)
            for s in ref.inputs}
    a, b = ref.infer(feed)["logits"], got.infer(feed)["logits"]
    assert np.max(np.abs(a - b)) <= 1e-5 * max(1.0, float(np.max(np.abs(a))))


def _pool_chain_model(quantised: bool) -> onnx.ModelProto:
    """conv -> relu -> pool_a, conv -> pool_b, conv_q -> relu_q -> pool_c; with ``quantised``
    a QuantizeLinear / DequantizeLinear pair before each pool (as ``quantize_static`` writes)."""
    f = TensorProto.FLOAT
    x = helper.make_tensor_value_info("x", f, [1, 2, 8, 8])
    outs = [helper.make_tensor_value_info(n, f, [1, 2, 4, 4]) for n in ("a", "b", "c")]
    inits = [numpy_helper.from_array(np.full((2, 2, 1, 1), 0.5, np.float32), "w"),
             numpy_helper.from_array(np.array(0.05, np.float32), "s"),
             numpy_helper.from_array(np.array(0, np.uint8), "z")]
    nodes = [helper.make_node("Conv", ["x", "w"], ["c1"], name="conv"),
             helper.make_node("Relu", ["c1"], ["r1"], name="relu"),
             helper.make_node("Conv", ["x", "w"], ["c2"], name="conv_b"),
             helper.make_node("Conv", ["x", "w"], ["c3"], name="conv_q"),
             helper.make_node("Relu", ["c3"], ["r3"], name="relu_q")]
    for pool, src in (("a", "r1"), ("b", "c2"), ("c", "r3")):
        if quantised:
            nodes += [helper.make_node("QuantizeLinear", [src, "s", "z"], [f"{src}_q"],
                                       name=f"{src}_Q"),
                      helper.make_node("DequantizeLinear", [f"{src}_q", "s", "z"],
                                       [f"{src}_dq"], name=f"{src}_DQ")]
            src = f"{src}_dq"
        nodes.append(helper.make_node("MaxPool", [src], [pool], name=f"pool_{pool}",
                                      kernel_shape=[2, 2], strides=[2, 2]))
    return helper.make_model(helper.make_graph(nodes, "g", [x], outs, inits),
                             opset_imports=[helper.make_opsetid("", 18)])


def test_pools_after_float_convolutions_stay_float_and_read_the_float_tensor():
    """Rule 2's second half: the MaxPools a float convolution feeds (directly or through a
    Relu) are picked, and on the quantised graph they read the float tensor, the Q / DQ
    pair they bypassed removed where nothing else reads it; the values stay the pool of the
    float tensor."""
    model = _pool_chain_model(quantised=False)
    assert pools_after_float(model, ["conv", "conv_b"]) == ["pool_a", "pool_b"]
    assert pools_after_float(model, ["relu_q"]) == ["pool_c"]
    assert pools_after_float(model, []) == []
    quantised = _pool_chain_model(quantised=True)
    assert pools_read_float(quantised, ["pool_a", "pool_b"]) == ["pool_a", "pool_b"]
    nodes = {n.name: n for n in quantised.graph.node}
    assert nodes["pool_a"].input[0] == "r1" and nodes["pool_b"].input[0] == "c2"
    assert nodes["pool_c"].input[0] == "r3_dq"                      # not among the pools
    assert "r1_DQ" not in nodes and "c2_DQ" not in nodes and "r3_DQ" in nodes
    onnx.checker.check_model(quantised, full_check=True)
    feed = {"x": np.random.default_rng(3).standard_normal((1, 2, 8, 8)).astype(np.float32)}
    (a, b, c), (fa, fb, _) = (_run_all(m, feed) for m in (quantised, model))
    assert np.array_equal(a, fa) and np.array_equal(b, fb)
    assert np.allclose(c, fa, atol=0.05 / 2 + 1e-6)   # the quantised path, rounded


def _run_all(model: onnx.ModelProto, feed: dict[str, np.ndarray]) -> list[np.ndarray]:
    sess = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    return sess.run(None, feed)


def _wide_filter_model(tmp_path, per_channel: bool = True) -> onnx.ModelProto:
    """A float model quantised by ``quantize_static`` (int8 weights, per channel or per
    tensor, int32 biases): conv ``a`` 3x3 16 -> 256 with a bias (36,864 filter bytes),
    ``b`` 1x1 256 -> 128 (32,768), ``d`` 1x1 256 -> 96 (24,576; 96 channels make no
    64-aligned halves), ``c`` 3x3 16 -> 32 (4,608)."""
    from onnxruntime.quantization import CalibrationDataReader, QuantType, quantize_static

    rng = np.random.default_rng(7)
    f = TensorProto.FLOAT
    x = helper.make_tensor_value_info("x", f, [1, 16, 6, 7])
    outs = [helper.make_tensor_value_info("yb", f, [1, 128, 6, 7]),
            helper.make_tensor_value_info("yd", f, [1, 96, 6, 7]),
            helper.make_tensor_value_info("yc", f, [1, 32, 6, 7])]

    def w(*shape):
        return (rng.standard_normal(shape) / np.sqrt(np.prod(shape[1:]))).astype(np.float32)

    inits = [numpy_helper.from_array(w(256, 16, 3, 3), "wa"),
             numpy_helper.from_array(rng.standard_normal(256).astype(np.float32), "ba"),
             numpy_helper.from_array(w(128, 256, 1, 1), "wb"),
             numpy_helper.from_array(w(96, 256, 1, 1), "wd"),
             numpy_helper.from_array(w(32, 16, 3, 3), "wc")]
    nodes = [helper.make_node("Conv", ["x", "wa", "ba"], ["a"], name="a", pads=[1] * 4),
             helper.make_node("Relu", ["a"], ["ra"], name="relu"),
             helper.make_node("Conv", ["ra", "wb"], ["yb"], name="b"),
             helper.make_node("Conv", ["ra", "wd"], ["yd"], name="d"),
             helper.make_node("Conv", ["x", "wc"], ["yc"], name="c", pads=[1] * 4)]
    model = helper.make_model(helper.make_graph(nodes, "g", [x], outs, inits),
                              opset_imports=[helper.make_opsetid("", 17)])
    onnx.save(model, str(tmp_path / "float.onnx"))

    class Reader(CalibrationDataReader):
        def __init__(self):
            self.feeds = iter([{"x": rng.standard_normal((1, 16, 6, 7)).astype(np.float32)}
                               for _ in range(4)])

        def get_next(self):
            return next(self.feeds, None)

    quantize_static(str(tmp_path / "float.onnx"), str(tmp_path / "int8.onnx"), Reader(),
                    per_channel=per_channel, weight_type=QuantType.QInt8,
                    activation_type=QuantType.QUInt8,
                    extra_options={"WeightSymmetric": True})
    return onnx.load(str(tmp_path / "int8.onnx"))


def test_wide_filters_split_into_chunks_that_ort_runs_to_the_same_values(tmp_path):
    """Rule 7: the convolutions whose int8 filter exceeds the limit become their
    output-channel chunks (the fewest powers of two within it, 64-aligned) joined by a
    Concat; the filter, scales and bias are sliced; ORT runs the chunks as QLinearConv and
    the Concat as QLinearConcat, and the outputs are the same uint8 values (bit-equal after
    DequantizeLinear) as the whole convolutions'."""
    model = _wide_filter_model(tmp_path)
    assert wide_filters(model, 20_000) == {"a": 2, "b": 2}     # d: no aligned halves
    assert wide_filters(model, 10_000) == {"a": 4}             # b: 4 x 32 channels
    assert wide_filters(model, 40_000) == {} and wide_filters(model) == {}
    split = onnx.ModelProto()
    split.CopyFrom(model)
    assert split_wide_filters(split, 10_000) == {"a": 4}
    onnx.checker.check_model(split, full_check=True)
    nodes = {n.name: n for n in split.graph.node}
    inits = {i.name: numpy_helper.to_array(i) for i in split.graph.initializer}
    chunks = [nodes[f"a/chunk{k}"] for k in range(4)]
    original = {n.name: n for n in model.graph.node}["a"]
    assert "a" not in nodes and nodes["a/concat"].output == list(original.output)
    assert [nodes[p].op_type for p in ("a/chunk0/weight", "a/chunk0/bias")] == \
        ["DequantizeLinear"] * 2
    whole = {i.name: numpy_helper.to_array(i) for i in model.graph.initializer}
    w_name = {n.output[0]: n for n in model.graph.node}[original.input[1]].input[0]
    assert w_name not in inits                                 # the whole filter dropped
    assert np.array_equal(np.concatenate([inits[f"a/chunk{k}/weight/0"] for k in range(4)]),
                          whole[w_name])
    assert all(inits[f"a/chunk{k}/weight/1"].shape == (64,) for k in range(4))
    assert all(len(c.input) == 3 for c in chunks)               # each with its bias slice
    so = ort.SessionOptions()
    so.optimized_model_filepath = str(tmp_path / "optimised.onnx")
    ort.InferenceSession(split.SerializeToString(), so, providers=["CPUExecutionProvider"])
    ops = [n.op_type for n in onnx.load(str(tmp_path / "optimised.onnx")).graph.node]
    assert ops.count("QLinearConv") == 4 + 3 and ops.count("QLinearConcat") == 1
    feed = {"x": np.random.default_rng(8).standard_normal((1, 16, 6, 7)).astype(np.float32)}
    for a, b in zip(_run_all(model, feed), _run_all(split, feed)):
        assert np.array_equal(a, b)
    halves = onnx.ModelProto()
    halves.CopyFrom(model)
    assert split_wide_filters(halves, 20_000) == {"a": 2, "b": 2}
    for a, b in zip(_run_all(model, feed), _run_all(halves, feed)):
        assert np.array_equal(a, b)
    unnamed = onnx.ModelProto()                     # found by position; chunks named by
    unnamed.CopyFrom(model)                         # the convolution's output
    for node in unnamed.graph.node:
        node.name = ""
    out_a = {n.name: n for n in model.graph.node}["a"].output[0]
    assert split_wide_filters(unnamed, 10_000) == {out_a: 4}
    onnx.checker.check_model(unnamed, full_check=True)
    for a, b in zip(_run_all(model, feed), _run_all(unnamed, feed)):
        assert np.array_equal(a, b)
    per_tensor = _wide_filter_model(tmp_path, per_channel=False)   # one scale, shared
    reference = _run_all(per_tensor, feed)
    assert split_wide_filters(per_tensor, 20_000) == {"a": 2, "b": 2}
    for a, b in zip(reference, _run_all(per_tensor, feed)):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("large", [False, True])
def test_the_int8_job_splits_a_quantised_file_into_a_new_one(tmp_path, monkeypatch, large):
    """Rule 7's step of the INT8 job (``calibration.int8.quantize._exact_rewrites``): a file
    without wide filters is kept as it is; one with them is written split beside it (its
    weights in an external-data file for a large model) and runs to the same values; with
    ``split_filters=False`` it is kept."""
    from calibration.int8.options import Int8Options
    from calibration.int8.quantize import _exact_rewrites

    model = _wide_filter_model(tmp_path)
    path = tmp_path / "int8.onnx"
    opts = Int8Options()
    assert _exact_rewrites(path, large, opts) == (path, {}, [], [])   # 16 MiB: nothing is wide
    monkeypatch.setattr("calibration.rewrites.WIDE_FILTER_BYTES", 20_000)
    assert _exact_rewrites(path, large, Int8Options(split_filters=False)) == (path, {}, [], [])
    out, split, fused, mixed = _exact_rewrites(path, large, opts)
    assert split == {"a": 2, "b": 2} and fused == mixed == []
    assert out == tmp_path / "int8.rewritten.onnx"
    assert (tmp_path / "int8.rewritten.onnx.data").exists() == large
    feed = {"x": np.random.default_rng(9).standard_normal((1, 16, 6, 7)).astype(np.float32)}
    got = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"]).run(None, feed)
    for a, b in zip(_run_all(model, feed), got):
        assert np.array_equal(a, b)


def _qdq_dfm_model() -> onnx.ModelProto:
    """A QDQ graph with three dfm nodes (K 3, 4 channels, 2 kernel groups):

    - ``f``: DQ(x) -> dfm -> Q (uint8) -> DQ, its input DQ also read by an Add: picked;
    - ``g``: int8 zero points in and out, the DQ read by it alone, a Reshape (its float
      output typed in value_info) between it and its Q, as the quantiser leaves W2 F': picked;
    - ``o``: its float output also a graph output: not picked; ``p``: a per-channel DQ
      (scales of shape (4,)): not picked.
    """
    f = TensorProto.FLOAT
    inits = [helper.make_tensor("s", f, [], [0.05]), helper.make_tensor("s2", f, [], [0.08]),
             helper.make_tensor("zu", TensorProto.UINT8, [], [120]),
             helper.make_tensor("zs", TensorProto.INT8, [], [0]),
             numpy_helper.from_array(np.full(4, 0.05, np.float32), "sc"),
             numpy_helper.from_array(np.full(4, 120, np.uint8), "zc"),
             numpy_helper.from_array(np.array([1, 4, 42]), "flat"),
             numpy_helper.from_array(np.array([1, 4, 6, 7]), "image")]

    def dfm(name, x, w, y):
        return helper.make_node("DynamicChannelwiseConv", [x, w], [y], name=name, domain="dfm",
                                kernel_size=3, dilation=1)

    nodes = [
        helper.make_node("QuantizeLinear", ["x", "s", "zu"], ["xq"], name="qx"),
        helper.make_node("DequantizeLinear", ["xq", "s", "zu"], ["xd"], name="dqx"),
        dfm("f", "xd", "w", "fy"),
        helper.make_node("QuantizeLinear", ["fy", "s2", "zu"], ["fq"], name="qf"),
        helper.make_node("DequantizeLinear", ["fq", "s2", "zu"], ["fd"], name="dqf"),
        helper.make_node("Add", ["fd", "xd"], ["sum"], name="add"),
        helper.make_node("QuantizeLinear", ["sum", "s", "zs"], ["sq"], name="qs"),
        helper.make_node("DequantizeLinear", ["sq", "s", "zs"], ["sd"], name="dqs"),
        dfm("g", "sd", "w", "gy"),
        helper.make_node("Reshape", ["gy", "flat"], ["gr"], name="flatten"),
        helper.make_node("QuantizeLinear", ["gr", "s2", "zs"], ["gq"], name="qg"),
        helper.make_node("DequantizeLinear", ["gq", "s2", "zs"], ["gd"], name="dqg"),
        helper.make_node("Reshape", ["gd", "image"], ["y"], name="unflatten"),
        dfm("o", "xd", "w", "oy"),
        helper.make_node("QuantizeLinear", ["oy", "s2", "zu"], ["oq"], name="qo"),
        helper.make_node("DequantizeLinear", ["oq", "s2", "zu"], ["od"], name="dqo"),
        helper.make_node("QuantizeLinear", ["x", "sc", "zc"], ["xc"], name="qc", axis=1),
        helper.make_node("DequantizeLinear", ["xc", "sc", "zc"], ["xcd"], name="dqc", axis=1),
        dfm("p", "xcd", "w", "py"),
        helper.make_node("QuantizeLinear", ["py", "s2", "zu"], ["pq"], name="qp"),
        helper.make_node("DequantizeLinear", ["pq", "s2", "zu"], ["pd"], name="dqp"),
    ]
    shape = [1, 4, 6, 7]
    graph = helper.make_graph(
        nodes, "qdq_dfm",
        [helper.make_tensor_value_info("x", f, shape),
         helper.make_tensor_value_info("w", f, [1, 18, 6, 7])],
        [helper.make_tensor_value_info(n, f, shape) for n in ("y", "oy", "od", "pd")], inits,
        value_info=[helper.make_tensor_value_info("gr", f, [1, 4, 42])])
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18),
                                                   helper.make_opsetid("dfm", 1)])


def _run_dfm(model: onnx.ModelProto, feed: dict[str, np.ndarray]) -> list[np.ndarray]:
    from kernels.native import custom_op_library

    so = ort.SessionOptions()
    so.register_custom_ops_library(str(custom_op_library()))
    sess = ort.InferenceSession(model.SerializeToString(), so, providers=["CPUExecutionProvider"])
    return sess.run(None, feed)


def test_qlinear_dfm_fuses_dequantize_dfm_quantize_to_the_same_values():
    """Rule 8: the picked dfm nodes become QLinearDynamicChannelwiseConv nodes (the dfm
    node's name, attributes and W; the DQ's input, scale, zero point; the Q's scale, zero
    point and output), the DQ dropped where nothing else reads it, the Q always; the others
    stay; a Reshape before the Q reshapes the 8-bit values instead; ORT's outputs are
    bit-equal, also with the Q / DQ nodes unnamed."""
    model = _qdq_dfm_model()
    assert qlinear_dfm_nodes(model) == ["f", "g"]
    fused = onnx.ModelProto()
    fused.CopyFrom(model)
    assert fuse_qlinear_dfm(fused) == ["f", "g"]
    nodes = {n.name: n for n in fused.graph.node}
    assert [nodes[n].op_type for n in ("f", "g", "o", "p")] == [QLINEAR_DFM_OP] * 2 + [
        "DynamicChannelwiseConv"] * 2
    assert list(nodes["f"].input) == ["xq", "s", "zu", "w", "s2", "zu"]
    assert list(nodes["f"].output) == ["fq"] and nodes["f"].domain == "dfm"
    assert list(nodes["g"].input) == ["sq", "s", "zs", "w", "s2", "zs"]
    assert list(nodes["g"].output) == ["gy/quantised"]
    assert list(nodes["flatten"].input) == ["gy/quantised", "flat"]
    assert list(nodes["flatten"].output) == ["gq"] and not fused.graph.value_info
    assert {a.name: helper.get_attribute_value(a) for a in nodes["g"].attribute} == {
        "kernel_size": 3, "dilation": 1}
    assert "qf" not in nodes and "qg" not in nodes
    assert "dqx" in nodes and "dqs" not in nodes          # xd is still read by add, o
    assert qlinear_dfm_nodes(fused) == [] and fuse_qlinear_dfm(fused) == []
    rng = np.random.default_rng(12)
    feed = {"x": rng.standard_normal((1, 4, 6, 7)).astype(np.float32) * 3,
            "w": rng.normal(0.0, 0.5, (1, 18, 6, 7)).astype(np.float32)}
    for a, b in zip(_run_dfm(model, feed), _run_dfm(fused, feed)):
        assert np.array_equal(a, b)
    assert len(np.unique(_run_dfm(fused, feed)[0])) > 50     # not a saturated constant
    # nodes are found by position, not name: with every Q / DQ unnamed, the same rewrite
    unnamed = onnx.ModelProto()
    unnamed.CopyFrom(model)
    for node in unnamed.graph.node:
        if node.op_type in ("QuantizeLinear", "DequantizeLinear"):
            node.name = ""
    assert fuse_qlinear_dfm(unnamed) == ["f", "g"]
    assert [n.op_type for n in unnamed.graph.node].count("QuantizeLinear") == \
        [n.op_type for n in fused.graph.node].count("QuantizeLinear")
    for a, b in zip(_run_dfm(model, feed), _run_dfm(unnamed, feed)):
        assert np.array_equal(a, b)


def _qdq_mixture_model(dfm_domain: bool = True) -> onnx.ModelProto:
    """A QDQ graph of five MatMuls of dequantised operands, each read by a Q / DQ pair:

    - ``mix``: A (1, 4) uint8 x a quantised float bank (4, 48) (Reshape of a (4, 6, 8)
      initializer, as the DFM's): picked; ``mix2``: A (2, 4) int8, bank int8, Y int8: picked;
    - ``wide``: K = 80: not picked; ``batched``: A (1, 2, 4), 3-D: not picked; ``chan``:
      its bank dequantised per column (scales (48,)): not picked.
    """
    f, u8, s8 = TensorProto.FLOAT, TensorProto.UINT8, TensorProto.INT8
    rng = np.random.default_rng(21)
    inits = [numpy_helper.from_array(rng.standard_normal((4, 6, 8)).astype(np.float32), "bank"),
             numpy_helper.from_array(np.array([4, 48]), "flat"),
             numpy_helper.from_array(rng.standard_normal((80, 8)).astype(np.float32), "wbank"),
             numpy_helper.from_array(np.full(48, 0.02, np.float32), "sc"),
             numpy_helper.from_array(np.full(48, 128, np.uint8), "zc"),
             helper.make_tensor("sa", f, [], [0.004]), helper.make_tensor("sb", f, [], [0.02]),
             helper.make_tensor("sy", f, [], [0.05]), helper.make_tensor("zu", u8, [], [128]),
             helper.make_tensor("zs", s8, [], [0]), helper.make_tensor("za", u8, [], [0])]

    def q_dq(name, x, scale, zero, **axis):
        return [helper.make_node("QuantizeLinear", [x, scale, zero], [f"{name}_q"],
                                 name=f"q_{name}", **axis),
                helper.make_node("DequantizeLinear", [f"{name}_q", scale, zero], [f"{name}_d"],
                                 name=f"dq_{name}", **axis)]

    def matmul(name, a, b, zero):
        return [helper.make_node("MatMul", [a, b], [name], name=name),
                *q_dq(f"{name}_out", name, "sy", zero)]

    nodes = [helper.make_node("Reshape", ["bank", "flat"], ["b"], name="view"),
             *q_dq("b", "b", "sb", "zu"), *q_dq("bs", "b", "sb", "zs"),
             *q_dq("bc", "b", "sc", "zc", axis=1),
             *q_dq("a", "alpha", "sa", "za"), *q_dq("a2", "alpha2", "sa", "zs"),
             *q_dq("aw", "alphaw", "sa", "za"), *q_dq("wb", "wbank", "sb", "zu"),
             *q_dq("a3", "alpha3", "sa", "za"),
             *matmul("mix", "a_d", "b_d", "zu"), *matmul("mix2", "a2_d", "bs_d", "zs"),
             *matmul("wide", "aw_d", "wb_d", "zu"), *matmul("batched", "a3_d", "b_d", "zu"),
             *matmul("chan", "a_d", "bc_d", "zu")]
    outputs = ["mix_out_d", "mix2_out_d", "wide_out_d", "batched_out_d", "chan_out_d"]
    graph = helper.make_graph(
        nodes, "qdq_mixture",
        [helper.make_tensor_value_info("alpha", f, [1, 4]),
         helper.make_tensor_value_info("alpha2", f, [2, 4]),
         helper.make_tensor_value_info("alphaw", f, [1, 80]),
         helper.make_tensor_value_info("alpha3", f, [1, 2, 4])],
        [helper.make_tensor_value_info(n, f, None) for n in outputs], inits,
        value_info=[helper.make_tensor_value_info("mix", f, [1, 48])])
    opsets = [helper.make_opsetid("", 18)] + ([helper.make_opsetid("dfm", 1)] if dfm_domain else [])
    return helper.make_model(graph, opset_imports=opsets)


def test_qlinear_mixture_fuses_short_k_matmuls_to_the_same_values():
    """Rule 9: the picked MatMuls become QLinearMixture nodes (the MatMul's name; A's and
    B's DQ inputs, the Q's scale, zero point and output), the Q dropped, a DQ kept only where
    something else reads it; the others stay; ORT's outputs are bit-equal (uint8 x uint8 and
    int8 x int8 sums are exact in ORT), also with every node unnamed. A graph of standard
    ops only is left alone."""
    model = _qdq_mixture_model()
    assert qlinear_mixture_nodes(model) == ["mix", "mix2"]
    assert qlinear_mixture_nodes(_qdq_mixture_model(dfm_domain=False)) == []
    fused = onnx.ModelProto()
    fused.CopyFrom(model)
    assert fuse_qlinear_mixture(fused) == ["mix", "mix2"]
    nodes = {n.name: n for n in fused.graph.node}
    assert [nodes[n].op_type for n in ("mix", "mix2", "wide", "batched", "chan")] == [
        QLINEAR_MIXTURE_OP] * 2 + ["MatMul"] * 3
    assert list(nodes["mix"].input) == ["a_q", "sa", "za", "b_q", "sb", "zu", "sy", "zu"]
    assert list(nodes["mix"].output) == ["mix_out_q"] and nodes["mix"].domain == "dfm"
    assert list(nodes["mix2"].input) == ["a2_q", "sa", "zs", "bs_q", "sb", "zs", "sy", "zs"]
    assert "q_mix_out" not in nodes and "q_mix2_out" not in nodes and not fused.graph.value_info
    assert "dq_a" in nodes and "dq_b" in nodes        # still read by chan, batched
    assert "dq_a2" not in nodes and "dq_bs" not in nodes
    assert qlinear_mixture_nodes(fused) == [] and fuse_qlinear_mixture(fused) == []
    rng = np.random.default_rng(4)
    feed = {"alpha": rng.uniform(0, 1, (1, 4)).astype(np.float32),
            "alpha2": rng.uniform(-0.5, 0.5, (2, 4)).astype(np.float32),
            "alphaw": rng.uniform(0, 1, (1, 80)).astype(np.float32),
            "alpha3": rng.uniform(0, 1, (1, 2, 4)).astype(np.float32)}
    want = _run_dfm(model, feed)
    for a, b in zip(want, _run_dfm(fused, feed)):
        assert np.array_equal(a, b)
    assert len(np.unique(want[0])) > 20 and len(np.unique(want[1])) > 20
    unnamed = onnx.ModelProto()
    unnamed.CopyFrom(model)
    for node in unnamed.graph.node:
        node.name = ""
    assert fuse_qlinear_mixture(unnamed) == ["mix", "mix2"]          # their outputs' names
    assert [n.op_type for n in unnamed.graph.node].count(QLINEAR_MIXTURE_OP) == 2
    for a, b in zip(want, _run_dfm(unnamed, feed)):
        assert np.array_equal(a, b)
