"""Benchmark of the model zoo and of the dynamic channel-wise op (torch, CPU).

Prints two Markdown tables:

1. per setup at HxW, batch 1: params, MACs, torch eager median latency over
   ``--iters`` runs after warm-up and the ratio to setup A. Setups are timed
   round-robin (one forward of each in turn) so machine noise hits all of
   them alike; the ratio to A is computed per round and its median reported;
2. the op at RTFNet50's five fusion-point shapes (G = C and G = C/16):
   shifted-slice accumulation (the op) vs the F.unfold reference.

Usage:
    python tools/bench_models.py                       # all setups, 320x480, 2 threads
    python tools/bench_models.py --setups A,E --set dfm_groups=64 --iters 10
    python tools/bench_models.py --setups "A,E,E:dfm_groups=64,E:dfm_groups=0" --skip-op
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from edge._kernels import kernels  # noqa: E402
from edge.model_config import SETUP_NAMES, setup_overrides
from edge.models import build_model  # noqa: E402
from edge.models.counting import count_forward  # noqa: E402
from edge.overrides import parse_set_args
from edge.timing import median_ms  # noqa: E402
from tests.helpers.dcconv_reference import dynamic_channelwise_conv_unfold  # noqa: E402

SHAPES = [(64, 160, 240), (256, 80, 120), (512, 40, 60), (1024, 20, 30), (2048, 10, 15)]


def bench_setups(names: list[str], height: int, width: int, iters: int, warmup: int,
                 overrides: dict) -> None:
    models, inputs = {}, {}
    for name in names:
        setup, _, local = name.partition(":")  # "E:dfm_groups=64;dfm_reduction=8"
        extra = setup_overrides(setup, {**overrides,
                                        **parse_set_args([kv for kv in local.split(";") if kv])},
                                input_height=height, input_width=width)
        torch.manual_seed(0)
        m = build_model(setup, **extra).eval()
        models[name] = m
        c = m.config.second_channels
        inputs[name] = (torch.randn(1, 3, height, width), torch.randn(1, c, height, width))
    times = {n: [] for n in names}
    with torch.inference_mode():
        for _ in range(warmup):
            for n in names:
                models[n](*inputs[n])
        for _ in range(iters):
            for n in names:
                t0 = time.perf_counter()
                models[n](*inputs[n])
                times[n].append((time.perf_counter() - t0) * 1e3)
    print(f"\n### Setups at {height}x{width}, batch 1, {torch.get_num_threads()} threads, "
          f"torch {torch.__version__} eager, median of {iters} round-robin runs\n")
    print("| setup | fusion | params (M) | GMACs | median ms | min ms | / A (per-round median) |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for n in names:
        m = models[n]
        macs = count_forward(m, inputs[n]).total.macs
        ratio = "-"
        if "A" in times and n != "A":
            ratio = f"{statistics.median(t / a for t, a in zip(times[n], times['A'])):.3f}"
        elif n == "A":
            ratio = "1.000"
        print(f"| {n} | {m.config.description} | "
              f"{sum(p.numel() for p in m.parameters()) / 1e6:.1f} | {macs / 1e9:.2f} | "
              f"{statistics.median(times[n]):.1f} | {min(times[n]):.1f} | {ratio} |")


def bench_op(iters: int, warmup: int) -> None:
    print(f"\n### dynamic_channelwise_conv, K=3, batch 1, {torch.get_num_threads()} threads "
          f"(median ms of {iters})\n")
    print("| C x H x W | G | shifted slices | F.unfold | unfold / slices |")
    print("|---|---:|---:|---:|---:|")
    for groups_of in ("C", "C/16"):
        tot_s = tot_u = 0.0
        worst = float("inf")
        for c, h, w in SHAPES:
            g = c if groups_of == "C" else c // 16
            x = torch.randn(1, c, h, w)
            wt = torch.randn(1, g * 9, h, w)
            with torch.inference_mode():
                s = median_ms(lambda x=x, wt=wt: kernels.dynamic_channelwise_conv(x, wt),
                              iters, warmup)
                u = median_ms(lambda x=x, wt=wt: dynamic_channelwise_conv_unfold(x, wt),
                              iters, warmup)
            tot_s, tot_u, worst = tot_s + s, tot_u + u, min(worst, u / s)
            print(f"| {c}x{h}x{w} | {g} | {s:.2f} | {u:.2f} | {u / s:.1f}x |")
        print(f"| **total** (G={groups_of}) | | {tot_s:.2f} | {tot_u:.2f} | "
              f"**{tot_u / tot_s:.1f}x** (worst shape {worst:.1f}x) |")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--setups", default=",".join(s for s in SETUP_NAMES if "fusenet" not in s))
    p.add_argument("--height", type=int, default=320)
    p.add_argument("--width", type=int, default=480)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--iters", type=int, default=10)
    p.add_argument("--warmup", type=int, default=2)
    p.add_argument("--set", dest="overrides", action="append", default=[])
    p.add_argument("--skip-op", action="store_true")
    p.add_argument("--skip-setups", action="store_true")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    if not args.skip_setups:
        bench_setups([s for s in args.setups.split(",") if s], args.height, args.width,
                     args.iters, args.warmup, parse_set_args(args.overrides))
    if not args.skip_op:
        bench_op(max(args.iters, 20), args.warmup)
    return 0


if __name__ == "__main__":
    sys.exit(main())
