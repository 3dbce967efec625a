"""Benchmark of the numba geometry kernels against the vectorised numpy reference.

Prints, per frame size, a table of every stage (median and minimum over the
runs, numba vs numpy, speed-up), the total of the disparity transformation
and of each modality, then the first-call cost of a fresh process: cold
(empty numba cache: JIT), with a warm cache, and right after
``kernels.precompile()``. Not run by CI.

    python tools/bench_kernels.py                 # 320x480 and 375x1242, 60 runs
    python tools/bench_kernels.py --runs 100 --sizes 320x480 --threads 2

The machine is shared: the load average at start and end is printed; numba's
OpenMP threads stall when another process holds a core, so compare medians
only on a quiet machine (the minimum is the uncontended cost). The CPU model
and ISA are printed first, and after each size a table of issue 17's targets
(DT <= 1.0 ms and >= 10x numpy at 320x480, normals >= 2x the baseline below,
HHA faster than numpy), judged on the minimum and on the thread CPU median.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# SNE normals at 320x480 before issue 17 (commit 37769c4, the parallel float64 kernel):
# minimum and thread-CPU median, ms, AMD EPYC (AVX-512 VNNI), 2 cores, 1 numba thread
# (2 threads: 72.0 / 19.9), load average 12-14, run alternately with this version
NORMALS_BASELINE_MS = {"min": 15.7, "cpu": 15.5}

FIRST_CALL = """
import json, sys, time
t0 = time.perf_counter()
import numpy as np
import kernels
sys.path.insert(0, {root!r})
precompile_s = None
if {precompile}:
    t = time.perf_counter(); kernels.precompile(); precompile_s = time.perf_counter() - t
d = np.load({frame!r})
t = time.perf_counter()
kernels.transform_disparity(d, device="cpu")
first = time.perf_counter() - t
t = time.perf_counter()
kernels.transform_disparity(d, device="cpu")
second = time.perf_counter() - t
print(json.dumps({{"first": first, "second": second, "precompile": precompile_s,
                  "process": time.perf_counter() - t0}}))
