"""edge-run: camera, stereo video, dataset or demo -> drivable area and road anomalies.

Writes an overlay video, per-frame class-id masks and JSON-lines stats, streams
MJPEG for headless boards, and survives a flaky camera. Without --model it runs
the geometry-only mode (no trained weights). Needs onnxruntime, numpy, numba and
OpenCV; never imports torch.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import sys
from typing import Any

from edge.cli import run_cli
from edge.cli.provider_args import add_provider_arguments, provider_kwargs

EPILOG = """\
sources (exactly one):
  --demo               a synthetic stereo sequence (no hardware)
  --camera N           a side-by-side stereo camera (split into left | right halves)
  --camera 0,1         two cameras: left, right
  --camera csi://0     a Jetson CSI camera (?width=&height=&fps=&flip=); csi://0,csi://1 a pair
  --camera "gst:PIPELINE"  any GStreamer pipeline (side by side), e.g. gst:videotestsrc
  --camera "v4l2:///dev/video0?fourcc=MJPG&width=1280&height=480&fps=30"
  --camera rtsp://HOST/PATH, http://HOST/stream.mjpg   network streams (GStreamer)
  --camera realsense   an Intel RealSense RGB-D camera (pip install 'dfm-edge[realsense]'; untested)
  --video FILE         a side-by-side stereo video
  --images DIR         a GMRP (rgb/ + depth_u16/), KITTI road or edge-synth folder

