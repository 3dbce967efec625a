"""The machine's own limits through ONNX Runtime: fp32 and int8 GEMM peaks and memory bandwidth.

A benchmark's figure means little without the limit of the machine it ran
on (these machines differ from day to day: AVX2-only AMD EPYC, AVX-512 VNNI
Intel or AMD). :func:`measure_roofline` measures, with the same intra-op
threads as the model it is compared with:

- **fp32 peak**: the best of a large ``MatMul`` (``M x K x N`` =
  1024 x 2048 x 2048, MLAS SGEMM) and a 3x3 ``Conv`` (256 -> 256 channels
  at 40 x 60, ORT's NCHWc kernels), in GMAC/s (one multiply-accumulate =
  2 FLOP).
- **int8 peak**: the same shapes as ``MatMulInteger`` (uint8 x int8, what
  ORT's QDQ models with uint8 activations run) and ``QLinearConv``.
- **the int8/fp32 ratio**: the GEMM ratio (``MatMulInteger`` over
  ``MatMul``), the figure issue 17's INT8 target is relative to, and the
  conv ratio beside it.
- **memory bandwidth**: an ``Add`` of two 64 MiB float tensors into a third
  (3 x 64 MiB moved per run, well beyond any L3 cache here), in GB/s.

Each probe is the minimum over ``runs`` timed runs after two warm-ups (the
uncontended cost: a shared machine's load only ever adds time). The
figures of one call are comparable with a model timed in the same process.

Tested by ``tests/profile/test_roofline.py`` (MAC counts of the probes against
their shapes; the peaks positive and the int8 GEMM exact against numpy).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["Probe", "Roofline", "achieved", "measure_roofline", "probe_models"]

#: GEMM probe shape (M, K, N).
GEMM_SHAPE = (1024, 2048, 2048)
#: Conv probe shape (channels in = out, height, width), 3x3 kernel, padding 1.
CONV_SHAPE = (256, 40, 60)
#: Elements of each tensor of the bandwidth probe (64 MiB of float32).
STREAM_ELEMENTS = 16 * 1024 * 1024
_OPSET = 17


@dataclasses.dataclass(frozen=True)
class Probe:
    """One timed probe: ``macs`` multiply-accumulates (or ``bytes`` moved) in ``ms``."""

    name: str
    ms: float
    macs: int = 0
    bytes: int = 0

    @property
    def gmacs(self) -> float:
        return self.macs / self.ms / 1e6

    @property
    def gbs(self) -> float:
        return self.bytes / self.ms / 1e6


@dataclasses.dataclass(frozen=True)
class Roofline:
    """The limits :func:`measure_roofline` measured (GMAC/s, GB/s) and its probes."""

    threads: int
    probes: dict[str, Probe]

    @property
    def fp32_gmacs(self) -> float:
        return max(self.probes["fp32_matmul"].gmacs, self.probes["fp32_conv"].gmacs)

    @property
    def int8_gmacs(self) -> float:
        return max(self.probes["int8_matmul"].gmacs, self.probes["int8_conv"].gmacs)

    @property
    def gemm_ratio(self) -> float:
        """int8 / fp32 GEMM throughput (``MatMulInteger`` over ``MatMul``)."""
        return self.probes["int8_matmul"].gmacs / self.probes["fp32_matmul"].gmacs

    @property
    def conv_ratio(self) -> float:
        return self.probes["int8_conv"].gmacs / self.probes["fp32_conv"].gmacs

    @property
    def bandwidth_gbs(self) -> float:
        return self.probes["stream_add"].gbs

    def best(self, other: Roofline) -> Roofline:
        """Per probe the faster of two measurements (e.g. before and after a benchmark)."""
        return Roofline(self.threads, {k: min(p, other.probes[k], key=lambda q: q.ms)
                                       for k, p in self.probes.items()})

    def to_dict(self) -> dict[str, Any]:
        return {"threads": self.threads, "fp32_gmacs": self.fp32_gmacs,
                "int8_gmacs": self.int8_gmacs, "gemm_ratio": self.gemm_ratio,
                "conv_ratio": self.conv_ratio, "bandwidth_gbs": self.bandwidth_gbs,
                "probes": {k: {"ms": p.ms, "gmacs": p.gmacs if p.macs else None,
                               "gbs": p.gbs if p.bytes else None}
                           for k, p in self.probes.items()}}

    def lines(self) -> list[str]:
        """A markdown table of the probes and the derived limits."""
        out = ["| probe | ms (min) | GMAC/s | GB/s |", "|---|---:|---:|---:|"]
        for name, p in self.probes.items():
            rate = f"{p.gmacs:.1f}" if p.macs else "-"
            bw = f"{p.gbs:.1f}" if p.bytes else "-"
            out.append(f"| {name} | {p.ms:.2f} | {rate} | {bw} |")
        out += ["", f"fp32 peak {self.fp32_gmacs:.1f} GMAC/s, int8 peak "
                    f"{self.int8_gmacs:.1f} GMAC/s; int8/fp32 GEMM ratio "
                    f"{self.gemm_ratio:.2f} (conv {self.conv_ratio:.2f}); memory bandwidth "
                    f"{self.bandwidth_gbs:.1f} GB/s ({self.threads} threads)"]
        return out


def achieved(macs: int, ms: float, peak_gmacs: float) -> tuple[float, float]:
    """A model's ``macs`` in ``ms``: (GMAC/s, percent of ``peak_gmacs``)."""
    rate = macs / ms / 1e6
    return rate, 100.0 * rate / peak_gmacs


