"""Benchmark: INT8 (QDQ) against FP32 in ONNX Runtime on this CPU, and the accuracy delta.

Latency: setup E (DFM-RTFNet) at a realistic size with random seeded
weights, exported in the custom form, quantised by ``edge-calibrate int8``'s
library with several option sets, all timed round-robin (one
``OrtRunner`` per model, same threads, same frame). For each INT8 variant
the table shows how much of it ONNX Runtime fused into integer kernels
(``QLinearConv`` etc. in the session's optimised graph) and what stayed
float between DequantizeLinear / QuantizeLinear.

Roofline: the machine's own limits (:mod:`edge.profile.roofline`: fp32 and
int8 GEMM / conv peaks through ONNX Runtime, memory bandwidth) with the same
threads, measured before and after the model timings (the better of the two
per probe), each model's achieved GMAC/s as a percentage of its precision's
peak, and issue 17's target: the INT8 speed-up against 0.85 x the machine's
int8/fp32 GEMM ratio. ``--nodes`` adds where each model's time goes (ORT's
per-node profiler, summed per op type of the optimised graph); ``--layers N`` its N
slowest convolutions, each one's GMAC/s as a share of its precision's peak, and the
convolution time per band of that share (where a kernel falls short of the GEMM
probes: thin layers, small spatial sizes, float convolutions left in an INT8 graph).

Accuracy: the smoke-trained model (``edge.training.smoke``; trained once and
cached) quantised with the default options and compared with FP32 / FP16 on
its held-out synthetic scenes (the report ``edge-calibrate int8`` writes).

Not part of CI. Run from the repository root:

    python tools/bench_int8.py                       # E, RTFNet-18, 320x480, 2 threads
    python tools/bench_int8.py --depth 50 --iters 5  # E, RTFNet-50
    python tools/bench_int8.py --skip-accuracy --variants default,s8s8
    python tools/bench_int8.py --depth 50 --variants default --skip-accuracy --nodes
    python tools/bench_int8.py --depth 50 --variants default --skip-accuracy --layers 12
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

# the tools folder is not a package: make the repository importable when run as a script
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

#: name -> Int8Options overrides
VARIANTS: dict[str, dict] = {
    "default": {},                          # u8 act, s8 per-channel weights, CPU speed-ups;
                                            # 7-bit weights on x86 without VNNI
    "full-range": {"reduce_range": False},  # 8-bit weights everywhere (the default on VNNI)
    "no-speedups": {"cpu_speedups": False},  # the same without calibration.rewrites
    "uint8-matmul": {"signed_matmul": False},  # without its rule 4 (uint8 x uint8 MatMuls)
    "whole-filters": {"split_filters": False},  # without its rule 7 (wide filters whole)
    "float-dfm": {"qlinear_dfm": False},  # without its rule 8 (DQ -> dfm -> Q, float dfm)
    "matmul-mixture": {"qlinear_mixture": False},  # without rule 9 (ORT's QLinearMatMul)
    "s8s8": {"activation_type": "int8", "symmetric_activations": True},
    "per-tensor": {"per_channel": False},
    "reduce-range": {"reduce_range": True},
    "float-ends": {"exclude": ("first", "last")},
}


def bench_latency(args: argparse.Namespace, work: Path) -> list[dict]:
    from calibration.int8 import Int8Options, quantize_int8
    from calibration.int8.report import _size_mb, round_robin_latency
    from edge.data.synthetic import SceneConfig, write_dataset
    from edge.metadata import ModelMetadata
    from edge.models.summary import summarise
    from edge.preprocess import frame_inputs
    from edge.profile.node_profile import by_op, conv_macs, node_times, optimised_graph
    from edge.profile.roofline import achieved, measure_roofline
    from edge.runtime import read_model_header
    from export import export_onnx

    overrides = {"depth": args.depth}
    if args.dfm_groups:
        overrides["dfm_groups"] = args.dfm_groups
    fp32 = work / f"e{args.depth}.onnx"
    t0 = time.perf_counter()
    export_onnx(args.setup, fp32, form="custom", height=args.height, width=args.width,
                overrides=overrides, verify=False, latency_iters=0, threads=args.threads)
    print(f"exported {args.setup} (RTFNet-{args.depth}) {args.height}x{args.width} in "
          f"{time.perf_counter() - t0:.0f} s", file=sys.stderr)
    data = work / "calib"
    write_dataset(data, SceneConfig(height=args.height, width=args.width), args.frames, seed=7)
    paths = {"fp32": fp32}
    seconds = {}
    for name in args.variants:
        t0 = time.perf_counter()
        opts = Int8Options(**{"frames": args.frames, "fp16": False, "latency_iters": 0,
                              "threads": args.threads, "exclude": (), **VARIANTS[name]})
        quantize_int8(fp32, data, work / f"int8_{name}.onnx", opts)
        seconds[name] = time.perf_counter() - t0
        paths[name] = work / f"int8_{name}.onnx"
        print(f"quantised {name} in {seconds[name]:.0f} s", file=sys.stderr)
    from edge.data.readers import open_dataset

    meta = ModelMetadata.from_props(read_model_header(fp32).metadata)
    feed = frame_inputs(open_dataset(data)[0], meta).feed
    args.roofline = measure_roofline(args.threads)
    latency = round_robin_latency(paths, feed, args.threads, args.iters)
    args.roofline = args.roofline.best(measure_roofline(args.threads))
    macs = summarise([args.setup], height=args.height, width=args.width,
                     overrides=overrides, latency=False)[0].macs
    # the graphs ORT runs: their op counts below, and the convolutions' weights (--layers)
    graphs = {name: optimised_graph(path, args.threads) for name, path in paths.items()}
    if args.nodes or args.layers:
        args.node_rows, args.layer_rows = {}, {}
        for name, path in paths.items():
            times = node_times(path, feed, threads=args.threads, runs=3)
            args.node_rows[name] = by_op(times)
            if args.layers:
                args.layer_rows[name] = (times, conv_macs(graphs[name], times))
    base, cpu_base = latency["fp32"]["median"], latency["fp32"]["cpu_median"]
    rows = []
    for name, lat in latency.items():
        med, cpu_med = lat["median"], lat["cpu_median"]
        ops = collections.Counter(n.op_type for n in graphs[name].node)
        integer = sum(v for k, v in ops.items() if k.startswith(("QLinear", "QGemm",
                                                                  "ConvInteger", "MatMulInteger")))
        peak = args.roofline.fp32_gmacs if name == "fp32" else args.roofline.int8_gmacs
        rate, pct = achieved(macs, lat["min"], peak)
        rows.append({"variant": name, "median_ms": med, "min_ms": lat["min"], "max_ms": lat["max"],
                     "gmacs": rate, "peak_pct": pct, "speedup": base / med,
                     "min_speedup": latency["fp32"]["min"] / lat["min"], "cpu_ms": cpu_med,
                     "cpu_speedup": cpu_base / cpu_med,
                     "integer_ops": integer,
                     "float_conv": ops.get("Conv", 0) + ops.get("FusedConv", 0)
                     + ops.get("NchwcConv", 0),
                     "float_convtranspose": ops.get("ConvTranspose", 0),
                     "dequantize": ops.get("DequantizeLinear", 0),
                     "quantize_s": seconds.get(name),
                     "mb": _size_mb(paths[name])})
    return rows


def bench_accuracy(args: argparse.Namespace, work: Path) -> dict:
    from calibration.int8 import Int8Options, quantize_int8
    from edge.model_config import backbone_name, load_model_config
    from edge.training.smoke import cached_smoke_model

    smoke = cached_smoke_model(progress=True)
    res = quantize_int8(smoke.onnx, smoke.train_dir, work / "smoke.int8.onnx",
                        Int8Options(frames=32, threads=args.threads,
                                    latency_iters=args.iters),
                        eval_data=smoke.test_dir, checkpoint=smoke.checkpoint)
    cfg = load_model_config(smoke.recipe["setup"], smoke.recipe["model"])
    return {**res.report, "model": f"{cfg.setup}, {backbone_name(cfg)}, "
                                   f"{cfg.input_height}x{cfg.input_width}"}


def _print_latency(args: argparse.Namespace, rows: list[dict]) -> None:
    roof = args.roofline
    print(f"\n## roofline: the machine's limits through ONNX Runtime, {args.threads} threads\n")
    print("\n".join(roof.lines()))
    print(f"\n## latency: setup {args.setup}, RTFNet-{args.depth}, {args.height}x{args.width}, "
          f"random weights, custom form, {args.iters} round-robin runs\n")
    print("| variant | wall median ms | wall min ms | speed-up (wall) | CPU ms | speed-up (CPU) "
          "| GMAC/s (min) | % of peak | integer ops | float Conv | float ConvTranspose | "
          "DequantizeLinear | MB |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['variant']} | {r['median_ms']:.1f} | {r['min_ms']:.1f} | "
              f"{r['speedup']:.2f} | {r['cpu_ms']:.1f} | {r['cpu_speedup']:.2f} | "
              f"{r['gmacs']:.1f} | {r['peak_pct']:.0f} | "
              f"{r['integer_ops']} | {r['float_conv']} | {r['float_convtranspose']} | "
              f"{r['dequantize']} | {r['mb']:.1f} |")
    for r in rows[1:]:
        best = max(r["speedup"], r["min_speedup"])
        verdicts = [f"0.85 x {kind} ratio {ratio:.2f} = {0.85 * ratio:.2f}: "
                    f"{'met' if best >= 0.85 * ratio else 'not met'}"
                    for kind, ratio in (("GEMM", roof.gemm_ratio), ("conv", roof.conv_ratio))]
        print(f"\n{r['variant']}: speed-up {r['speedup']:.2f} (median), {r['min_speedup']:.2f} "
              f"(min); issue 17's target {verdicts[0]} (against the conv probes: "
              f"{verdicts[1]})")
    for name, ops in getattr(args, "node_rows", {}).items():
        print(f"\n## where {name}'s time goes (ORT per-node profile, ms per run)\n")
        print("| op type | nodes | ms | % |")
        print("|---|---:|---:|---:|")
        total = sum(ms for _, _, ms in ops) or 1.0
        for op, n, ms in ops[:14]:
            print(f"| {op} | {n} | {ms:.1f} | {100 * ms / total:.0f} |")
    for name, (times, macs) in getattr(args, "layer_rows", {}).items():
        _print_layers(name, times, macs, args.layers, roof.fp32_gmacs, roof.int8_gmacs)


#: Bands of a convolution's share of its precision's peak (--layers), upper bounds in %.
_BANDS = (25, 50, 75, 90)


def _print_layers(name: str, times: list, macs: dict[str, int], top: int, fp32_peak: float,
                  int8_peak: float) -> None:
    """The ``top`` slowest convolutions of one model, each against its precision's peak
    (int8 for the integer kernels, fp32 for the float ones an INT8 graph keeps), and
    the convolutions' time per band of that share."""
    total = sum(t.ms for t in times) or 1.0
    convs = [t for t in times if t.name in macs]
    print(f"\n## {name}: the {top} slowest convolutions (ORT per-node profile; % of the "
          f"int8 peak {int8_peak:.1f} or fp32 peak {fp32_peak:.1f} GMAC/s)\n")
    print("| ms | % of run | GMAC/s | % of peak | op | output | MACs per output |")
    print("|---:|---:|---:|---:|---|---|---|")
    bands = dict.fromkeys((*_BANDS, None), 0.0)
    for i, t in enumerate(convs):
        rate = macs[t.name] / 1e6 / t.ms            # MAC per ms / 1e6 = GMAC/s
        integer = t.op_type.startswith(("QLinear", "Nhwc", "ConvInteger"))
        share = 100 * rate / (int8_peak if integer else fp32_peak)
        bands[next((b for b in _BANDS if share < b), None)] += t.ms
        if i < top:
            print(f"| {t.ms:.2f} | {100 * t.ms / total:.1f} | {rate:.1f} | {share:.0f} | "
                  f"{t.op_type} | {'x'.join(map(str, t.output_shape))} | "
                  f"{macs[t.name] // max(1, math.prod(t.output_shape))} |")
    conv_ms = sum(t.ms for t in convs)
    conv_rate = sum(macs.values()) / 1e6 / max(conv_ms, 1e-9)
    lows = [f"{lo}-{b} %: {ms:.1f} ms" for lo, (b, ms) in zip((0, *_BANDS), bands.items())
            if b is not None]
    print(f"\n{name}: {len(convs)} convolutions, {conv_ms:.1f} ms of {total:.1f} "
          f"({conv_rate:.1f} GMAC/s); by share of their peak: {', '.join(lows)}, "
          f">= {_BANDS[-1]} %: {bands[None]:.1f} ms")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--setup", default="E")
    p.add_argument("--depth", type=int, default=18)
    p.add_argument("--dfm-groups", type=int, default=0, help="override dfm_groups (0 = setup's)")
    p.add_argument("--height", type=int, default=320)
    p.add_argument("--width", type=int, default=480)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--iters", type=int, default=10)
    p.add_argument("--frames", type=int, default=16, help="calibration frames")
    p.add_argument("--variants", default=",".join(VARIANTS),
                   help=f"comma list of {', '.join(VARIANTS)}")
    p.add_argument("--nodes", action="store_true",
                   help="also profile every model per node (ORT's profiler) and print where "
                        "the time goes per op type")
    p.add_argument("--layers", type=int, default=0, metavar="N",
                   help="also print each model's N slowest convolutions with their GMAC/s "
                        "against the peak (ORT's profiler), and its convolution time per "
                        "share of the peak")
    p.add_argument("--skip-latency", action="store_true")
    p.add_argument("--skip-accuracy", action="store_true")
    p.add_argument("--json", help="also write the results to this JSON file")
    args = p.parse_args(argv)
    args.variants = [v for v in args.variants.split(",") if v]
    unknown = [v for v in args.variants if v not in VARIANTS]
    if unknown:
        p.error(f"unknown variant(s) {unknown}; choose from {list(VARIANTS)}")

    import onnxruntime

    from edge.profile.environment import cpu_isa, cpu_model, load_average

    print(f"# INT8 vs FP32, ONNX Runtime {onnxruntime.__version__} CPU, {cpu_model()}, "
          f"{platform.machine()} ({', '.join(cpu_isa())}), {os.cpu_count()} cores, "
          f"{args.threads} threads, load {load_average()}")
    out: dict = {"args": vars(args)}
    with tempfile.TemporaryDirectory(prefix="bench_int8.") as tmp:
        work = Path(tmp)
        if not args.skip_latency:
            rows = bench_latency(args, work)
            out["latency"] = rows
            out["roofline"] = args.roofline.to_dict()
            _print_latency(args, rows)
        if not args.skip_accuracy:
            report = bench_accuracy(args, work)
            out["accuracy"] = report
            print(f"\n## accuracy: smoke model ({report['model']}), {report['frames']} "
                  f"held-out synthetic scenes\n")
            print("| precision | mIoU % | delta | latency ms | speed-up |")
            print("|---|---|---|---|---|")
            for r in report["rows"]:
                lat = r["latency_ms"] or {}
                print(f"| {r['precision']} | {r['miou']:.2f} | {r['delta_miou']:+.2f} | "
                      f"{lat.get('median', float('nan')):.1f} | "
                      f"{(r['speedup'] or float('nan')):.2f} |")
            if report.get("fp16_skipped"):
                print(f"\nFP16 skipped: {report['fp16_skipped']}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
