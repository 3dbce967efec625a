"""The native ONNX Runtime kernel of DynamicChannelwiseConv (kernels/csrc/, kernels/native.py).

Parity against the plain-numpy reference in a real onnxruntime.InferenceSession, the
TensorRT-form attributes, bad inputs, and the build cache (reuse, rebuild on a changed
source, concurrent builds). Skipped only where no C++ compiler exists. The header
search (kernels/ort_headers.py) is tested in tests/kernels/test_ort_headers.py.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ort = pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")  # builds the test graphs (the export extra)

from onnx import TensorProto, helper  # noqa: E402

from edge.cli.kernels import main as edge_kernels_main  # noqa: E402
from kernels import native  # noqa: E402
from tests.helpers.dcconv_reference import dynamic_channelwise_conv_ref  # noqa: E402

HAS_COMPILER = bool(os.environ.get("CXX")) or any(
    shutil.which(name) for name in ("g++", "c++", "clang++")
)
pytestmark = pytest.mark.skipif(not HAS_COMPILER, reason="no C++ compiler (g++/c++/clang++)")

_ONNX_TYPE = {np.float32: TensorProto.FLOAT, np.float16: TensorProto.FLOAT16}


@pytest.fixture(scope="module")
def library() -> Path:
    return native.custom_op_library()


def make_model(dtype: type = np.float32, *, attributes: dict | None = None) -> bytes:
    """One DynamicChannelwiseConv node (domain dfm v1, opset 18), X, W -> Y of ``dtype``."""
    node = helper.make_node("DynamicChannelwiseConv", ["X", "W"], ["Y"], domain="dfm",
                            **(attributes or {}))
    elem = _ONNX_TYPE[dtype]
    graph = helper.make_graph(
        [node], "dcconv",
        [helper.make_tensor_value_info("X", elem, None),
         helper.make_tensor_value_info("W", elem, None)],
        [helper.make_tensor_value_info("Y", elem, None)],
    )
    opsets = [helper.make_opsetid("", 18), helper.make_opsetid("dfm", 1)]
    return helper.make_model(graph, opset_imports=opsets).SerializeToString()


def make_session(library: Path, model: bytes, threads: int = 1) -> ort.InferenceSession:
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.log_severity_level = 4  # the tests read the errors from the exceptions
    options.register_custom_ops_library(str(library))
    return ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])


def run_op(library: Path, x: np.ndarray, w: np.ndarray, *, threads: int = 1,
           attributes: dict | None = None) -> np.ndarray:
    session = make_session(library, make_model(x.dtype.type, attributes=attributes), threads)
    return session.run(None, {"X": x, "W": w})[0]


def random_inputs(n: int, c: int, h: int, w: int, k: int, g: int, seed: int = 0,
                  dtype: type = np.float32) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n, c, h, w)).astype(dtype)
    wt = rng.standard_normal((n, g * k * k, h, w)).astype(dtype)
    return x, wt


# (N, C, H, W, K, dilation, G)
FLOAT32_CASES = [
    (1, 8, 7, 9, 3, 1, 8),      # G = C, odd sizes
    (2, 8, 7, 9, 3, 1, 2),      # G = C/4, batch 2
    (1, 8, 7, 9, 3, 1, 1),      # G = 1: one kernel for all channels
    (1, 8, 7, 9, 3, 2, 2),      # dilation 2
    (2, 8, 7, 9, 5, 2, 8),      # K = 5, d = 2: padding 4 (H - padding = 3)
    (2, 4, 7, 9, 1, 1, 4),      # K = 1: a per-pixel scale
    (1, 4, 1, 1, 3, 1, 4),      # 1x1 image: only the centre tap
    (1, 4, 3, 2, 5, 2, 1),      # H and W smaller than the padding
    (1, 12, 6, 5, 7, 1, 3),     # K = 7
    (1, 2, 8, 11, 9, 1, 2),     # K = 9: the generic tap-by-tap path
    (2, 16, 33, 70, 3, 1, 4),   # several vector widths and row blocks
    (1, 2, 40, 600, 3, 1, 2),   # G = C split into row blocks
    (1, 4, 20, 300, 3, 2, 1),   # shared kernel, several row blocks
]


@pytest.mark.parametrize(("n", "c", "h", "w", "k", "d", "g"), FLOAT32_CASES)
def test_float32_matches_reference_with_1_and_2_threads(library: Path, n: int, c: int, h: int,
                                                        w: int, k: int, d: int, g: int) -> None:
    x, wt = random_inputs(n, c, h, w, k, g)
    attributes = {"kernel_size": k, "dilation": d}
    y1 = run_op(library, x, wt, threads=1, attributes=attributes)
    y2 = run_op(library, x, wt, threads=2, attributes=attributes)
    ref = dynamic_channelwise_conv_ref(x, wt, k, d)
    assert y1.dtype == np.float32 and y1.shape == (n, c, h, w)
    scale = max(1.0, float(np.abs(ref).max()))
    assert float(np.abs(y1 - ref).max()) <= 1e-5 * scale
    np.testing.assert_array_equal(y1, y2)


def test_default_attributes_are_k3_d1(library: Path) -> None:
    x, wt = random_inputs(1, 6, 9, 8, 3, 3, seed=1)
    y = run_op(library, x, wt, attributes={})
    ref = dynamic_channelwise_conv_ref(x, wt, 3, 1)
    assert float(np.abs(y - ref).max()) <= 1e-5 * max(1.0, float(np.abs(ref).max()))


@pytest.mark.parametrize(("n", "c", "h", "w", "k", "d", "g"), [
    (1, 8, 7, 9, 3, 1, 8),
    (2, 8, 13, 21, 3, 2, 2),
    (1, 4, 3, 2, 5, 2, 1),
    (1, 16, 12, 70, 5, 1, 4),
])
def test_float16_matches_reference(library: Path, n: int, c: int, h: int, w: int, k: int, d: int,
                                   g: int) -> None:
    x, wt = random_inputs(n, c, h, w, k, g, seed=2, dtype=np.float16)
    y1 = run_op(library, x, wt, threads=1, attributes={"kernel_size": k, "dilation": d})
    y2 = run_op(library, x, wt, threads=2, attributes={"kernel_size": k, "dilation": d})
    # float32 accumulation of the float16 values: the only error left is Y's rounding
    ref = dynamic_channelwise_conv_ref(x.astype(np.float32), wt.astype(np.float32), k, d)
    assert y1.dtype == np.float16
    np.testing.assert_allclose(y1.astype(np.float32), ref, rtol=2**-10, atol=2**-14)
    np.testing.assert_array_equal(y1, y2)


def test_float16_conversions_are_exact_for_every_value(library: Path) -> None:
    # K = 1: Y = X * W in float32, rounded to float16 once; all 65536 half values of X
    x = np.arange(65536, dtype=np.uint16).view(np.float16).reshape(1, 1, 256, 256)
    rng = np.random.default_rng(3)
    for w in (np.ones_like(x), rng.uniform(0.25, 4.0, x.shape).astype(np.float16),
              rng.uniform(-1e-3, 1e-3, x.shape).astype(np.float16)):
        y = run_op(library, x, w, attributes={"kernel_size": 1})
        with np.errstate(all="ignore"):
            ref = (x.astype(np.float32) * w.astype(np.float32)).astype(np.float16)
        nan = np.isnan(ref)
        np.testing.assert_array_equal(np.isnan(y), nan)
        np.testing.assert_array_equal(y[~nan], ref[~nan])


def test_tensorrt_form_attributes_are_ignored(library: Path) -> None:
    x, wt = random_inputs(1, 8, 7, 9, 3, 2, seed=4)
    attributes = {"kernel_size": 3, "dilation": 1, "plugin_version": "1",
                  "plugin_namespace": ""}
    y = run_op(library, x, wt, attributes=attributes)
    ref = dynamic_channelwise_conv_ref(x, wt, 3, 1)
    assert float(np.abs(y - ref).max()) <= 1e-5 * max(1.0, float(np.abs(ref).max()))


@pytest.mark.parametrize(("x_shape", "w_shape", "message"), [
    ((1, 6, 5, 5), (1, 4 * 9, 5, 5), r"X has C=6 channels, not divisible by the G=4"),
    ((1, 4, 5, 5), (1, 10, 5, 5), r"W has 10 channels, not a positive multiple of kernel_size"),
    ((1, 4, 5, 5), (1, 0, 5, 5), r"W has 0 channels"),
    ((1, 4, 5, 5), (2, 36, 5, 5), r"batch mismatch: X \(1, 4, 5, 5\) has N=1"),
    ((1, 4, 5, 5), (1, 36, 5, 4), r"spatial size mismatch: X \(1, 4, 5, 5\) is 5x5"),
    ((1, 4, 5, 5), (1, 36, 4, 5), r"spatial size mismatch"),
    ((4, 5, 5), (1, 36, 5, 5), r"input X must be 4-D \(N, C, H, W\), got shape \(4, 5, 5\)"),
    ((1, 4, 5, 5), (36, 5, 5), r"input W must be 4-D"),
])
def test_bad_shapes_fail_with_a_message_naming_the_problem(
        library: Path, x_shape: tuple[int, ...], w_shape: tuple[int, ...], message: str) -> None:
    session = make_session(library, make_model(attributes={"kernel_size": 3}))
    x = np.zeros(x_shape, np.float32)
    w = np.zeros(w_shape, np.float32)
    with pytest.raises(Exception, match=message):
        session.run(None, {"X": x, "W": w})


@pytest.mark.parametrize(("attributes", "message"), [
    ({"kernel_size": 4}, r"kernel_size must be an odd integer >= 1, got 4"),
    ({"kernel_size": 0}, r"kernel_size must be an odd integer >= 1, got 0"),
    ({"dilation": 0}, r"dilation must be an integer >= 1, got 0"),
    ({"kernel_size": 3.0}, r"attribute kernel_size must be an int"),
])
def test_bad_attributes_fail_with_a_message_naming_the_problem(library: Path, attributes: dict,
                                                               message: str) -> None:
    x, wt = random_inputs(1, 4, 5, 5, 3, 4)
    with pytest.raises(Exception, match=message):
        run_op(library, x, wt, attributes=attributes)


def test_mixed_dtypes_are_rejected(library: Path) -> None:
    x, wt = random_inputs(1, 4, 5, 5, 3, 4)
    node = helper.make_node("DynamicChannelwiseConv", ["X", "W"], ["Y"], domain="dfm")
    graph = helper.make_graph(
        [node], "mixed",
        [helper.make_tensor_value_info("X", TensorProto.FLOAT, None),
         helper.make_tensor_value_info("W", TensorProto.FLOAT16, None)],
        [helper.make_tensor_value_info("Y", TensorProto.FLOAT, None)],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18),
                                                    helper.make_opsetid("dfm", 1)])
    with pytest.raises(Exception, match="DynamicChannelwiseConv"):
        session = make_session(library, model.SerializeToString())
        session.run(None, {"X": x, "W": wt.astype(np.float16)})


# --- QLinearDynamicChannelwiseConv ----------------------------------------------------------

_Q_TYPE = {np.uint8: TensorProto.UINT8, np.int8: TensorProto.INT8}


def make_qlinear_models(x_type: type, y_type: type, params: tuple[float, int, float, int], *,
                        attributes: dict | None = None) -> tuple[bytes, bytes]:
    """(ORT's DequantizeLinear -> DynamicChannelwiseConv -> QuantizeLinear, the one
    QLinearDynamicChannelwiseConv node): X (8-bit), W (float) -> Y (8-bit), with
    ``params`` = (x_scale, x_zero_point, y_scale, y_zero_point) as scalar initializers."""
    sx, zx, sy, zy = params
    inits = [helper.make_tensor("sx", TensorProto.FLOAT, [], [sx]),
             helper.make_tensor("zx", _Q_TYPE[x_type], [], [zx]),
             helper.make_tensor("sy", TensorProto.FLOAT, [], [sy]),
             helper.make_tensor("zy", _Q_TYPE[y_type], [], [zy])]
    inputs = [helper.make_tensor_value_info("X", _Q_TYPE[x_type], None),
              helper.make_tensor_value_info("W", TensorProto.FLOAT, None)]
    outputs = [helper.make_tensor_value_info("Y", _Q_TYPE[y_type], None)]
    attrs = attributes or {}
    chain = [helper.make_node("DequantizeLinear", ["X", "sx", "zx"], ["xf"]),
             helper.make_node("DynamicChannelwiseConv", ["xf", "W"], ["yf"], domain="dfm",
                              **attrs),
             helper.make_node("QuantizeLinear", ["yf", "sy", "zy"], ["Y"])]
    fused = [helper.make_node("QLinearDynamicChannelwiseConv", ["X", "sx", "zx", "W", "sy", "zy"],
                              ["Y"], domain="dfm", **attrs)]
    opsets = [helper.make_opsetid("", 18), helper.make_opsetid("dfm", 1)]
    return tuple(helper.make_model(helper.make_graph(nodes, "q", inputs, outputs, inits),
                                   opset_imports=opsets).SerializeToString()
                 for nodes in (chain, fused))


def _eight_bit(rng: np.random.Generator, shape: tuple[int, ...], dtype: type) -> np.ndarray:
    info = np.iinfo(dtype)
    return rng.integers(info.min, info.max + 1, shape).astype(dtype)


@pytest.mark.parametrize(("x_type", "y_type"), [(np.uint8, np.uint8), (np.uint8, np.int8),
                                                (np.int8, np.uint8), (np.int8, np.int8)])
@pytest.mark.parametrize(("n", "c", "h", "w", "k", "d", "g"), [
    (2, 8, 13, 17, 3, 1, 4),    # batch 2, G = C/2
    (1, 8, 7, 9, 5, 2, 8),      # K = 5, d = 2, G = C
    (1, 16, 40, 61, 3, 1, 2),   # row blocks, 8 channels per kernel
])
def test_qlinear_equals_ort_dequantize_dfm_quantize(library: Path, x_type: type, y_type: type,
                                                    n: int, c: int, h: int, w: int, k: int,
                                                    d: int, g: int) -> None:
    """The fused node gives the same 8-bit values, bit for bit, as ORT's own
    DequantizeLinear -> float kernel -> QuantizeLinear, on 1 and 2 threads; and within one
    step of the numpy reference quantised independently (the float sums' order differs)."""
    rng = np.random.default_rng(c + k + d)
    x = _eight_bit(rng, (n, c, h, w), x_type)
    wt = rng.normal(0.0, 0.4, (n, g * k * k, h, w)).astype(np.float32)
    params = (0.037, 3 if x_type is np.uint8 else -5, 0.05, 131 if y_type is np.uint8 else 2)
    chain, fused = make_qlinear_models(x_type, y_type, params,
                                       attributes={"kernel_size": k, "dilation": d})
    feed = {"X": x, "W": wt}
    want = make_session(library, chain).run(None, feed)[0]
    got1 = make_session(library, fused, threads=1).run(None, feed)[0]
    got2 = make_session(library, fused, threads=2).run(None, feed)[0]
    assert got1.dtype == np.dtype(y_type) and got1.shape == (n, c, h, w)
    np.testing.assert_array_equal(got1, want)
    np.testing.assert_array_equal(got2, want)
    info = np.iinfo(y_type)
    assert (got1 == info.min).any() and (got1 == info.max).any()     # both ends saturate
    sx, zx, sy, zy = params
    real = dynamic_channelwise_conv_ref((x.astype(np.float64) - zx) * sx, wt.astype(np.float64),
                                        k, d)
    ref = np.clip(np.rint(real / sy) + zy, info.min, info.max)
    assert np.abs(got1.astype(np.int64) - ref).max() <= 1
    assert (got1 == ref).mean() > 0.99


@pytest.mark.parametrize(("x_type", "y_type"), [(np.uint8, np.int8), (np.int8, np.uint8)])
def test_qlinear_rounds_half_to_even_and_saturates_for_every_value(library: Path, x_type: type,
                                                                   y_type: type) -> None:
    """K = 1 and W = 1: Y = saturate(round(DQ(X) / y_scale) + y_zero_point). With x_scale
    1.5 and y_scale 1 every odd X - x_zero_point lands on a tie (QuantizeLinear rounds it to
    even), and DQ(X) spans 384 steps, past both ends of Y's range; all 256 values of X,
    against numpy and ORT."""
    x = np.arange(256, dtype=np.uint8).view(x_type).reshape(1, 1, 16, 16)
    wt = np.ones((1, 1, 16, 16), np.float32)
    params = (1.5, 128 if x_type is np.uint8 else 0, 1.0, 128 if y_type is np.uint8 else 0)
    chain, fused = make_qlinear_models(x_type, y_type, params, attributes={"kernel_size": 1})
    got = make_session(library, fused).run(None, {"X": x, "W": wt})[0]
    np.testing.assert_array_equal(got, make_session(library, chain).run(None, {"X": x, "W": wt})[0])
    sx, zx, sy, zy = params
    info = np.iinfo(y_type)
    want = np.clip(np.rint((x.astype(np.float64) - zx) * sx / sy) + zy, info.min, info.max)
    np.testing.assert_array_equal(got.astype(np.int64), want.astype(np.int64))
    assert (got == info.min).sum() > 10 and (got == info.max).sum() > 10


@pytest.mark.parametrize(("change", "message"), [
    ({"sx": np.full(8, 0.1, np.float32)}, r"x_scale must hold one value \(per-tensor"),
    ({"sy": np.array(0.0, np.float32)}, r"x_scale and y_scale must be finite and > 0"),
    # a type no registered kernel takes: ORT's own check, naming the op
    ({"zx": np.array(3, np.int8)}, r"no kernel def matches node inputs"),
    ({"X": np.zeros((1, 8, 5, 5), np.float32)}, r"tensor\(float\).* of input parameter \(X\)"),
    ({"W": np.zeros((1, 10, 5, 5), np.float32)}, r"W has 10 channels, not a positive multiple"),
])
def test_qlinear_bad_inputs_fail_with_a_message_naming_the_problem(library: Path, change: dict,
                                                                  message: str) -> None:
    """Each error names the op and the problem: the kernel's own checks of the values (every
    input a graph input here) and ORT's of the types against the registered kernels."""
    values = {"X": np.zeros((1, 8, 5, 5), np.uint8), "sx": np.array(0.1, np.float32),
              "zx": np.array(3, np.uint8), "W": np.zeros((1, 36, 5, 5), np.float32),
              "sy": np.array(0.2, np.float32), "zy": np.array(0, np.uint8), **change}
    types = {np.dtype(np.uint8): TensorProto.UINT8, np.dtype(np.int8): TensorProto.INT8,
             np.dtype(np.float32): TensorProto.FLOAT}
    node = helper.make_node("QLinearDynamicChannelwiseConv", list(values), ["Y"], domain="dfm")
    graph = helper.make_graph(
        [node], "bad", [helper.make_tensor_value_info(k, types[v.dtype], None)
                        for k, v in values.items()],
        [helper.make_tensor_value_info("Y", TensorProto.UINT8, None)])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18),
                                                    helper.make_opsetid("dfm", 1)])
    with pytest.raises(Exception, match="QLinearDynamicChannelwiseConv") as error:
        make_session(library, model.SerializeToString()).run(None, values)
    assert error.match(message)


