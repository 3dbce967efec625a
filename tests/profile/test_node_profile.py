"""ORT's per-node profiler read back: the optimised graph's nodes, their op types and times."""

from __future__ import annotations

import time

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from edge.profile.node_profile import by_op, conv_macs, node_times, optimised_graph
from edge.runtime import create_session


def _model(path, group=1):
    rng = np.random.default_rng(0)
    w = numpy_helper.from_array(rng.standard_normal((32, 16 // group, 3, 3)).astype(np.float32),
                                "w")
    nodes = [helper.make_node("Conv", ["x", "w"], ["c"], pads=[1, 1, 1, 1], group=group,
                              name="conv"),
             helper.make_node("Softmax", ["c"], ["y"], axis=1, name="softmax")]
    graph = helper.make_graph(nodes, "g", [helper.make_tensor_value_info(
        "x", TensorProto.FLOAT, [1, 16, 96, 96])], [helper.make_tensor_value_info(
            "y", TensorProto.FLOAT, [1, 32, 96, 96])], [w])
    proto = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    proto.ir_version = 8
    onnx.save(proto, str(path))
    return path


def test_node_times_names_types_and_total(tmp_path):
    path = _model(tmp_path / "m.onnx")
    feed = {"x": np.random.default_rng(1).standard_normal((1, 16, 96, 96)).astype(np.float32)}
    times = node_times(path, feed, threads=1, runs=4, warmup=1)
    ops = {t.op_type for t in times}
    assert "Softmax" in ops and ops & {"Conv", "FusedConv"}, ops
    assert all(t.ms > 0 for t in times)
    assert [t.ms for t in times] == sorted((t.ms for t in times), reverse=True)
    session = create_session(path, threads=1)
    for _ in range(3):
        session.run(None, feed)
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        session.run(None, feed)
        best = min(best, (time.perf_counter() - t0) * 1e3)
    total = sum(t.ms for t in times)
    # the nodes' kernel times are the run minus its small framework overhead
    assert 0.3 * best < total < 3.0 * best + 1.0
    rows = by_op(times)
    assert sum(n for _, n, _ in rows) == len(times)
    assert abs(sum(ms for _, _, ms in rows) - total) < 1e-9


@pytest.mark.parametrize("group", [1, 4])
def test_conv_macs_closed_form(tmp_path, group):
    path = _model(tmp_path / "m.onnx", group)
    feed = {"x": np.random.default_rng(1).standard_normal((1, 16, 96, 96)).astype(np.float32)}
    times = node_times(path, feed, threads=1, runs=2, warmup=1)
    macs = conv_macs(optimised_graph(path, 1), times)
    # one output per (channel, row, column), each summing C / groups x kh x kw products
    assert list(macs.values()) == [32 * 96 * 96 * (16 // group) * 3 * 3], (macs, times)
    (conv,) = [t for t in times if t.name in macs]
    assert conv.output_shape is not None and np.prod(conv.output_shape) == 32 * 96 * 96