outputs under --out: overlay.mp4, masks/<frame>.png (--save-masks: 0 background, 1 drivable,
2 anomaly, at the size of the frame as read; a reader's crop is 0 and named in summary.json),
stats.jsonl (one line per frame), run.yaml (resolved config), summary.json.
--record DIR saves the inputs as a dataset for edge-label (--record-every, --record-max-mb).
One run per folder (a second one exits 2 naming the first's PID); a folder holding an
earlier run is refused unless --overwrite (which deletes that run's files only). A full or
failing disk stops the recording, not the perception (summary.json says why and where).
Exit codes: 0 done (also after SIGTERM, at any moment); 130 after SIGINT (at any moment);
1 camera lost for good, or the recording stopped on a full or failing disk; 2 bad
arguments or inputs (found before anything is written).

examples:
  edge-run --demo --frames 100 --out runs/demo                      # geometry-only mode
  edge-run --demo --frames 100 --model e.onnx --out runs/demo-e --save-masks
  edge-run --camera 0 --rig rig.yaml --model e.onnx --out runs/cam --serve 8080
  edge-run --camera 0,1 --rig rig.yaml --out runs/pair --drop oldest
  edge-run --video walk.mp4 --rig rig.yaml --model e.onnx --out runs/walk
  edge-run --images /data/gmrp --model e.onnx --out runs/gmrp --save-masks
  edge-run --images /data/gmrp --model selfsup.onnx --set decision=argmax --out runs/am
                     # argmax instead of the model's operating point (edge-train)
  edge-run --images /data/gmrp --model selfsup.onnx --set outline=none --out runs/plain
                     # no colour outline of the anomalies (edge-train outline_point)
  edge-run --images kitti_road --set stereo.num_disparities=128 --out runs/kitti
  edge-run --demo --set geometry.anomaly_threshold=1.5 --set dt.delta=30 --out runs/t
  edge-run --camera 0 --rig rig.yaml --model e.onnx --set stereo.downscale=2 --out runs/c
                     # half-resolution stereo matching: 1/4 of SGBM's CPU beside the model
  edge-run --camera 0 --rig rig.yaml --out runs/drive --record data/drive --record-every 5

on a Jetson (TensorRT builds its engine once, minutes; later starts load it from the cache):
  edge-run --build-engine --model e.onnx --providers tensorrt --fp16 --engine-cache ~/trt
  edge-run --camera 0 --rig rig.yaml --model e.onnx --providers tensorrt --fp16 \\
           --engine-cache ~/trt --out runs/cam
"""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="edge-run", description=__doc__, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--camera", metavar="SPEC",
                     help="camera index, 'L,R' indices, csi://N, 'gst:PIPELINE', "
                          "v4l2:///dev/videoN?fourcc=MJPG, rtsp:// or http:// URL, 'realsense'")
    src.add_argument("--video", metavar="FILE", help="side-by-side stereo video file")
    src.add_argument("--images", metavar="DIR", help="dataset folder (layout auto-detected)")
    src.add_argument("--demo", action="store_true", help="synthetic stereo sequence")
    src.add_argument("--build-engine", action="store_true",
                     help="no source: build and cache the TensorRT engine of --model in "
                          "--engine-cache (one inference), print where, exit")
    p.add_argument("--model", metavar="ONNX", help="model from edge-export (default: "
                                                   "geometry-only mode)")
    p.add_argument("--rig", metavar="YAML", help="rig file (BRIEF §9), e.g. from edge-calibrate")
    p.add_argument("--out", metavar="DIR", help="output folder")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an earlier run in --out (deletes its files only)")
    p.add_argument("--min-free-mb", type=float, default=0.0, metavar="MB",
                   help="stop recording (not the run) when less than MB MiB would stay free "
                        "on --out's disk (default 0: only the room to finish the files)")
    p.add_argument("--frames", type=int, metavar="N", help="stop after N frames")
    p.add_argument("--save-masks", action="store_true", help="write masks/<frame>.png")
    p.add_argument("--record", metavar="DIR",
                   help="save the run's inputs (left RGB, depth or disparity as depth, right) "
                        "as a dataset for edge-label")
    p.add_argument("--record-every", type=int, default=1, metavar="N",
                   help="record one frame in N (default 1)")
    p.add_argument("--record-max-mb", type=float, metavar="MB",
                   help="stop recording before DIR passes MB megabytes")
    p.add_argument("--no-video", action="store_true", help="do not write overlay.mp4")
    p.add_argument("--no-stats", action="store_true", help="do not write stats.jsonl")
    p.add_argument("--show", action="store_true", help="show a window (when a display exists)")
    p.add_argument("--serve", type=int, metavar="PORT",
                   help="MJPEG stream of the overlay on http://127.0.0.1:PORT/ (0: a free port)")
    p.add_argument("--drop", default="auto", choices=("auto", "oldest", "none"),
                   help="when a stage falls behind: drop the oldest frame or wait (default "
                        "auto: oldest for live cameras, none otherwise)")
    p.add_argument("--queue", type=int, default=2, metavar="N",
                   help="frames queued between stages (default 2)")
    p.add_argument("--size", metavar="WxH",
                   help="camera capture size per device, or the demo image size (default "
                        "320x240)")
    p.add_argument("--fps", type=float, help="requested camera frame rate")
    p.add_argument("--layout", default="auto", choices=("auto", "gmrp", "synthetic", "kitti"),
                   help="dataset layout for --images (default auto)")
    p.add_argument("--seed", type=int, default=0, help="demo sequence seed")
    p.add_argument("--stereo", choices=("sgbm", "bm"), help="stereo matcher (default sgbm)")
    p.add_argument("--disparity", choices=("auto", "stereo", "depth"),
                   help="disparity from: auto (given > depth > stereo), stereo, depth")
    p.add_argument("--roll", type=float, metavar="RAD",
                   help="fixed rig roll in radians (overrides the rig file's)")
    p.add_argument("--anomaly-threshold", type=float, metavar="PX",
                   help="geometry mode: T-Disp departure that marks an anomaly, pixels "
                        "(default 1.0)")
    p.add_argument("--set", dest="overrides", action="append", metavar="KEY=VALUE",
                   help="override (repeatable): stereo.<field>, geometry.<field>, dt.<field>, "
                        "disparity, roll, threads, geometry_threads, geometry_nice, decision "
                        "(model | argmax | an anomaly probability: how a model's pixels get "
                        "their class), outline (model | colour | none: anomaly outlines cut "
                        "by colour)")
    p.add_argument("--providers", help="ONNX Runtime providers, comma-separated (cpu,cuda,...)")
    p.add_argument("--threads", type=int, help="ONNX Runtime intra-op threads")
    add_provider_arguments(p)
    p.add_argument("--reconnect-timeout", type=float, default=30.0, metavar="S",
                   help="give up after S seconds without a frame (default 30)")
    p.add_argument("--numba-cache", metavar="DIR", help="numba kernel cache directory")
    p.add_argument("--no-progress", action="store_true", help="no progress bar / FPS lines")
    p.add_argument("--quiet", action="store_true", help="warnings and errors only")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    return p


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is now (a handler kept across in-process calls)."""

    @property  # type: ignore[override]
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        return None


def _logging(quiet: bool) -> None:
    logger = logging.getLogger("edge.pipeline")
    if not any(isinstance(h, _StderrHandler) for h in logger.handlers):
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("edge-run: %(message)s"))
        logger.addHandler(handler)
    logger.setLevel(logging.WARNING if quiet else logging.INFO)
    logger.propagate = False


def _build_engine(args: argparse.Namespace) -> int:
    from edge.errors import InputError
    from edge.runtime.providers import build_engine

    if not args.model or not args.engine_cache:
        raise InputError("--build-engine needs --model ONNX and --engine-cache DIR (where "
                         "the engine is kept for later runs)")
    options = provider_kwargs(args)
    report = build_engine(args.model, providers=args.providers,
                          engine_cache=options.pop("engine_cache"), **options)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"TensorRT engine built in {report['seconds']:.1f} s: "
              f"{', '.join(report['engines']) or 'no .engine file written'} in "
              f"{report['engine_cache']}")
    return 0


def main(argv: list[str] | None = None) -> int:
    from edge.pipeline.signals import StopSignals

    # from before anything loads until main returns; a command (argv None: sys.argv)
    # then ignores them while the interpreter exits
    with StopSignals(ignore_after=argv is None) as signals:
        args = build_parser().parse_args(argv)
        # FFmpeg's own decoder lines ("[mpeg4 @ 0x..] header damaged") would reach stderr
        # raw; edge-run reports damaged input itself (AV_LOG_QUIET; set it to see them).
        # Read once, when OpenCV first opens a video: a process that used one before
        # keeps its level.
        os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
        return run_cli("edge-run", lambda: _body(args, signals))


def _body(args: argparse.Namespace, signals: Any) -> int:
    """Parse the settings, run, print; the exit code (module docstring's EPILOG)."""
    from pathlib import Path

    from edge.overrides import parse_set_args
    from edge.pipeline.app import SourceSpec, execute, parse_size, pipeline_config
    from edge.pipeline.options import RunOptions
    from edge.pipeline.signals import Interrupted

    _logging(args.quiet)
    if args.build_engine:
        return _build_engine(args)
    config = pipeline_config(parse_set_args(args.overrides), stereo=args.stereo,
                             disparity=args.disparity, roll=args.roll,
                             threads=args.threads,
                             anomaly_threshold=args.anomaly_threshold,
                             providers=args.providers)
    config = dataclasses.replace(config, provider_options=provider_kwargs(args))
    kind = next(k for k in ("camera", "video", "images", "demo") if getattr(args, k))
    spec = SourceSpec(kind=kind, value=None if kind == "demo" else getattr(args, kind),
                      size=parse_size(args.size), fps=args.fps, layout=args.layout,
                      seed=args.seed)
    options = RunOptions(
        out_dir=Path(args.out) if args.out else None, video=not args.no_video,
        save_masks=args.save_masks, stats=not args.no_stats, show=args.show,
        serve=args.serve, frames=args.frames, drop=args.drop, queue_size=args.queue,
        progress=not args.no_progress and not args.json,
        reconnect_timeout=args.reconnect_timeout, overwrite=args.overwrite,
        min_free_mb=args.min_free_mb,
        record=Path(args.record) if args.record else None, record_every=args.record_every,
        record_max_mb=args.record_max_mb)
    try:
        summary = execute(spec, model=args.model, rig=args.rig, config=config,
                          options=options, numba_cache=args.numba_cache, signals=signals)
    except Interrupted as exc:
        print(f"edge-run: {exc}", file=sys.stderr)
        return signals.exit_code(0)
    if args.json:
        print(json.dumps(summary.to_dict(), indent=2))
    else:
        for line in summary.lines():
            print(line)
        if options.out_dir is not None:
            print(f"outputs in {options.out_dir}")
    lost = bool(summary.recording and summary.recording.get("stopped"))
    return signals.exit_code(1 if lost else 0)


if __name__ == "__main__":
    sys.exit(main())