"""


def _time(fn: Callable[[], object], runs: int) -> tuple[float, float, float]:
    """Median and minimum wall time and median CPU time of the calling thread, ms.

    The thread CPU time leaves out the time the thread was preempted: for the
    serial kernels it is the uncontended cost on a loaded machine (the
    parallel normals also run on other threads, which it does not count).
    """
    fn()
    wall, cpu = [], []
    for _ in range(runs):
        c = time.thread_time()
        t = time.perf_counter()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.thread_time() - c)
    return statistics.median(wall) * 1e3, min(wall) * 1e3, statistics.median(cpu) * 1e3


def _frame(height: int, width: int) -> tuple[np.ndarray, object]:
    from edge.data.synthetic import SceneConfig, render_scene

    f = render_scene(SceneConfig(height=height, width=width), 1, right=False)
    return f.disparity, f.intrinsics


def bench_size(height: int, width: int, runs: int, ref_runs: int) -> list[tuple]:
    import kernels
    from kernels.transform import cpu as T
    from kernels.transform.options import DTOptions
    from kernels.transform.road_line import _hough_line
    from tests.helpers import dt_reference as R

    d, intr = _frame(height, width)
    opts = DTOptions()
    dt = kernels.transform_disparity(d, device="cpu")
    ref = R.transform_ref(d)
    hist = T._vdisparity(d, 1.0 / opts.bin_width, opts.n_bins, opts.max_disparity,
                         opts.fit_stride)
    q0 = dt.coeffs[0] + dt.plane[1] * (width - 1) / 2 + dt.plane[2] * (height - 1) / 2
    pu, pv = dt.plane[1], dt.plane[2]
    tol = 1.5 * dt.residual_std
    normals = kernels.surface_normals(d, intr, device="cpu")
    p = (intr.fx, intr.fy, intr.cx, intr.cy)
    passes = dt.iterations + 1
    samples = T._sample(d, 1.0, opts.n_bins, 256.0, 2)[1:]     # what stage 1 keeps
    h, w = d.shape
    rows = [
        ("v-disparity + samples, stride 2", lambda: T._sample(d, 1.0, opts.n_bins, 256.0, 2),
         lambda: R.vdisparity_ref(d, opts, 2), 1),
        ("strip votes, stride 2 (samples)",
         lambda: T._sample_votes(*samples, h, w, 2, pv, 1.0, opts.n_bins, 4),
         lambda: R.strip_votes_ref(d, pv, opts, 4, 2), 1),
        ("Hough road line", lambda: _hough_line(hist, opts), lambda: R.hough_line_ref(hist, opts),
         1),
        ("road sums, stride 2 (samples)",
         lambda: T._sample_sums(*samples, h, w, 2, q0, pu, pv, tol),
         lambda: R.road_sums_ref(d, q0, pu, pv, tol, 256.0, 2), passes),
        ("road sums, all pixels", lambda: T._road_sums(d, q0, pu, pv, tol, 256.0, 1),
         lambda: R.road_sums_ref(d, q0, pu, pv, tol, 256.0, 1), 1),
        ("T-Disp + road mask", lambda: T._apply(d, q0, pu, pv, 30.0, 0.01, tol, 256.0),
         None, 1),
        ("DT total", lambda: kernels.transform_disparity(d, device="cpu"),
         lambda: R.transform_ref(d), 1),
        ("normals (SNE)", lambda: kernels.surface_normals(d, intr, device="cpu"),
         lambda: R.normals_ref(d, *p), 1),
        ("elevation", lambda: kernels.elevation(d, intr, dt),
         lambda: R.elevation_ref(d, dt.plane, *p, intr.baseline), 1),
        ("HHA (given normals)", lambda: kernels.hha(d, intr, dt, normals=normals),
         lambda: R.hha_ref(d, normals, dt.plane, *p, intr.baseline), 1),
    ]
    out = []
    for name, fast, slow, count in rows:
        med, low, cpu = _time(fast, runs)
        ref_med = _time(slow, ref_runs)[0] if slow is not None else math.nan
        out.append((name, count, med, low, cpu, ref_med))
    out.append(("(DT check)", dt.iterations, abs(dt.roll - ref.roll), 0.0, 0.0,
                float(np.abs(dt.tdisp - ref.tdisp).max())))
    return out


def first_calls(height: int, width: int) -> dict[str, dict]:
    """First-frame cost of fresh processes.

    cold: empty cache, the first frame compiles; warm cache: the same cache
    again, the first frame loads; precompile: ``edge-kernels precompile``
    into another empty cache; after precompile(): a process that calls
    ``kernels.precompile()`` at start (loading everything from that cache)
    before its first frame.
    """
    d, _ = _frame(height, width)
    results: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        frame = os.path.join(tmp, "frame.npy")
        np.save(frame, d)
        base = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}

        def run(label: str, cache: str, precompile: bool) -> None:
            env = dict(base, DFM_EDGE_NUMBA_CACHE=cache)
            code = FIRST_CALL.format(root=str(ROOT), precompile=precompile, frame=frame)
            proc = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT,
                                  capture_output=True, text=True, check=True)
            results[label] = json.loads(proc.stdout.strip().splitlines()[-1])

        run_cache, pre_cache = os.path.join(tmp, "a"), os.path.join(tmp, "b")
        run("cold (empty cache)", run_cache, False)
        run("warm cache", run_cache, False)
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "edge.cli.kernels", "precompile", "--cache-dir",
                        pre_cache], cwd=ROOT, env=base, capture_output=True, check=True)
        results["edge-kernels precompile (empty cache)"] = {
            "first": math.nan, "second": math.nan, "precompile": None,
            "process": time.perf_counter() - t}
        run("after precompile()", pre_cache, True)
    return results


def bench_render(runs: int) -> list[tuple[str, float, float]]:
    """Median ms per frame of ``render_sequence`` (left + disparity, and with the right view)."""
    from edge.data.synthetic import SceneConfig, render_sequence

    rows = []
    for h, w in ((240, 320), (320, 480)):
        cfg = SceneConfig(height=h, width=w)
        for right in (False, True):
            frames = render_sequence(cfg, 0, None, right=right)
            next(frames)
            samples = []
            for _ in range(runs):
                t = time.perf_counter()
                next(frames)
                samples.append(time.perf_counter() - t)
            rows.append((f"{h}x{w}{' + right view' if right else ''}",
                         statistics.median(samples) * 1e3, min(samples) * 1e3))
    return rows


def _targets(rows: list[tuple]) -> list[tuple[str, str, str, str]]:
    """(target, wanted, achieved on min / CPU median, met) of issue 17 for one size."""
    by = {r[0]: r for r in rows}
    out = []
    _, _, med, low, cpu, ref = by["DT total"]
    out.append(("DT time, ms", "<= 1.0", f"{low:.3f} / {cpu:.3f}", _met(low <= 1.0, cpu <= 1.0)))
    out.append(("DT vs numpy", ">= 10x", f"{ref / low:.1f}x / {ref / cpu:.1f}x",
                _met(ref / low >= 10, ref / cpu >= 10)))
    _, _, med, low, cpu, ref = by["normals (SNE)"]
    base = NORMALS_BASELINE_MS
    out.append(("normals vs baseline", ">= 2x", f"{base['min'] / low:.1f}x / "
                f"{base['cpu'] / cpu:.1f}x", _met(base["min"] / low >= 2, base["cpu"] / cpu >= 2)))
    _, _, med, low, cpu, ref = by["HHA (given normals)"]
    out.append(("HHA vs numpy", "> 1x", f"{ref / low:.1f}x / {ref / cpu:.1f}x",
                _met(ref / low > 1, ref / cpu > 1)))
    return out


def _met(on_min: bool, on_cpu: bool) -> str:
    return "yes" if on_min and on_cpu else ("on the minimum only" if on_min else "no")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", default="320x480,375x1242", help="HxW list")
    parser.add_argument("--runs", type=int, default=60, help="timed runs per numba stage")
    parser.add_argument("--ref-runs", type=int, default=7, help="timed runs of the reference")
    parser.add_argument("--threads", type=int, default=None, help="numba threads")
    parser.add_argument("--no-first-call", action="store_true", help="skip the subprocesses")
    args = parser.parse_args(argv)
    import numba

    if args.threads:
        numba.set_num_threads(args.threads)
    sizes = [tuple(int(x) for x in s.lower().split("x")) for s in args.sizes.split(",")]
    from edge.profile.environment import cpu_isa, cpu_model

    print(f"CPU: {cpu_model()} ({', '.join(cpu_isa()) or 'no AVX2'}), {os.cpu_count()} "
          "cores")
    print(f"numba {numba.__version__}, {numba.get_num_threads()} threads, "
          f"load average at start {os.getloadavg()[0]:.2f}; {args.runs} runs (reference "
          f"{args.ref_runs})")
    for h, w in sizes:
        rows = bench_size(h, w, args.runs, args.ref_runs)
        print(f"\n### {h}x{w}: numba ({numba.threading_layer()}) vs numpy reference, ms\n")
        print("| stage | calls/frame | numba median | numba min | numba CPU median | numpy "
              "median | speed-up (medians) |")
        print("|---|---:|---:|---:|---:|---:|---:|")
        for name, count, med, low, cpu, ref in rows[:-1]:
            speed = f"{ref / med:.1f}x" if math.isfinite(ref) else "-"
            ref_s = f"{ref:.2f}" if math.isfinite(ref) else "-"
            print(f"| {name} | {count} | {med:.3f} | {low:.3f} | {cpu:.3f} | {ref_s} | "
                  f"{speed} |")
        _, iters, droll, _, _, dtd = rows[-1]
        print(f"\nDT refinements {iters}; |roll - reference| = {droll:.1e} rad, "
              f"max |T-Disp - reference| = {dtd:.1e} px")
        if (h, w) == (320, 480):
            print("\nissue 17 targets at 320x480 (numba min / numba CPU median; numpy median):\n")
            print("| target | wanted | achieved | met |")
            print("|---|---|---:|---|")
            for target in _targets(rows[:-1]):
                print("| " + " | ".join(target) + " |")
        if not args.no_first_call:
            print(f"\nfirst call of a fresh process ({h}x{w}), ms:\n")
            print("| case | first frame | second frame | precompile() | whole process |")
            print("|---|---:|---:|---:|---:|")
            for label, r in first_calls(h, w).items():
                pre = f"{r['precompile'] * 1e3:.0f}" if r["precompile"] is not None else "-"
                first = f"{r['first'] * 1e3:.1f}" if math.isfinite(r["first"]) else "-"
                second = f"{r['second'] * 1e3:.2f}" if math.isfinite(r["second"]) else "-"
                print(f"| {label} | {first} | {second} | {pre} | {r['process'] * 1e3:.0f} |")
    print("\n### synthetic frames (render_sequence), ms per frame\n")
    print("| frame | median | min |")
    print("|---|---:|---:|")
    for name, med, low in bench_render(max(10, args.runs // 3)):
        print(f"| {name} | {med:.1f} | {low:.1f} |")
    print(f"\nload average at end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