# --- the build cache ----------------------------------------------------------------------


_PROBE = """
import json, os, sys
import kernels.native as native
path = native.custom_op_library() if sys.argv[1] == "find" else \\
    native.build_custom_op_library(force=True)
st = os.stat(path)
print(json.dumps({"path": str(path), "ino": st.st_ino, "mtime": st.st_mtime_ns,
                  "source": str(native.SOURCE)}))
"""


def _copy_package(root: Path) -> Path:
    """A copy of kernels/native.py, the modules it imports (cache.py, ort_headers.py) and
    its C++ source as a standalone 'kernels' package."""
    package = root / "kernels"
    (package / "csrc").mkdir(parents=True)
    (package / "__init__.py").write_text("", encoding="utf-8")
    for module in ("native.py", "cache.py", "ort_headers.py"):
        shutil.copy2(Path(native.__file__).with_name(module), package / module)
    shutil.copy2(native.SOURCE, package / "csrc" / native.SOURCE.name)
    return package / "csrc" / native.SOURCE.name


def _probe_env(root: Path, cache: Path) -> dict[str, str]:
    headers = native.find_ort_headers()  # fetched or cached by the `library` fixture's build
    env = dict(os.environ)
    env.update(PYTHONPATH=str(root), DFM_EDGE_CACHE=str(cache),
               ORT_INCLUDE_DIR=str(headers.include_dir))
    env.pop("DFM_EDGE_NATIVE_ARCH", None)
    return env


