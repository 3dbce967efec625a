"""The native library's QLinearMixture (kernels/csrc/dynamic_channelwise_conv.cc): a
QLinearMatMul for an inner dimension K <= 64, against an exact integer numpy reference
and ORT's own QLinearMatMul, in a real onnxruntime.InferenceSession."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.kernels.test_native import _Q_TYPE, HAS_COMPILER, _eight_bit, make_session

ort = pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")

from onnx import TensorProto, helper  # noqa: E402

from kernels import native  # noqa: E402

pytestmark = pytest.mark.skipif(not HAS_COMPILER, reason="no C++ compiler (g++/c++/clang++)")

_INPUTS = ("A", "sa", "za", "B", "sb", "zb", "sy", "zy")


@pytest.fixture(scope="module")
def library() -> Path:
    return native.custom_op_library()


def _model(op: str, values: dict[str, np.ndarray], y_type: type) -> bytes:
    """One ``op`` node (QLinearMixture in domain dfm, or ONNX's QLinearMatMul) reading the
    eight graph inputs of ``values``."""
    types = {np.dtype(np.uint8): TensorProto.UINT8, np.dtype(np.int8): TensorProto.INT8,
             np.dtype(np.float32): TensorProto.FLOAT}
    node = helper.make_node(op, list(_INPUTS), ["Y"], domain="dfm" if op != "QLinearMatMul" else "")
    graph = helper.make_graph(
        [node], "mix", [helper.make_tensor_value_info(k, types[values[k].dtype], None)
                        for k in _INPUTS],
        [helper.make_tensor_value_info("Y", _Q_TYPE[y_type], None)])
    opsets = [helper.make_opsetid("", 18), helper.make_opsetid("dfm", 1)]
    return helper.make_model(graph, opset_imports=opsets).SerializeToString()


def _values(rng: np.random.Generator, n: int, k: int, cols: int, types: tuple[type, type, type],
            b_range: int | None = None) -> dict[str, np.ndarray]:
    a_type, b_type, y_type = types
    b = _eight_bit(rng, (k, cols), b_type)
    if b_range is not None:                          # |B - 0| <= b_range (int8 B, zero point 0)
        b = np.clip(b, -b_range, b_range).astype(b_type)
    zero = {np.uint8: lambda: np.array(rng.integers(100, 156), np.uint8),
            np.int8: lambda: np.array(rng.integers(-28, 28), np.int8)}
    v = {"A": _eight_bit(rng, (n, k), a_type),
         "sa": np.array(rng.uniform(0.002, 0.02), np.float32), "za": zero[a_type](),
         "B": b, "sb": np.array(rng.uniform(0.002, 0.02), np.float32),
         "zb": np.array(0, b_type) if b_range is not None else zero[b_type](),
         "zy": zero[y_type]()}
    # y_scale: 128 steps of Y are 2.5 standard deviations of the real product
    spread = np.std((v["A"].astype(np.int64) - int(v["za"]))
                    @ (v["B"].astype(np.int64) - int(v["zb"])))
    v["sy"] = np.array(v["sa"] * v["sb"] * max(spread, 1.0) * 2.5 / 128, np.float32)
    return v


def _reference(v: dict[str, np.ndarray], y_type: type) -> np.ndarray:
    """QLinearMatMul's arithmetic in numpy: the exact integer sum, float32 scale
    a_scale * b_scale / y_scale in that order, clamp, round half to even, zero point."""
    acc = (v["A"].astype(np.int64) - int(v["za"])) @ (v["B"].astype(np.int64) - int(v["zb"]))
    scale = np.float32(np.float32(v["sa"] * v["sb"]) / v["sy"])
    info, zy = np.iinfo(y_type), int(v["zy"])
    out = np.clip(acc.astype(np.float32) * scale, np.float32(info.min - zy),
                  np.float32(info.max - zy))
    return (np.rint(out).astype(np.int64) + zy).astype(y_type)


_TYPES = [(a, b, y) for a in (np.uint8, np.int8) for b in (np.uint8, np.int8)
          for y in (np.uint8, np.int8)]


@pytest.mark.parametrize("types", _TYPES, ids=lambda t: "x".join(np.dtype(x).name for x in t))
@pytest.mark.parametrize(("n", "k", "cols"), [
    (1, 4, 70_001),    # the DFM's K = 4 path, three work units, a ragged last block
    (3, 7, 2_050),     # the general K path, rows of A
    (1, 64, 1_500),    # the largest K
    (2, 1, 17),
])
def test_mixture_equals_the_exact_reference_on_1_and_2_threads(library: Path, types: tuple,
                                                               n: int, k: int, cols: int) -> None:
    """Every type pair, bit for bit against the numpy reference (the float sums of ORT's
    QLinearMatMul are exact integers, so the reference is too); both ends of Y saturate."""
    rng = np.random.default_rng(n * 1000 + k)
    values = _values(rng, n, k, cols, types)
    want = _reference(values, types[2])
    for threads in (1, 2):
        got = make_session(library, _model("QLinearMixture", values, types[2]),
                           threads).run(None, values)[0]
        assert got.dtype == np.dtype(types[2]) and got.shape == (n, cols)
        np.testing.assert_array_equal(got, want)
    info = np.iinfo(types[2])
    if n * cols > 1000:
        assert (want == info.min).any() and (want == info.max).any()


@pytest.mark.parametrize(("types", "b_range"), [
    ((np.uint8, np.uint8, np.uint8), None),
    ((np.int8, np.int8, np.int8), None),
    # uint8 x int8 within +-64: ORT's AVX2 kernel, which sums pairs in int16, cannot
    # saturate there (255 * 64 * 2 < 32767), so its sum is exact as well
    ((np.uint8, np.int8, np.uint8), 64),
])
def test_mixture_equals_ort_qlinear_matmul(library: Path, types: tuple, b_range: int | None
                                           ) -> None:
    """Bit-equal to ORT's QLinearMatMul on the types it takes, at the DFM's shapes."""
    rng = np.random.default_rng(5)
    for n, k, cols in ((1, 4, 65_536), (2, 4, 9_999), (1, 9, 333)):
        values = _values(rng, n, k, cols, types, b_range)
        got = make_session(library, _model("QLinearMixture", values, types[2]), 2).run(
            None, values)[0]
        want = make_session(library, _model("QLinearMatMul", values, types[2]), 2).run(
            None, values)[0]
        np.testing.assert_array_equal(got, want)
        assert len(np.unique(got)) > 100                  # not a saturated constant


def test_mixture_rounds_half_to_even_and_saturates(library: Path) -> None:
    """A = 1, scales 1 * 0.5 / 1: Y = round(B / 2) + y_zero_point, every odd B a tie (to
    even), past the low end of int8 Y; the same values shifted by 128 in an all-uint8 form
    (B + 128 with zero point 128, Y's zero point 58) equal ORT's QLinearMatMul."""
    b = np.arange(-128, 128, dtype=np.int64).reshape(1, 256)
    values = {"A": np.array([[1]], np.int8), "sa": np.array(1.0, np.float32),
              "za": np.array(0, np.int8), "B": b.astype(np.int8),
              "sb": np.array(0.5, np.float32), "zb": np.array(0, np.int8),
              "sy": np.array(1.0, np.float32), "zy": np.array(-70, np.int8)}
    got = make_session(library, _model("QLinearMixture", values, np.int8)).run(None, values)[0]
    want = np.clip(np.rint(b / 2) - 70, -128, 127)
    np.testing.assert_array_equal(got.astype(np.int64), want)
    at = {int(v): int(y) for v, y in zip(b[0], got[0])}
    assert (at[5], at[7], at[-3]) == (2 - 70, 4 - 70, -2 - 70)     # 2.5, 3.5, -1.5 to even
    assert (got == -128).sum() > 10
    as_u8 = {**values, "A": np.array([[1]], np.uint8), "za": np.array(0, np.uint8),
             "B": (b + 128).astype(np.uint8), "zb": np.array(128, np.uint8),
             "zy": np.array(58, np.uint8)}
    mine, theirs = (make_session(library, _model(op, as_u8, np.uint8)).run(None, as_u8)[0]
                    for op in ("QLinearMixture", "QLinearMatMul"))
    np.testing.assert_array_equal(mine, theirs)
    np.testing.assert_array_equal(mine.astype(np.int64), got.astype(np.int64) + 128)


@pytest.mark.parametrize(("change", "message"), [
    ({"A": np.zeros((1, 65), np.uint8), "B": np.zeros((65, 8), np.uint8)},
     r"A must be \(N, K\) and B \(K, L\) with 1 <= K <= 64, got A \(1, 65\)"),
    ({"A": np.zeros((1, 1, 4), np.uint8)}, r"A must be \(N, K\)"),
    ({"B": np.zeros((5, 8), np.uint8)}, r"got A \(1, 4\) and B \(5, 8\)"),
    ({"sb": np.array(-1.0, np.float32)}, r"a_scale, b_scale and y_scale must be finite and > 0"),
    ({"sa": np.full(2, 0.1, np.float32)}, r"a_scale must hold one value \(per-tensor"),
    ({"zb": np.array(3, np.int8)}, r"no kernel def matches node inputs"),
])
def test_mixture_bad_inputs_fail_with_a_message_naming_the_problem(library: Path, change: dict,
                                                                  message: str) -> None:
    values = {"A": np.zeros((1, 4), np.uint8), "sa": np.array(0.1, np.float32),
              "za": np.array(3, np.uint8), "B": np.zeros((4, 8), np.uint8),
              "sb": np.array(0.1, np.float32), "zb": np.array(3, np.uint8),
              "sy": np.array(0.2, np.float32), "zy": np.array(0, np.uint8), **change}
    with pytest.raises(Exception, match="QLinearMixture") as error:
        make_session(library, _model("QLinearMixture", values, np.uint8)).run(None, values)
    assert error.match(message)