def probe_models() -> dict[str, tuple[Any, dict[str, np.ndarray], int, int]]:
    """The probe graphs: name -> (ModelProto, feed, MACs, bytes moved).

    Weights and inputs are seeded random values (the time of these kernels does
    not depend on the values); zero points are fixed so the int8 results are
    exact integers a test can check. The int8 weights take 7 bits (-64..63),
    so the results are exact on x86 without VNNI as well, where the kernels add
    pairs of uint8 x int8 products in int16
    (:func:`edge.profile.environment.int8_pairs_saturate`).
    """
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(0)
    m, k, n = GEMM_SHAPE
    c, h, w = CONV_SHAPE

    def model(nodes: list, inputs: list, outputs: list, inits: list) -> onnx.ModelProto:
        graph = helper.make_graph(nodes, "probe", inputs, outputs, inits)
        proto = helper.make_model(graph, opset_imports=[helper.make_opsetid("", _OPSET)])
        proto.ir_version = 8
        return proto

    x_shape = (1, c, h, w)

    def vi(name: str, dtype: int, shape: tuple[int, ...]) -> Any:
        return helper.make_tensor_value_info(name, dtype, list(shape))

    def init(name: str, value: np.ndarray) -> Any:
        return numpy_helper.from_array(value, name)

    gemm_macs, conv_macs = m * k * n, c * c * 9 * h * w
    out: dict[str, tuple[Any, dict[str, np.ndarray], int, int]] = {}
    out["fp32_matmul"] = (
        model([helper.make_node("MatMul", ["A", "B"], ["Y"])], [vi("A", TensorProto.FLOAT, (m, k))],
              [vi("Y", TensorProto.FLOAT, (m, n))],
              [init("B", rng.standard_normal((k, n), dtype=np.float32))]),
        {"A": rng.standard_normal((m, k), dtype=np.float32)}, gemm_macs, 0)
    out["int8_matmul"] = (
        model([helper.make_node("MatMulInteger", ["A", "B", "az", "bz"], ["Y"])],
              [vi("A", TensorProto.UINT8, (m, k))], [vi("Y", TensorProto.INT32, (m, n))],
              [init("B", rng.integers(-64, 64, (k, n), dtype=np.int8)),
               init("az", np.array(128, np.uint8)), init("bz", np.array(0, np.int8))]),
        {"A": rng.integers(0, 256, (m, k), dtype=np.uint8)}, gemm_macs, 0)
    out["fp32_conv"] = (
        model([helper.make_node("Conv", ["X", "W"], ["Y"], pads=[1, 1, 1, 1])],
              [vi("X", TensorProto.FLOAT, x_shape)], [vi("Y", TensorProto.FLOAT, x_shape)],
              [init("W", (0.05 * rng.standard_normal((c, c, 3, 3))).astype(np.float32))]),
        {"X": rng.standard_normal((1, c, h, w), dtype=np.float32)}, conv_macs, 0)
    out["int8_conv"] = (
        model([helper.make_node("QLinearConv", ["X", "xs", "xz", "W", "ws", "wz", "ys", "yz"],
                                ["Y"], pads=[1, 1, 1, 1])],
              [vi("X", TensorProto.UINT8, x_shape)], [vi("Y", TensorProto.UINT8, x_shape)],
              [init("xs", np.array(0.02, np.float32)), init("xz", np.array(128, np.uint8)),
               init("W", rng.integers(-64, 64, (c, c, 3, 3), dtype=np.int8)),
               init("ws", np.full(c, 0.01, np.float32)), init("wz", np.zeros(c, np.int8)),
               init("ys", np.array(0.5, np.float32)), init("yz", np.array(128, np.uint8))]),
        {"X": rng.integers(0, 256, (1, c, h, w), dtype=np.uint8)}, conv_macs, 0)
    e = STREAM_ELEMENTS
    out["stream_add"] = (
        model([helper.make_node("Add", ["A", "B"], ["Y"])],
              [vi("A", TensorProto.FLOAT, (e,)), vi("B", TensorProto.FLOAT, (e,))],
              [vi("Y", TensorProto.FLOAT, (e,))], []),
        {"A": rng.standard_normal(e, dtype=np.float32),
         "B": rng.standard_normal(e, dtype=np.float32)}, 0, 3 * 4 * e)
    return out


def _min_ms(fn: Callable[[], object], runs: int) -> float:
    for _ in range(2):
        fn()
    best = float("inf")
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best * 1e3


def measure_roofline(threads: int, runs: int = 10) -> Roofline:
    """Time every probe of :func:`probe_models` in ORT's CPU provider with ``threads``
    intra-op threads (ORT_ENABLE_ALL, one session at a time); see the module docstring."""
    import onnxruntime as ort

    probes = {}
    for name, (proto, feed, macs, moved) in probe_models().items():
        so = ort.SessionOptions()
        so.intra_op_num_threads = threads
        so.inter_op_num_threads = 1
        so.log_severity_level = 3
        session = ort.InferenceSession(proto.SerializeToString(), so,
                                       providers=["CPUExecutionProvider"])
        probes[name] = Probe(name, _min_ms(lambda s=session, f=feed: s.run(None, f), runs),
                             macs, moved)
        del session
    return Roofline(threads, probes)