def _probe(env: dict[str, str], mode: str = "find") -> dict:
    result = subprocess.run([sys.executable, "-c", _PROBE, mode], env=env, cwd=env["PYTHONPATH"],
                            capture_output=True, text=True, check=False, timeout=300)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def test_library_is_cached_and_a_changed_source_rebuilds(library: Path, tmp_path: Path) -> None:
    source = _copy_package(tmp_path / "pkg")
    cache = tmp_path / "cache"
    env = _probe_env(tmp_path / "pkg", cache)

    first = _probe(env)
    assert Path(first["source"]) == source
    built = Path(first["path"])
    assert built.parent == cache / "native" and built.is_file()

    second = _probe(env)  # same source and flags: the same file, not rebuilt
    assert (second["path"], second["ino"], second["mtime"]) == (
        first["path"], first["ino"], first["mtime"])

    source.write_text(source.read_text(encoding="utf-8") + "// edited\n", encoding="utf-8")
    third = _probe(env)  # edited source: a new library under a new name
    assert third["path"] != first["path"] and Path(third["path"]).is_file()
    assert built.is_file()  # the stale build is left alone, and not used

    x, wt = random_inputs(1, 8, 7, 9, 3, 2, seed=5)
    y = run_op(Path(third["path"]), x, wt, attributes={"kernel_size": 3})
    ref = dynamic_channelwise_conv_ref(x, wt, 3, 1)
    assert float(np.abs(y - ref).max()) <= 1e-5 * max(1.0, float(np.abs(ref).max()))


