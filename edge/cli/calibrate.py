"""edge-calibrate: stereo rig (chessboard), road / roll of a fixed rig, INT8 models."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from edge.cli import run_cli
from edge.overrides import parse_set_args

EPILOG = """\
commands:
  stereo   chessboard pairs -> rig.yaml (intrinsics, R, T in metres, rectification)
  road     frames -> the rig's roll (radians) and road model {a0, a1}, written into rig.yaml
  int8     an exported model -> a static INT8 (QDQ) model, its TensorRT-EP calibration
           table, and an FP32 / FP16 / INT8 accuracy and latency report

examples:
  edge-calibrate stereo --pairs captures/ --board 9x6 --square 0.025 -o rig.yaml
  edge-calibrate road --source drive.mp4 --rig rig.yaml -o rig.yaml --frames 200 --stride 5
  edge-calibrate road --source data/gmrp --frames 100 -o gmrp_rig.yaml
  edge-calibrate road --demo --frames 50 -o demo_rig.yaml
  edge-calibrate int8 e.onnx --data data/synth_train --eval-data data/synth_val -o e.int8.onnx

Run 'edge-calibrate COMMAND --help' for a command's options.
"""

STEREO_EPILOG = """\
Pairs: DIR/left/NAME.png + DIR/right/NAME.png (same file names), or DIR/NAME_left.png +
DIR/NAME_right.png (png, jpg, jpeg, bmp). --board counts INNER corners: a printed board of
10x7 squares is 9x6. Intrinsics are calibrated per camera first, then R and T with them
fixed (--joint refines everything together afterwards).

Writes rig.yaml (BRIEF §9, metres and radians; read by edge-run --rig) and
rig.stereo.json (board, options, RMS errors per camera / stereo / per pair, rectified
epipolar error). A new stereo calibration drops an earlier roll/road: rerun 'road'.

examples:
  edge-calibrate stereo --pairs captures/ --board 9x6 --square 0.025 -o rig.yaml
  edge-calibrate stereo --pairs captures/ --board 8x5 --square 0.03 --joint --k3 --json -o rig.yaml
"""

ROAD_EPILOG = """\
Sources: --source DIR (a GMRP / KITTI road / edge-synth dataset), --source VIDEO (a
side-by-side stereo video; needs --rig), --camera 0 | 0,1 | realsense (needs --rig), or
--demo (the synthetic sequence at a quasi-static pose). Each frame's disparity is its own,
from depth, or StereoSGBM on the rectified pair; the DT fits roll and road per frame;
degraded fits are rejected. roll = median (spread: MAD and IQR); road = median {a0, a1}
for that roll. Without --rig the frames' own (rectified) intrinsics describe the rig.

--set KEY=VALUE (repeatable): dt.<DTOptions field>, stereo.<StereoConfig field>,
scene.<SceneConfig field> (--demo), e.g. --set dt.max_disparity=128.

examples:
  edge-calibrate road --source drive.mp4 --rig rig.yaml -o rig.yaml --frames 200 --stride 5
  edge-calibrate road --camera 0 --rig rig.yaml -o rig.yaml --frames 100
  edge-calibrate road --demo --frames 50 --set scene.max_roll=0.03 -o demo_rig.yaml
"""

INT8_EPILOG = """\
ONNX Runtime static quantisation in QDQ form: per-channel int8 weights, uint8 activations
(x86 / VNNI; --activation-type int8 --symmetric-activations for ARM or GPU back ends).
--target tensorrt: every zero point 0 (TensorRT takes symmetric int8 Q/DQ only), float
biases, the dfm nodes kept float between DQ and Q with TensorRT plugin attributes; the
result is checked with check-trt (--trt-version) and the calibration table written beside.
ORT's calibrator cannot load the dfm custom-op library, so the ranges are collected on the
model's standard-op twin (each DynamicChannelwiseConv replaced by its standard
decomposition, same weights and tensor names) and applied to the form asked for: custom
keeps the dfm nodes (float, between DequantizeLinear and QuantizeLinear), standard is the
quantised twin. Calibration frames: --frames spread over --data; evaluation frames:
--eval-data, or the rest of --data.

Float islands (--exclude, comma-separated): node names and the keywords first (the input
convolutions), last (the convolutions nearest the logits), generators (the DFM kernel
generators); auto (default) tries none, then first,last, then also generators, and keeps
the first whose argmax agreement with FP32 on the calibration frames is >= 98 %.

