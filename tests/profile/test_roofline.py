"""The roofline probes: real ONNX Runtime sessions whose results are checked against numpy,
and the limits derived from their timings."""

from __future__ import annotations

import numpy as np
import onnxruntime as ort
import pytest

from edge.profile.roofline import (
    CONV_SHAPE,
    GEMM_SHAPE,
    STREAM_ELEMENTS,
    Probe,
    Roofline,
    achieved,
    measure_roofline,
    probe_models,
)


@pytest.fixture(scope="module")
def probes():
    return probe_models()


def _run(proto, feed):
    so = ort.SessionOptions()
    so.intra_op_num_threads = 2
    s = ort.InferenceSession(proto.SerializeToString(), so, providers=["CPUExecutionProvider"])
    return s.run(None, feed)[0]


def test_probe_work_matches_its_shapes(probes):
    m, k, n = GEMM_SHAPE
    c, h, w = CONV_SHAPE
    assert probes["fp32_matmul"][2] == probes["int8_matmul"][2] == m * k * n
    assert probes["fp32_conv"][2] == probes["int8_conv"][2] == c * c * 9 * h * w
    assert probes["stream_add"][3] == 3 * 4 * STREAM_ELEMENTS


def test_int8_gemm_probe_is_exact_against_numpy(probes):
    """MatMulInteger computes (A - 128) @ B in int32: the probe runs the real integer GEMM."""
    import onnx

    proto, feed, _, _ = probes["int8_matmul"]
    b = onnx.numpy_helper.to_array(next(i for i in proto.graph.initializer if i.name == "B"))
    got = _run(proto, feed)
    a = feed["A"][:64].astype(np.int64) - 128
    np.testing.assert_array_equal(got[:64], a @ b.astype(np.int64))


def test_saturation_predicate_is_what_ort_does_here(probes):
    """int8_pairs_saturate() tells ORT's real uint8 x int8 GEMM on this CPU: the GEMM probe
    with full-range weights is exact with VNNI (or on ARM) and saturated without it on x86."""
    import onnx

    from edge.profile.environment import int8_pairs_saturate

    proto, feed, _, _ = probes["int8_matmul"]
    proto = onnx.ModelProto.FromString(proto.SerializeToString())
    b = np.random.default_rng(1).integers(-128, 128, GEMM_SHAPE[1:], dtype=np.int8)
    init = next(i for i in proto.graph.initializer if i.name == "B")
    init.CopyFrom(onnx.numpy_helper.from_array(b, "B"))
    a = feed["A"][:64].astype(np.int64) - 128
    exact = np.array_equal(_run(proto, feed)[:64], a @ b.astype(np.int64))
    assert exact is not int8_pairs_saturate()


def test_fp32_probes_compute_their_op(probes):
    import onnx

    proto, feed, _, _ = probes["fp32_matmul"]
    b = onnx.numpy_helper.to_array(proto.graph.initializer[0])
    np.testing.assert_allclose(_run(proto, feed)[:8], feed["A"][:8] @ b, rtol=1e-3, atol=1e-2)
    proto, feed, _, _ = probes["stream_add"]
    np.testing.assert_array_equal(_run(proto, feed), feed["A"] + feed["B"])


def test_limits_from_probes():
    p = {"fp32_matmul": Probe("fp32_matmul", 10.0, macs=10**9),   # 100 GMAC/s
         "fp32_conv": Probe("fp32_conv", 5.0, macs=10**9),        # 200
         "int8_matmul": Probe("int8_matmul", 2.5, macs=10**9),    # 400
         "int8_conv": Probe("int8_conv", 2.0, macs=10**9),        # 500
         "stream_add": Probe("stream_add", 10.0, bytes=10**8)}    # 10 GB/s
    r = Roofline(2, p)
    assert r.fp32_gmacs == pytest.approx(200) and r.int8_gmacs == pytest.approx(500)
    assert r.gemm_ratio == pytest.approx(4.0) and r.conv_ratio == pytest.approx(2.5)
    assert r.bandwidth_gbs == pytest.approx(10.0)
    assert achieved(10**9, 20.0, 200.0) == pytest.approx((50.0, 25.0))
    assert "int8/fp32 GEMM ratio 4.00" in r.lines()[-1]


def test_measure_roofline_times_every_probe():
    r = measure_roofline(threads=1, runs=1)
    assert set(r.probes) == {"fp32_matmul", "int8_matmul", "fp32_conv", "int8_conv",
                             "stream_add"}
    assert all(p.ms > 0 for p in r.probes.values())
    assert r.to_dict()["gemm_ratio"] == pytest.approx(r.gemm_ratio)
