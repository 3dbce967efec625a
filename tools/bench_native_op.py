"""Benchmark DynamicChannelwiseConv: the native ONNX Runtime kernel against torch and
standard-ONNX-op decompositions, at RTFNet-50's five fusion-point shapes.

Shapes: a 320x480 input, batch 1, C=64 at 160x240, 256 at 80x120, 512 at 40x60,
1024 at 20x30 and 2048 at 10x15, each with G = C (one kernel per channel) and
G = C/16, K = 3, d = 1 (plus, marked *, BRIEF §8's C=256 at 40x60, outside the
totals). Every method runs with the same number of threads (ORT
intra-op threads / torch.set_num_threads); the figures are medians of --runs
timed calls after --warmup untimed ones, in milliseconds. Not run by CI.

Methods:
  native         the dfm custom-op library, one DynamicChannelwiseConv node
  torch-unfold   F.unfold to (N, C, K*K, H*W), times W broadcast per group, sum
  torch-slices   F.pad, then K*K shifted slices accumulated with addcmul_
  ort-slice-sum  Pad, Reshape (N,G,C/G,H+2p,W+2p), Split W into K*K taps,
                 K*K x (Slice, Mul), one Sum, Reshape
  ort-slice-add  the same with a chain of K*K-1 Add nodes instead of Sum
  ort-im2col     depthwise Conv with a one-hot (C*K*K, 1, K, K) kernel (group C,
                 im2col), Reshape (N,G,C/G,K*K,H*W), Mul by W as
                 (N,G,1,K*K,H*W), ReduceSum over the taps, Reshape

Usage:
    python tools/bench_native_op.py [--threads 2] [--runs 25] [--warmup 5]
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import torch
import torch.nn.functional as F  # noqa: N812
from onnx import TensorProto, helper, numpy_helper

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from edge.timing import median_ms  # noqa: E402
from kernels.native import custom_op_library  # noqa: E402

SHAPES: list[tuple[int, int, int]] = [
    (64, 160, 240),
    (256, 80, 120),
    (512, 40, 60),
    (1024, 20, 30),
    (2048, 10, 15),
]
BRIEF_SHAPE = (256, 40, 60)  # BRIEF §8's measurement shape: printed with a *, not in the totals
K = 3
DILATION = 1
ORT_METHODS = ("native", "ort-slice-sum", "ort-slice-add", "ort-im2col")
TORCH_METHODS = ("torch-unfold", "torch-slices")
METHODS = ("native", *TORCH_METHODS, *ORT_METHODS[1:])


# --- torch references --------------------------------------------------------------------


def torch_unfold(x: torch.Tensor, w: torch.Tensor, k: int, d: int) -> torch.Tensor:
    """x (N, C, H, W), w (N, G*k*k, H, W) float32 -> (N, C, H, W) via F.unfold."""
    n, c, h, wd = x.shape
    g = w.shape[1] // (k * k)
    pad = (k - 1) // 2 * d
    cols = F.unfold(x, k, dilation=d, padding=pad).view(n, g, c // g, k * k, h * wd)
    return (cols * w.view(n, g, 1, k * k, h * wd)).sum(3).view(n, c, h, wd)


def torch_slices(x: torch.Tensor, w: torch.Tensor, k: int, d: int) -> torch.Tensor:
    """x (N, C, H, W), w (N, G*k*k, H, W) float32 -> (N, C, H, W) via shifted slices."""
    n, c, h, wd = x.shape
    g = w.shape[1] // (k * k)
    pad = (k - 1) // 2 * d
    xp = F.pad(x, (pad, pad, pad, pad)).view(n, g, c // g, h + 2 * pad, wd + 2 * pad)
    w5 = w.view(n, g, k * k, h, wd)
    out = torch.zeros(n, g, c // g, h, wd)
    for i in range(k):
        for j in range(k):
            t = i * k + j
            out.addcmul_(xp[..., i * d:i * d + h, j * d:j * d + wd], w5[:, :, t:t + 1])
    return out.view(n, c, h, wd)


# --- ONNX graphs ---------------------------------------------------------------------------


def _model(nodes: list[onnx.NodeProto], inits: list[onnx.TensorProto], shape_x: list[int],
           shape_w: list[int], custom: bool = False) -> bytes:
    graph = helper.make_graph(
        nodes, "dcconv",
        [helper.make_tensor_value_info("X", TensorProto.FLOAT, shape_x),
         helper.make_tensor_value_info("W", TensorProto.FLOAT, shape_w)],
        [helper.make_tensor_value_info("Y", TensorProto.FLOAT, shape_x)],
        initializer=inits,
    )
    opsets = [helper.make_opsetid("", 18)]
    if custom:
        opsets.append(helper.make_opsetid("dfm", 1))
    return helper.make_model(graph, opset_imports=opsets).SerializeToString()


def _i64(name: str, values: list[int]) -> onnx.TensorProto:
    return numpy_helper.from_array(np.asarray(values, dtype=np.int64), name)


def native_model(n: int, c: int, h: int, w: int, g: int, k: int, d: int) -> bytes:
    node = helper.make_node("DynamicChannelwiseConv", ["X", "W"], ["Y"], domain="dfm",
                            kernel_size=k, dilation=d)
    return _model([node], [], [n, c, h, w], [n, g * k * k, h, w], custom=True)


def slice_model(n: int, c: int, h: int, w: int, g: int, k: int, d: int, use_sum: bool) -> bytes:
    pad = (k - 1) // 2 * d
    hp, wp = h + 2 * pad, w + 2 * pad
    inits = [
        _i64("pads", [0, 0, pad, pad, 0, 0, pad, pad]),
        _i64("shape_x5", [n, g, c // g, hp, wp]),
        _i64("shape_w5", [n, g, k * k, h, w]),
        _i64("shape_y", [n, c, h, w]),
        _i64("axes", [3, 4]),
    ]
    nodes = [
        helper.make_node("Pad", ["X", "pads"], ["xp"]),
        helper.make_node("Reshape", ["xp", "shape_x5"], ["xp5"]),
        helper.make_node("Reshape", ["W", "shape_w5"], ["wt5"]),
        helper.make_node("Split", ["wt5"], [f"w{t}" for t in range(k * k)], axis=2,
                         num_outputs=k * k),
    ]
    products = []
    for i in range(k):
        for j in range(k):
            t = i * k + j
            # ends relative to the padded size: the graph is valid for any H, W
            end_h = i * d - 2 * pad if i * d - 2 * pad < 0 else 2**62
            end_w = j * d - 2 * pad if j * d - 2 * pad < 0 else 2**62
            inits += [_i64(f"s{t}", [i * d, j * d]), _i64(f"e{t}", [end_h, end_w])]
            nodes += [
                helper.make_node("Slice", ["xp5", f"s{t}", f"e{t}", "axes"], [f"x{t}"]),
                helper.make_node("Mul", [f"x{t}", f"w{t}"], [f"p{t}"]),
            ]
            products.append(f"p{t}")
    if use_sum:
        nodes.append(helper.make_node("Sum", products, ["acc"]))
    else:
        acc = products[0]
        for t, name in enumerate(products[1:], start=1):
            out = "acc" if t == len(products) - 1 else f"a{t}"
            nodes.append(helper.make_node("Add", [acc, name], [out]))
            acc = out
    nodes.append(helper.make_node("Reshape", ["acc", "shape_y"], ["Y"]))
    return _model(nodes, inits, [n, c, h, w], [n, g * k * k, h, w])


def im2col_model(n: int, c: int, h: int, w: int, g: int, k: int, d: int) -> bytes:
    pad = (k - 1) // 2 * d
    onehot = np.zeros((c * k * k, 1, k, k), dtype=np.float32)
    for ch in range(c):
        for t in range(k * k):
            onehot[ch * k * k + t, 0, t // k, t % k] = 1.0
    inits = [
        numpy_helper.from_array(onehot, "onehot"),
        _i64("cols6", [0, g, c // g, k * k, -1]),
        _i64("w6", [0, g, 1, k * k, -1]),
        _i64("taps", [3]),
    ]
    nodes = [
        helper.make_node("Conv", ["X", "onehot"], ["cols"], group=c, kernel_shape=[k, k],
                         pads=[pad, pad, pad, pad], dilations=[d, d]),
        helper.make_node("Reshape", ["cols", "cols6"], ["cols5"]),
        helper.make_node("Reshape", ["W", "w6"], ["wt5"]),
        helper.make_node("Mul", ["cols5", "wt5"], ["prod"]),
        helper.make_node("ReduceSum", ["prod", "taps"], ["acc"], keepdims=0),
        helper.make_node("Shape", ["X"], ["xshape"]),
        helper.make_node("Reshape", ["acc", "xshape"], ["Y"]),
    ]
    return _model(nodes, inits, [n, c, h, w], [n, g * k * k, h, w])


# --- timing ----------------------------------------------------------------------------------


def _ort_runner(model: bytes, x: np.ndarray, w: np.ndarray, threads: int,
                library: Path | None) -> tuple[Callable[[], object], np.ndarray]:
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    if library is not None:
        options.register_custom_ops_library(str(library))
    session = ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])
    out = np.empty_like(x)
    binding = session.io_binding()
    binding.bind_cpu_input("X", x)
    binding.bind_cpu_input("W", w)
    binding.bind_output("Y", "cpu", 0, np.float32, list(out.shape), out.ctypes.data)

    def run() -> None:
        session.run_with_iobinding(binding)

    return run, out


def bench_shape(c: int, h: int, w: int, g: int, threads: int, runs: int, warmup: int,
                library: Path) -> dict[str, float]:
    rng = np.random.default_rng(0)
    x = rng.standard_normal((1, c, h, w), dtype=np.float32)
    wt = rng.standard_normal((1, g * K * K, h, w), dtype=np.float32)
    results: dict[str, float] = {}
    outputs: dict[str, np.ndarray] = {}
    builders = {
        "native": (native_model(1, c, h, w, g, K, DILATION), library),
        "ort-slice-sum": (slice_model(1, c, h, w, g, K, DILATION, use_sum=True), None),
        "ort-slice-add": (slice_model(1, c, h, w, g, K, DILATION, use_sum=False), None),
        "ort-im2col": (im2col_model(1, c, h, w, g, K, DILATION), None),
    }
    for name, (model, lib) in builders.items():
        run, out = _ort_runner(model, x, wt, threads, lib)
        results[name] = median_ms(run, runs, warmup)
        outputs[name] = out.copy()
    xt, wtt = torch.from_numpy(x), torch.from_numpy(wt)
    with torch.inference_mode():
        for name, fn in (("torch-unfold", torch_unfold), ("torch-slices", torch_slices)):
            results[name] = median_ms(lambda fn=fn: fn(xt, wtt, K, DILATION), runs, warmup)
            outputs[name] = fn(xt, wtt, K, DILATION).numpy()
    scale = max(1.0, float(np.abs(outputs["torch-unfold"]).max()))
    for name, out in outputs.items():
        err = float(np.abs(out - outputs["torch-unfold"]).max()) / scale
        if err > 1e-5:
            raise SystemExit(
                f"{name} disagrees with torch-unfold at C={c} {h}x{w} G={g}: {err:.2e}"
            )
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--runs", type=int, default=25)
    parser.add_argument("--warmup", type=int, default=5)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    library = custom_op_library()
    print(f"onnxruntime {ort.__version__}, torch {torch.__version__}, threads {args.threads}, "
          f"median of {args.runs} runs, ms; library {library.name}")
    for label, group_of in (("G = C", lambda c: c), ("G = C/16", lambda c: c // 16)):
        print(f"\n{label}, K={K}, d={DILATION}")
        header = f"{'C x H x W':>16} " + " ".join(f"{m:>13}" for m in METHODS)
        print(header)
        totals = dict.fromkeys(METHODS, 0.0)
        for c, h, w in SHAPES:
            res = bench_shape(c, h, w, group_of(c), args.threads, args.runs, args.warmup,
                              library)
            for m in METHODS:
                totals[m] += res[m]
            print(f"{f'{c}x{h}x{w}':>16} " + " ".join(f"{res[m]:13.3f}" for m in METHODS))
        print(f"{'total':>16} " + " ".join(f"{totals[m]:13.3f}" for m in METHODS))
        c, h, w = BRIEF_SHAPE
        res = bench_shape(c, h, w, group_of(c), args.threads, args.runs, args.warmup, library)
        print(f"{f'{c}x{h}x{w}*':>16} " + " ".join(f"{res[m]:13.3f}" for m in METHODS))
        best_std = min(ORT_METHODS[1:], key=lambda m: totals[m])
        print(f"native vs torch-unfold: {totals['torch-unfold'] / totals['native']:.2f}x, "
              f"vs torch-slices: {totals['torch-slices'] / totals['native']:.2f}x, "
              f"vs best standard-op form ({best_std}): "
              f"{totals[best_std] / totals['native']:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