def test_concurrent_builds_leave_one_complete_library(library: Path, tmp_path: Path) -> None:
    _copy_package(tmp_path / "pkg")
    cache = tmp_path / "cache"
    env = _probe_env(tmp_path / "pkg", cache)
    procs = [subprocess.Popen([sys.executable, "-c", _PROBE, "build"], env=env,
                              cwd=env["PYTHONPATH"], text=True, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE)
             for _ in range(2)]
    outputs = [proc.communicate(timeout=300) for proc in procs]
    assert all(proc.returncode == 0 for proc in procs), [err for _, err in outputs]
    probes = [json.loads(out) for out, _ in outputs]
    assert all(Path(p["source"]).is_relative_to(tmp_path) for p in probes)
    paths = {p["path"] for p in probes}
    assert len(paths) == 1
    assert sorted(p.name for p in (cache / "native").iterdir()) == [Path(paths.pop()).name]
    x, wt = random_inputs(2, 4, 6, 5, 3, 1, seed=6)
    y = run_op(next((cache / "native").iterdir()), x, wt, attributes={"kernel_size": 3})
    ref = dynamic_channelwise_conv_ref(x, wt, 3, 1)
    assert float(np.abs(y - ref).max()) <= 1e-5 * max(1.0, float(np.abs(ref).max()))


def test_second_call_returns_the_same_library_without_building(library: Path) -> None:
    before = library.stat()
    assert native.custom_op_library() == library
    assert native.custom_op_library(build=False) == library
    after = library.stat()
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)


def test_missing_library_without_build_names_the_command(tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DFM_EDGE_CACHE", str(tmp_path))
    monkeypatch.delenv("ORT_INCLUDE_DIR", raising=False)
    with pytest.raises(native.NativeBuildError, match=r"not built .*run 'edge-kernels build-op'"):
        native.custom_op_library(build=False)


def test_cli_build_op_prints_the_library(library: Path, capsys: pytest.CaptureFixture[str],
                                         tmp_path: Path) -> None:
    assert edge_kernels_main(["build-op"]) == 0
    out = capsys.readouterr()
    assert out.out.strip() == str(library)
    assert "ONNX Runtime headers:" in out.err and f"already built: {library}" in out.err
    assert edge_kernels_main(["build-op", "--include-dir", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("edge-kernels: error: --include-dir") and "\n" not in err
