"""The CUDA build of the op (kernels/cuda_build.py, kernels/csrc/*.cu, the index header).

Without a GPU: the CUDA kernel's per-element arithmetic (dynamic_channelwise_conv_index.h)
compiled with the host compiler against the numpy reference; the nvcc build of the
library carries SASS for sm_87 and sm_90, exports RegisterCustomOps and the C launcher,
and its CPU-provider kernel runs in a real onnxruntime session. Skipped where nvcc or a
C++ compiler is missing (CI has both).
"""

from __future__ import annotations

import ctypes
import shutil

import numpy as np
import pytest

from edge.cli.kernels import main as edge_kernels_main
from kernels import cuda_build
from tests.helpers.dcconv_reference import dynamic_channelwise_conv_ref

HAS_CXX = any(shutil.which(name) for name in ("g++", "c++", "clang++"))
HAS_NVCC = bool(shutil.which("nvcc") or shutil.which("/usr/local/cuda/bin/nvcc"))
needs_cxx = pytest.mark.skipif(not HAS_CXX, reason="no C++ compiler")
needs_nvcc = pytest.mark.skipif(not (HAS_CXX and HAS_NVCC), reason="no nvcc")

# (N, C, G, H, W, K, dilation): grouped, G = C, G = 1, dilated, K = 1/3/5/7/9, odd sizes,
# padding wider than the image
CASES = [
    (2, 6, 3, 7, 9, 3, 2),
    (1, 4, 4, 5, 11, 5, 1),
    (1, 8, 1, 9, 5, 3, 3),
    (1, 3, 3, 3, 5, 1, 1),
    (1, 2, 1, 4, 6, 7, 1),
    (1, 4, 2, 6, 7, 9, 1),
    (1, 32, 2, 5, 3, 3, 1),
]


@pytest.fixture(scope="module")
def host() -> ctypes.CDLL:
    lib = ctypes.CDLL(str(cuda_build.host_parity_library()))
    i64 = ctypes.c_int64
    lib.dfm_dcconv_host.argtypes = [ctypes.c_void_p] * 3 + [i64] * 7 + [ctypes.c_int] * 2
    lib.dfm_dcconv_host.restype = ctypes.c_int
    return lib


def run_host(lib: ctypes.CDLL, x: np.ndarray, w: np.ndarray, g: int, k: int, d: int,
             *, generic: bool = False) -> np.ndarray:
    y = np.full_like(x, np.nan)
    n, c, h, wd = x.shape
    code = lib.dfm_dcconv_host(x.ctypes.data, w.ctypes.data, y.ctypes.data, n, c, g, h, wd, k,
                               d, int(x.dtype == np.float16), int(generic))
    assert code == 0
    return y


def inputs(case, dtype=np.float32, seed=0):
    n, c, g, h, w, k, _ = case
    rng = np.random.default_rng(seed)
    return (rng.standard_normal((n, c, h, w)).astype(dtype),
            rng.standard_normal((n, g * k * k, h, w)).astype(dtype))


@needs_cxx
@pytest.mark.parametrize("case", CASES, ids=lambda c: "N{}C{}G{}_{}x{}_K{}d{}".format(*c))
def test_index_header_fp32_equals_numpy(host, case):
    x, w = inputs(case)
    _, _, g, _, _, k, d = case
    ref = dynamic_channelwise_conv_ref(x.astype(np.float64), w.astype(np.float64), k, d)
    for generic in (False, True):
        got = run_host(host, x, w, g, k, d, generic=generic)
        rel = np.abs(got - ref).max() / np.abs(ref).max()
        assert rel <= 1e-6, (generic, rel)
    # registers (compile-time K) and the per-tap path add the same taps in the same order
    assert np.array_equal(run_host(host, x, w, g, k, d), run_host(host, x, w, g, k, d,
                                                                 generic=True))


@needs_cxx
@pytest.mark.parametrize("case", CASES[:3], ids=lambda c: "N{}C{}G{}_K{}d{}".format(*c[:3], *c[5:]))
def test_index_header_fp16_fp32_accumulation(host, case):
    x, w = inputs(case, np.float16, seed=1)
    _, _, g, _, _, k, d = case
    ref = dynamic_channelwise_conv_ref(x.astype(np.float64), w.astype(np.float64), k, d)
    got = run_host(host, x, w, g, k, d).astype(np.float64)
    assert np.abs(got - ref).max() / np.abs(ref).max() <= 1e-2
    # fp32 accumulation: only the final rounding to half differs from the float64 sum
    assert np.array_equal(got, ref.astype(np.float16).astype(np.float64)) or \
        np.abs(got - ref).max() <= np.abs(ref).max() * 2 ** -10