Writes MODEL.int8.onnx, MODEL.int8.calibration.{json,flatbuffers,cache} (the table ONNX
Runtime's TensorRT execution provider reads with the float model; not a native TensorRT
calibration cache), MODEL.int8.options.json and MODEL.int8.report.{json,md} (mIoU and ORT
latency of FP32, FP16 and INT8 on the same frames; FP16 is exported from --checkpoint or
the checkpoint named in MODEL.json).

examples:
  edge-calibrate int8 e.onnx --data data/synth_train --eval-data data/synth_val -o e.int8.onnx
  edge-calibrate int8 e.onnx --data data/gmrp --frames 64 --method percentile --threads 2 \\
      --checkpoint runs/e/best.pt -o e.int8.onnx
  edge-calibrate int8 e.onnx --data data/synth --form standard --exclude first,last -o e_std8.onnx
  edge-calibrate int8 e.onnx --data data/gmrp --target tensorrt -o e.trt8.onnx  # zero points 0
"""


def _add_stereo(sub: Any) -> None:
    p = sub.add_parser("stereo", help="calibrate a stereo rig from chessboard pairs",
                       description="Calibrate a stereo rig from chessboard image pairs.",
                       epilog=STEREO_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--pairs", required=True, metavar="DIR", help="folder of image pairs")
    p.add_argument("--board", required=True, metavar="COLSxROWS",
                   help="inner corners of the chessboard, e.g. 9x6")
    p.add_argument("--square", required=True, type=float, metavar="METRES",
                   help="square side in metres, e.g. 0.025")
    p.add_argument("-o", "--output", required=True, help="rig file to write (rig.yaml)")
    p.add_argument("--detector", default="classic", choices=["classic", "sb"],
                   help="corner detector: findChessboardCorners + cornerSubPix (classic, "
                        "default) or findChessboardCornersSB")
    p.add_argument("--joint", action="store_true",
                   help="refine intrinsics and extrinsics jointly after the per-camera solve")
    p.add_argument("--k3", action="store_true", help="also estimate the k3 distortion term")
    p.add_argument("--alpha", type=float, default=0.0,
                   help="stereoRectify scaling: 0 only valid pixels (default), 1 all pixels, "
                        "-1 OpenCV's default")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the report as JSON")


def _add_road(sub: Any) -> None:
    p = sub.add_parser("road", help="calibrate the roll and road model of a fixed rig",
                       description="Estimate a fixed rig's roll angle and typical road model.",
                       epilog=ROAD_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--source", metavar="DIR|VIDEO", help="dataset folder or stereo video")
    p.add_argument("--camera", metavar="SPEC",
                   help="camera: 0, 0,1, csi://N, gst:PIPELINE, v4l2://..., or realsense")
    p.add_argument("--demo", action="store_true", help="the synthetic demo sequence")
    p.add_argument("--rig", help="rig file to update (required for video and cameras)")
    p.add_argument("-o", "--output", required=True, help="rig file to write (may be --rig)")
    p.add_argument("--frames", type=int, default=100, help="frames to use (default 100)")
    p.add_argument("--stride", type=int, default=1, help="use every k-th frame (default 1)")
    p.add_argument("--min-frames", type=int, default=3,
                   help="fewest non-degraded frames for a result (default 3)")
    p.add_argument("--seed", type=int, default=0, help="demo sequence seed (default 0)")
    p.add_argument("--set", dest="overrides", action="append", metavar="KEY=VALUE",
                   help="dt.*, stereo.* or scene.* override (repeatable)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the report as JSON")


def _add_int8(sub: Any) -> None:
    from calibration.int8 import ACTIVATION_TYPES, FORMS, METHODS, TARGETS

    p = sub.add_parser("int8", help="quantise an exported model to INT8 and report accuracy",
                       description="Static INT8 (QDQ) quantisation of an exported model.",
                       epilog=INT8_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("model", help="FP32 .onnx written by edge-export")
    p.add_argument("--data", required=True, metavar="DIR", help="calibration dataset folder")
    p.add_argument("-o", "--output", required=True, help="INT8 model to write (.onnx)")
    p.add_argument("--eval-data", metavar="DIR",
                   help="evaluation dataset (default: the frames of --data not calibrated on)")
    p.add_argument("--frames", type=int, default=32, help="calibration frames (default 32)")
    p.add_argument("--eval-frames", type=int, default=0,
                   help="evaluation frames at most (default: all)")
    p.add_argument("--method", default="minmax", choices=METHODS,
                   help="calibration method (default minmax)")
    p.add_argument("--percentile", type=float, default=99.999,
                   help="percentile of --method percentile (default 99.999)")
    p.add_argument("--form", choices=FORMS, help="output form (default: the input's)")
    p.add_argument("--exclude", default="auto", metavar="LIST",
                   help="float islands: auto (default), none, or a comma list of first, last, "
                        "generators and node names")
    p.add_argument("--target", default="cpu", choices=TARGETS,
                   help="cpu (ONNX Runtime CPU; default) or tensorrt: every zero point 0 "
                        "(int8 symmetric activations and weights), dfm nodes as plugins, "
                        "checked with check-trt")
    p.add_argument("--trt-version", metavar="X.Y",
                   help="TensorRT version a tensorrt target is checked against (default: "
                        "the installed TensorRT's, else 10.3)")
    p.add_argument("--activation-type", default=None, choices=ACTIVATION_TYPES,
                   help="activation type (default: uint8 for cpu, int8 for tensorrt)")
    p.add_argument("--symmetric-activations", action="store_true", default=None,
                   help="symmetric activation ranges (zero point 0; always for tensorrt)")
    p.add_argument("--reduce-range", action=argparse.BooleanOptionalAction, default=None,
                   help="7-bit weights (default: on where this CPU is x86 without VNNI, whose "
                        "uint8 x int8 products can saturate; off elsewhere)")
    p.add_argument("--per-tensor", action="store_true",
                   help="one weight scale per tensor instead of per output channel")
    p.add_argument("--checkpoint", help="checkpoint of the model, for the FP16 row")
    p.add_argument("--no-fp16", action="store_true", help="skip the FP16 row")
    p.add_argument("--threads", type=int, help="ONNX Runtime threads of every session")
    p.add_argument("--latency-iters", type=int, default=10,
                   help="round-robin timed runs per model (default 10; 0 = no timing)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true", help="print the report as JSON")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="edge-calibrate", description=__doc__, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_stereo(sub)
    _add_road(sub)
    _add_int8(sub)
    return p


def _print(as_json: bool, report: dict[str, Any], lines: list[str]) -> int:
    """Print the JSON report or the summary lines."""
    print(json.dumps(report, indent=2) if as_json else "\n".join(lines))
    return 0


def _stereo(args: argparse.Namespace) -> int:
    from calibration.stereo import BoardSpec, StereoOptions, calibrate_stereo, save_stereo

    board = BoardSpec.parse(args.board, args.square)
    options = StereoOptions(detector=args.detector, joint=args.joint, k3=args.k3,
                            alpha=args.alpha)
    result = calibrate_stereo(args.pairs, board, options, progress=not args.no_progress)
    rig_path, report_path = save_stereo(result, args.output)
    return _print(args.json, {**result.to_dict(), "rig": str(rig_path),
                              "report": str(report_path)}, result.lines(rig_path, report_path))


def _road(args: argparse.Namespace) -> int:
    from calibration.road import (
        RoadOptions,
        calibrate_road,
        open_source,
        save_road,
        split_overrides,
    )
    from edge.rig import load_rig

    sets = split_overrides(parse_set_args(args.overrides))
    options = RoadOptions(frames=args.frames, stride=args.stride, min_frames=args.min_frames,
                          dt=sets["dt"], stereo=sets["stereo"])
    rig = load_rig(args.rig) if args.rig else None
    source = open_source(source=args.source, demo=args.demo, camera=args.camera, rig=rig,
                         frames=None, scene=sets["scene"], seed=args.seed)
    result = calibrate_road(source, options, rig=rig, progress=not args.no_progress)
    rig_path, report_path = save_road(result, rig or result.frame_rig, args.output)
    return _print(args.json, {**result.to_dict(), "rig": str(rig_path),
                              "report": str(report_path)}, result.lines(rig_path, report_path))


def _int8(args: argparse.Namespace) -> int:
    from calibration.int8 import Int8Options, quantize_int8

    text = args.exclude.strip()
    exclude = () if text.lower() == "none" else tuple(
        t.strip() for t in text.split(",") if t.strip())
    options = Int8Options(
        target=args.target, trt_version=args.trt_version, method=args.method,
        frames=args.frames, eval_frames=args.eval_frames, form=args.form,
        per_channel=not args.per_tensor, activation_type=args.activation_type,
        symmetric_activations=args.symmetric_activations, reduce_range=args.reduce_range,
        percentile=args.percentile, exclude=exclude, fp16=not args.no_fp16,
        threads=args.threads, latency_iters=args.latency_iters)
    result = quantize_int8(args.model, args.data, args.output, options,
                           eval_data=args.eval_data, checkpoint=args.checkpoint,
                           progress=not args.no_progress)
    return _print(args.json, result.summary(), result.lines())


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    commands = {"stereo": _stereo, "road": _road, "int8": _int8}
    return run_cli(f"edge-calibrate {args.command}", lambda: commands[args.command](args))


if __name__ == "__main__":
    sys.exit(main())
