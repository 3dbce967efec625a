"""Benchmark of the edge-run pipeline: pipelined FPS vs model-only FPS, and a memory soak.

Throughput (default): a 320x480 model is exported with ``export.export_onnx``
(RTFNet-18 with DFMs, setup E at depth 18, random weights; or ``--model``), and
the same frames go (a) through ``OrtRunner.infer`` alone (model-only FPS,
the upper bound) and (b) through the threaded pipeline, SGBM + DT + modality +
inference + post-processing (pipeline FPS), in alternating rounds so a shared
machine's drifting load affects both alike. The frames are rendered stereo
pairs replayed from memory, so the capture costs what a camera driver does
(nothing) and the demo renderer does not compete for the cores. The target
is a ratio >= 0.9 when inference dominates. Pipeline FPS is the steady
state, output to output (a robot's camera streams for hours); the ratio over
whole runs, which adds the first frame's trip through the stages once per
round, is printed beside it ("w/ fill").

Soak (``--soak N``): N demo frames (rendered live) at a small size, geometry
mode (or ``--model``), with the overlay video and stats written to a temporary
folder; the resident set size (``/proc/self/statm``) is sampled every 100
frames and its growth after the warm-up (the first 10 % of the frames) is
reported (target <= 5 %).

    python tools/bench_pipeline.py                         # throughput, 40 frames
    python tools/bench_pipeline.py --frames 60 --threads 2
    python tools/bench_pipeline.py --soak 5000 --size 96x64
    python tools/bench_pipeline.py --soak 2000 --size 96x64 --model tiny.onnx

Matching settings side by side (``--compare "default;downscale=2"``): the
throughput rounds run the pipeline once per setting after each model-only
round (the stereo matcher swapped, the model shared); per setting the
pipeline / model-only ratio of each round (against the model-only round
before it) is reported as min and median, with the CPU time per frame of
the geometry stage measured serially (``time.process_time``, all threads)
and the CPU-bound estimate ``model CPU / (model + geometry + post CPU)``:
the ratio a saturated machine allows, which the load of other processes
hardly moves. A setting is ``;``-separated, its keys ``,``-separated:
``stereo.StereoConfig`` fields (``downscale=2``, ``sgbm_mode=sgbm``,
``block_size=3``, ``row_downscale=2``), ``geometry_threads=N`` (the
pipeline's ``geometry_threads``: numba's and OpenCV's threads in the geometry
stage; by default numba 1 beside a CPU model, OpenCV's default) and
``nice=N`` (the pipeline's ``geometry_nice``).

Matching accuracy (``--matching-accuracy``): rendered 320x480 pairs with
exact disparity (no noise, no holes) are matched with each setting
(``--compare``, or a default list): CPU and wall ms per pair (min and
median), the fraction of truth pixels matched, the bad-pixel rates (> 1 px
and > 3 px, over the matched pixels, in input-resolution pixels) and the
geometry-only mode's drivable and anomaly IoU on those disparities; with
``--accuracy-model m.onnx`` the pairs are rendered at the model's input size
and that model's IoU is added.

    python tools/bench_pipeline.py --matching-accuracy --scenes 8
    python tools/bench_pipeline.py --model e18.onnx --compare "default;downscale=2"

The machine is shared: the CPU, its ISA flags and the load average at start
and end are printed; compare figures only side by side in one run. Not run
by CI.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from edge.pipeline import (  # noqa: E402 - after the path set-up
    DemoSource,
    Pipeline,
    PipelineConfig,
    RunOptions,
    Source,
    run,
)


class ReplaySource(Source):
    """Pre-rendered frames replayed from memory (capture costs nothing)."""

    description = "replayed frames"
    calibrated = True

    def __init__(self, frames: list[Any], count: int) -> None:
        super().__init__()
        self.frames, self.length, self.fps = frames, count, 10.0
        self._i = 0

    def _read(self) -> Any:
        if self._i >= self.length:
            return None
        frame = self.frames[self._i % len(self.frames)]
        self._i += 1
        return frame


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _export(height: int, width: int, setup: str, depth: int, out: Path) -> Path:
    from export import export_onnx

    path = out / f"{setup}{depth}_{height}x{width}.onnx"
    if not path.is_file():
        print(f"exporting setup {setup} depth {depth} at {height}x{width} -> {path}",
              flush=True)
        export_onnx(setup, path, form="custom", height=height, width=width,
                    overrides={"depth": depth}, verify=False, latency_iters=0)
    return path


DEFAULT_VARIANTS = ("default", "sgbm_mode=sgbm", "sgbm_mode=hh4", "block_size=3",
                    "downscale=2", "downscale=2,block_size=3", "downscale=2,sgbm_mode=sgbm",
                    "downscale=2,geometry_threads=1", "method=bm")


def _variants(text: str | None, default: tuple[str, ...]) -> list[str]:
    """The ``--compare`` settings (or ``default``), each once, in order."""
    given = [v.strip() for v in text.split(";") if v.strip()] if text else list(default)
    return list(dict.fromkeys(given))


class Setting(NamedTuple):
    """A ``--compare`` setting: the matcher's config, the geometry thread's nice value and
    thread count (None: the pipeline's default)."""

    stereo: Any
    nice: int
    threads: int | None

    def configure(self, pipe: Any) -> None:
        """Give ``pipe`` this setting's matcher, nice value and geometry threads."""
        from edge.geometry.stereo import StereoMatcher

        pipe.config = dataclasses.replace(pipe.config, geometry_nice=self.nice,
                                          geometry_threads=self.threads)
        pipe.matcher = StereoMatcher(self.stereo)


def _variant(spec: str) -> Setting:
    """A ``--compare`` setting string -> :class:`Setting`."""
    from edge.geometry.stereo import StereoConfig
    from edge.overrides import apply_overrides, parse_set_args

    values = parse_set_args(kv.strip() for kv in spec.split(",") if kv.strip() != "default")
    threads = values.pop("geometry_threads", None)
    nice = values.pop("nice", None)
    stereo = apply_overrides(StereoConfig(), values, source=f"--compare {spec!r}")
    return Setting(stereo, 0 if nice is None else int(nice),
                   None if threads is None else int(threads))


def _cpu_ms(fn: Any, items: list[Any], repeats: int = 2) -> float:
    """CPU milliseconds (all threads of the process) per call of ``fn(item)``."""
    fn(items[0])
    c0 = time.process_time()
    for _ in range(repeats):
        for item in items:
            fn(item)
    return 1e3 * (time.process_time() - c0) / (repeats * len(items))


def _serial_cpu(pipe: Any, feed: Any, frames: list[Any], variants: list[Any],
                cv_default: int) -> tuple[float, float, dict[str, float]]:
    """Serial CPU ms per frame (load-robust): model, post-processing, geometry per setting."""
    import cv2

    from edge.metadata import logits_of
    from edge.postprocess import class_map, softmax, to_source_resolution

    h, w = frames[0].shape
    model_cpu = _cpu_ms(lambda _: pipe.runner.infer(feed), [0], repeats=4)
    logits = logits_of(pipe.runner.infer(feed), "model")[0]
    post_cpu = _cpu_ms(lambda _: class_map(to_source_resolution(softmax(logits), h, w)), [0],
                       repeats=20)                   # inference_stage's post-processing
    geometry_cpu: dict[str, float] = {}

    def measure() -> None:                           # in a thread set up as the runner's
        for _ in range(3):                           # round-robin, min: no order effect
            for spec, setting in variants:
                setting.configure(pipe)
                cv2.setNumThreads(cv_default)
                pipe.configure_geometry_thread()
                cpu = _cpu_ms(pipe.geometry_stage, frames, repeats=1)
                geometry_cpu[spec] = min(cpu, geometry_cpu.get(spec, cpu))

    worker = threading.Thread(target=measure)
    worker.start()
    worker.join()
    cv2.setNumThreads(cv_default)
    return model_cpu, post_cpu, geometry_cpu


def throughput(args: argparse.Namespace) -> dict[str, Any]:
    import cv2

    from edge.data.synthetic import SceneConfig, render_sequence

    model = Path(args.model) if args.model else _export(
        320, 480, args.setup, args.depth, Path(args.cache))
    pipe = Pipeline(model, config=PipelineConfig(threads=args.threads))
    h, w = pipe.metadata.input_height, pipe.metadata.input_width
    frames = list(render_sequence(SceneConfig(height=h, width=w), 0, 8))
    for f in frames:
        f.disparity = f.depth = None                 # the pipeline matches the pair
    cv_default = cv2.getNumThreads()
    variants = [(spec, _variant(spec)) for spec in _variants(args.compare, ("default",))]

    feed = pipe.geometry_stage(frames[0]).feed
    model_cpu, post_cpu, geometry_cpu = _serial_cpu(pipe, feed, frames[:4], variants, cv_default)

    # (a) model only, the same feed back to back, and (b) the pipeline (stereo matching, DT,
    # modality, inference, post, overlapped) once per setting, in alternating rounds so that
    # the load of a shared machine drifts over all alike
    run(ReplaySource(frames, 4), pipe, RunOptions(progress=False, drop="none"))   # warm-up
    per_round = max(4, args.frames // args.rounds)
    times: list[float] = []
    rows = {spec: {"ratios": [], "frames": 0, "wall_s": 0.0, "steady": 0, "steady_s": 0.0,
                   "summary": None} for spec, _ in variants}
    model_cpu_s = 0.0
    for _ in range(args.rounds):
        t_round, c0 = time.perf_counter(), time.process_time()
        for _ in range(per_round):
            t0 = time.perf_counter()
            pipe.runner.infer(feed)
            times.append(time.perf_counter() - t0)
        model_round_fps = per_round / (time.perf_counter() - t_round)
        model_cpu_s += time.process_time() - c0
        for spec, setting in variants:
            setting.configure(pipe)
            c0, outputs = time.process_time(), []
            summary = run(ReplaySource(frames, per_round), pipe,
                          RunOptions(progress=False, drop="none"),
                          on_result=lambda *_, out=outputs: out.append(time.perf_counter()))
            row = rows[spec]
            row["cpu_s"] = row.get("cpu_s", 0.0) + time.process_time() - c0
            # steady state: output to output, without the first frame's trip through the stages
            steady_s = outputs[-1] - outputs[0]
            row["ratios"].append((len(outputs) - 1) / steady_s / model_round_fps)
            row["steady"] += len(outputs) - 1
            row["steady_s"] += steady_s
            row["frames"] += summary.frames_processed
            row["wall_s"] += summary.wall_s
            row["summary"] = summary
    model_fps = len(times) / sum(times)
    out_rows = []
    for spec, row in rows.items():
        summary = row["summary"]
        stages = {k: summary.latency_ms[k]["p50"] for k in
                  ("disparity", "geometry", "inference", "post", "total")}
        fps = row["steady"] / row["steady_s"]
        out_rows.append({
            "setting": spec, "pipeline_fps": fps, "ratio": fps / model_fps,
            "ratio_with_fill": row["frames"] / row["wall_s"] / model_fps,
            "ratio_min": min(row["ratios"]), "ratio_median": statistics.median(row["ratios"]),
            "geometry_cpu_ms": geometry_cpu[spec],
            "cpu_bound_ratio": model_cpu / (model_cpu + geometry_cpu[spec] + post_cpu),
            "pipeline_cpu_ms": 1e3 * row["cpu_s"] / row["frames"],
            "stage_p50_ms": stages, "dropped": summary.dropped_total})
    return {"model": str(model), "size": f"{h}x{w}", "frames": per_round * args.rounds,
            "rounds": args.rounds, "threads": args.threads, "model_fps": model_fps,
            "model_ms": 1e3 * statistics.median(times), "model_ms_min": 1e3 * min(times),
            "model_cpu_ms": model_cpu, "post_cpu_ms": post_cpu,
            "model_run_cpu_ms": 1e3 * model_cpu_s / len(times), "cv_threads": cv_default,
            "rows": out_rows}


def _score_matching(disp: Any, frame: Any, counts: dict[str, int]) -> None:
    """Add one pair's matched / bad-pixel counts (against its exact disparity) to ``counts``."""
    truth = frame.disparity > 0
    both = truth & (disp > 0)
    err = np.abs(disp[both] - frame.disparity[both])
    for key, value in (("valid", truth.sum()), ("matched", both.sum()),
                       ("bad1", (err > 1).sum()), ("bad3", (err > 3).sum())):
        counts[key] = counts.get(key, 0) + int(value)


def matching_accuracy(args: argparse.Namespace) -> dict[str, Any]:

    import cv2

    from edge.data.synthetic import SceneConfig, render_scene
    from edge.geometry.stereo import StereoMatcher
    from edge.metrics.confusion import ConfusionMatrix

    # the geometry-only mode, and with --accuracy-model that model, on single frames
    pipes = {"geometry": Pipeline()}
    h, w = 320, 480
    if args.accuracy_model:
        pipes["model"] = Pipeline(args.accuracy_model, config=PipelineConfig(threads=args.threads))
        h, w = pipes["model"].metadata.input_height, pipes["model"].metadata.input_width
    cfg = SceneConfig(height=h, width=w, disparity_noise=0.0, invalid_fraction=0.0)
    scenes = [render_scene(cfg, seed=s) for s in range(args.scenes)]
    cv_default = cv2.getNumThreads()
    rows = []
    for spec in _variants(args.compare, DEFAULT_VARIANTS):
        setting = _variant(spec)
        cv2.setNumThreads(setting.threads or cv_default)
        matcher = StereoMatcher(setting.stereo)
        matcher.compute(scenes[0].rgb, scenes[0].right)               # build + warm
        cpu, wall, counts = [], [], {}
        conf = {mode: ConfusionMatrix(3) for mode in pipes}
        for rep in range(args.repeats):
            for f in scenes:
                c0, t0 = time.process_time(), time.perf_counter()
                d = matcher.compute(f.rgb, f.right)
                wall.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
                if rep:
                    continue
                _score_matching(d, f, counts)
                for mode, pipe in pipes.items():
                    pipe.matcher = matcher
                    result = pipe.process_frame(dataclasses.replace(f, disparity=None,
                                                                    depth=None))
                    conf[mode].update(f.label, result.classes)
        cv2.setNumThreads(cv_default)
        row = {"setting": spec, "params": matcher.params,
               "cpu_ms_min": 1e3 * min(cpu), "cpu_ms_median": 1e3 * statistics.median(cpu),
               "wall_ms_min": 1e3 * min(wall), "wall_ms_median": 1e3 * statistics.median(wall),
               "matched_pct": 100.0 * counts["matched"] / counts["valid"],
               "bad1_pct": 100.0 * counts["bad1"] / counts["matched"],
               "bad3_pct": 100.0 * counts["bad3"] / counts["matched"]}
        for mode, c in conf.items():
            row[f"{mode}_iou"] = {"drivable": 100.0 * c.scores(1).iou,
                                  "anomaly": 100.0 * c.scores(2).iou}
        rows.append(row)
    return {"size": f"{h}x{w}", "scenes": args.scenes, "repeats": args.repeats,
            "cv_threads": cv_default, "model": args.accuracy_model, "rows": rows}


def soak(args: argparse.Namespace) -> dict[str, Any]:
    w, h = (int(x) for x in args.size.lower().split("x"))
    pipe = Pipeline(args.model) if args.model else Pipeline()
    samples: list[tuple[int, float]] = []
    warm = max(100, args.soak // 10)
    count = [0]

    def sample(result: Any, frame: Any) -> None:
        count[0] += 1
        if count[0] % 100 == 0 or count[0] == warm:
            samples.append((count[0], _rss_mb()))

    with tempfile.TemporaryDirectory() as tmp:
        summary = run(DemoSource(height=h, width=w, frames=args.soak), pipe,
                      RunOptions(out_dir=Path(tmp), progress=False, drop="none"),
                      on_result=sample)
    base = next(rss for n, rss in samples if n >= warm)
    final = samples[-1][1]
    peak = max(rss for n, rss in samples if n >= warm)
    return {"frames": summary.frames_processed, "size": f"{w}x{h}", "mode": pipe.mode,
            "fps": summary.fps, "warmup_frames": warm, "rss_after_warmup_mb": base,
            "rss_final_mb": final, "rss_peak_mb": peak,
            "growth_pct": 100.0 * (final - base) / base,
            "samples": samples[:: max(1, len(samples) // 10)]}


def _machine() -> str:
    from edge.profile.environment import cpu_isa, cpu_model, usable_cores

    return (f"CPU: {cpu_model()} ({', '.join(cpu_isa()) or 'no AVX2'}), "
            f"{usable_cores()} usable cores")


def _print_throughput(result: dict[str, Any]) -> None:
    print(f"model {result['model']} at {result['size']}, {result['frames']} frames per "
          f"setting in {result['rounds']} alternating rounds, ORT threads "
          f"{result['threads'] or 'default'}, OpenCV's default threads {result['cv_threads']} "
          f"(the geometry stage's unless a setting says)")
    print(f"model only: {result['model_fps']:.2f} FPS, {result['model_ms']:.1f} ms median "
          f"({result['model_ms_min']:.1f} min); CPU per frame: model "
          f"{result['model_cpu_ms']:.1f} ms (in the rounds {result['model_run_cpu_ms']:.1f}), "
          f"post {result['post_cpu_ms']:.1f} ms")
    print(f"  {'setting':28s} {'FPS':>6s} {'ratio':>6s} {'min':>6s} {'median':>6s} "
          f"{'w/ fill':>7s} "
          f"{'geo CPU ms':>10s} {'CPU-bound':>9s} {'run CPU ms':>10s}   "
          f"stage p50 ms (disp + geo + inf + post)")
    for r in result["rows"]:
        s = r["stage_p50_ms"]
        print(f"  {r['setting']:28s} {r['pipeline_fps']:6.2f} {r['ratio']:6.3f} "
              f"{r['ratio_min']:6.3f} {r['ratio_median']:6.3f} {r['ratio_with_fill']:7.3f} "
              f"{r['geometry_cpu_ms']:10.1f} "
              f"{r['cpu_bound_ratio']:9.3f} {r['pipeline_cpu_ms']:10.1f}   "
              f"{s['disparity']:.1f} + {s['geometry']:.1f} + "
              f"{s['inference']:.1f} + {s['post']:.1f}")
    print("ratio = pipeline (steady state) / model-only FPS over all rounds (min, median: "
          "per round; w/ fill: whole runs); target >= 0.9\n"
          "CPU-bound = model CPU / (model + geometry + post CPU), serial; "
          "run CPU = process CPU ms per frame in the pipeline rounds")


def _print_accuracy(result: dict[str, Any]) -> None:
    print(f"stereo matching on {result['scenes']} rendered {result['size']} pairs (exact "
          f"disparity), {result['repeats']} timed passes, OpenCV threads "
          f"{result['cv_threads']} unless the setting says")
    modes = [m for m in ("geometry", "model") if f"{m}_iou" in result["rows"][0]]
    head = "".join(f" {m + ' drv/anom IoU':>20s}" for m in modes)
    print(f"  {'setting':28s} {'CPU ms min/med':>15s} {'wall ms min/med':>16s} {'matched':>8s} "
          f"{'>1px':>6s} {'>3px':>6s}{head}")
    for r in result["rows"]:
        ious = "".join(f"      {r[f'{m}_iou']['drivable']:5.1f} / {r[f'{m}_iou']['anomaly']:5.1f}%"
                       for m in modes)
        print(f"  {r['setting']:28s} {r['cpu_ms_min']:7.1f}/{r['cpu_ms_median']:<7.1f} "
              f"{r['wall_ms_min']:7.1f}/{r['wall_ms_median']:<8.1f} {r['matched_pct']:7.1f}% "
              f"{r['bad1_pct']:5.2f}% {r['bad3_pct']:5.2f}%{ious}")
    print("bad-pixel rates over the matched pixels, input-resolution pixels; IoU of the "
          "geometry-only mode (and --accuracy-model) on those disparities")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, default=40, help="frames timed (throughput)")
    p.add_argument("--rounds", type=int, default=4,
                   help="alternating model-only / pipeline rounds (default 4)")
    p.add_argument("--model", help="ONNX model to use instead of exporting one")
    p.add_argument("--setup", default="E", help="setup to export (default E)")
    p.add_argument("--depth", type=int, default=18, help="encoder depth (default 18)")
    p.add_argument("--threads", type=int, help="ONNX Runtime intra-op threads")
    p.add_argument("--compare", metavar="SETTINGS",
                   help="matching settings side by side, e.g. 'default;downscale=2'")
    p.add_argument("--matching-accuracy", action="store_true",
                   help="speed and accuracy of the matching settings on rendered pairs")
    p.add_argument("--accuracy-model", metavar="ONNX",
                   help="also score this model on the matched pairs (rendered at its size)")
    p.add_argument("--scenes", type=int, default=8, help="rendered pairs (matching accuracy)")
    p.add_argument("--repeats", type=int, default=3, help="timed passes (matching accuracy)")
    p.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "dfm-bench"),
                   help="folder for the exported model")
    p.add_argument("--soak", type=int, metavar="N", help="soak test over N demo frames")
    p.add_argument("--size", default="96x64", help="soak frame size WxH (default 96x64)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    args = p.parse_args(argv)
    Path(args.cache).mkdir(parents=True, exist_ok=True)
    load0 = _load()
    if args.soak:
        result = soak(args)
    elif args.matching_accuracy:
        result = matching_accuracy(args)
    else:
        result = throughput(args)
    result["load_average"] = {"start": load0, "end": _load()}
    result["machine"] = _machine()
    if args.json:
        print(json.dumps(result, indent=2, default=str))
        return 0
    print(result["machine"])
    if args.soak:
        print(f"soak: {result['frames']} frames at {result['size']}, {result['mode']} mode, "
              f"{result['fps']:.1f} fps")
        print("   frame    RSS MB")
        for n, rss in result["samples"]:
            print(f"  {n:6d}  {rss:8.1f}")
        print(f"RSS after {result['warmup_frames']} warm-up frames "
              f"{result['rss_after_warmup_mb']:.1f} MB, final {result['rss_final_mb']:.1f} MB, "
              f"peak {result['rss_peak_mb']:.1f} MB: growth {result['growth_pct']:+.2f} % "
              f"(target <= 5 %)")
    elif args.matching_accuracy:
        _print_accuracy(result)
    else:
        _print_throughput(result)
    print(f"load average at start {load0}, at end {result['load_average']['end']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