@needs_cxx
def test_bad_shape_is_refused(host):
    x, w = inputs((1, 6, 3, 4, 4, 3, 1))
    y = np.zeros_like(x)
    assert host.dfm_dcconv_host(x.ctypes.data, w.ctypes.data, y.ctypes.data, 1, 6, 4, 4, 4, 3,
                                1, 0, 0) == 1          # G = 4 does not divide C = 6
    assert host.dfm_dcconv_host(x.ctypes.data, w.ctypes.data, y.ctypes.data, 1, 6, 3, 4, 4, 2,
                                1, 0, 0) == 1          # even K


@pytest.mark.parametrize(("given", "want"), [("87,90", ("87", "90")), ("sm_90, 8.7", ("87", "90")),
                                             (["86", "sm_86"], ("86",))])
def test_resolve_arches(given, want):
    assert cuda_build.resolve_arches(given) == want


@pytest.mark.parametrize("bad", ["ampere", "sm_3", ""])
def test_resolve_arches_rejects_non_arches(bad):
    with pytest.raises(ValueError, match="arch"):
        cuda_build.resolve_arches(bad)


def test_default_arches_cover_orin_and_hopper(monkeypatch):
    monkeypatch.delenv("DFM_EDGE_CUDA_ARCHS", raising=False)
    assert {"87", "90"} <= set(cuda_build.resolve_arches())
    monkeypatch.setenv("DFM_EDGE_CUDA_ARCHS", "86")
    assert cuda_build.resolve_arches() == ("86",)


@pytest.fixture(scope="module")
def cuda_library():
    return cuda_build.build_cuda_op_library(arches="87,90")


@needs_nvcc
def test_library_carries_device_code_for_the_default_arches(cuda_library):
    found = cuda_build.fatbin_arches(cuda_library)
    assert ("sass", 87) in found and ("sass", 90) in found
    assert ("ptx", 90) in found                     # newer GPUs JIT the PTX
    assert cuda_build.cuda_op_library() == cuda_library


@needs_nvcc
def test_library_registers_both_providers_and_exports_the_launcher(cuda_library):
    symbols = cuda_build.exported_symbols(cuda_library)
    assert {"RegisterCustomOps", "dfm_dynamic_channelwise_conv_cuda",
            "dfm_cuda_error_string", "DfmKernelList"} <= symbols
    cpu = ([f"DynamicChannelwiseConv/CPUExecutionProvider/{t}" for t in ("float32", "float16")]
           + [f"QLinearDynamicChannelwiseConv/CPUExecutionProvider/{x}->{y}"
              for x in ("uint8", "int8") for y in ("uint8", "int8")]
           + [f"QLinearMixture/CPUExecutionProvider/{a}x{b}->{y}"
              for a in ("uint8", "int8") for b in ("uint8", "int8") for y in ("uint8", "int8")])
    assert _kernels(cuda_library) == cpu + [f"DynamicChannelwiseConv/CUDAExecutionProvider/{t}"
                                            for t in ("float32", "float16")]
    # the CPU-only build has no device code at all
    from kernels.native import custom_op_library

    assert cuda_build.fatbin_arches(custom_op_library()) == []
    assert _kernels(custom_op_library()) == cpu


def _kernels(path) -> list[str]:
    """The kernels a library registers, read through its OrtCustomOp callbacks."""
    lib = ctypes.CDLL(str(path))
    lib.DfmKernelList.restype = ctypes.c_char_p
    return [k for k in lib.DfmKernelList().decode().split(";") if k]


@needs_nvcc
def test_cuda_library_runs_its_cpu_kernel_in_onnxruntime(cuda_library):
    """Both kernels register; on a CPU session ORT takes the CPU one (parity with numpy)."""
    ort = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    from tests.kernels.test_native import make_model

    options = ort.SessionOptions()
    options.register_custom_ops_library(str(cuda_library))
    session = ort.InferenceSession(make_model(attributes={"dilation": 2}), options,
                                   providers=["CPUExecutionProvider"])
    x, w = inputs((1, 6, 3, 7, 9, 3, 2))
    y = session.run(None, {"X": x, "W": w})[0]
    np.testing.assert_allclose(y, dynamic_channelwise_conv_ref(x, w, 3, 2), rtol=1e-5, atol=1e-5)


@needs_nvcc
def test_build_op_cuda_cli(cuda_library, capsys):
    assert edge_kernels_main(["build-op", "--cuda", "--arch", "90,87"]) == 0
    assert capsys.readouterr().out.strip() == str(cuda_library)     # cached, not rebuilt
    assert edge_kernels_main(["build-op", "--cuda", "--arch", "volta"]) == 2
    assert "--arch volta" in capsys.readouterr().err
    assert edge_kernels_main(["build-op", "--arch", "87"]) == 2
    assert "add --cuda" in capsys.readouterr().err


def test_elf_parser_refuses_other_files(tmp_path):
    path = tmp_path / "x.so"
    path.write_bytes(b"not an elf file at all" * 4)
    with pytest.raises(ValueError, match="ELF64"):
        cuda_build.fatbin_arches(path)
