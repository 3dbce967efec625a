"""edge-eval: a checkpoint or ONNX model on a labelled set -> the benchmark's metrics."""

from __future__ import annotations

import argparse
import sys

from edge.cli import run_cli
from edge.cli.provider_args import add_provider_arguments, provider_kwargs
from edge.overrides import parse_set_args

EPILOG = """\
Prints the metrics table (precision, recall, F-score, IoU, AP per class; mFsc, mIoU, mAP
over drivable area and road anomaly) and, with --out, writes metrics.json (the metrics
file edge-profile --miou reads), pr_curve.png, overlays/ and config.yaml. An .onnx model
runs with ONNX Runtime only (no torch needed); a .pt checkpoint runs in torch.

--set keys: batch, threads, device, providers, fp16, engine_cache, timing_cache, int8_table,
device_id, bins, resolution (auto|network|source),
overlays, kitti_bev, delta, roll, second_modality, limit, frame_list, decision (model: the
model's operating point, argmax without one | argmax | an anomaly probability, 0.8),
outline (model: anomaly outlines cut by colour where the model carries outline_prob, at
that threshold | colour | none). metrics.json records the decision, the outline and each
class's best_threshold (IoU, threshold).

examples:
  edge-eval --model runs/e/best.pt --data data/gmrp_test --out eval/e_torch
  edge-eval --model e.onnx --data data/gmrp_test --out eval/e_onnx --threads 2 --json
  edge-eval --model e.onnx --data data/kitti_road --layout kitti --out eval/kitti
  edge-eval --model e.onnx --data data/gmrp --set limit=50 --set resolution=source
  edge-eval --model selfsup.onnx --data labels/drive9 --set decision=argmax
  edge-eval --model selfsup.onnx --data labels/drive9 --set outline=none  # no colour cut
  edge-eval --data data/gmrp --cv                  # road c_v of every modality, no model
  edge-eval --model e.onnx --data data/gmrp_test --providers tensorrt --fp16 --engine-cache ~/trt
"""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="edge-eval", description=__doc__, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", help="checkpoint (.pt, edge-train) or model (.onnx, edge-export)")
    p.add_argument("--data", required=True, help="labelled dataset folder")
    p.add_argument("--layout", default="auto", choices=["auto", "gmrp", "synthetic", "kitti"],
                   help="dataset layout (default: detected)")
    p.add_argument("--out", help="output folder (default: print only, write nothing)")
    p.add_argument("--set", dest="overrides", action="append", metavar="KEY=VALUE",
                   help="evaluation option (repeatable), e.g. limit=100")
    p.add_argument("--batch", type=int, help="frames per inference call (key batch)")
    p.add_argument("--threads", type=int, help="torch / ONNX Runtime threads (key threads)")
    p.add_argument("--device", help="torch device for checkpoints: auto, cpu, cuda")
    p.add_argument("--providers", help="ONNX Runtime providers, comma-separated: cuda,cpu")
    add_provider_arguments(p)
    p.add_argument("--overlays", type=int, help="frames drawn as overlays (default 4)")
    p.add_argument("--cv", action="store_true",
                   help="also report the road c_v of every second modality (alone without "
                        "--model)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the metrics JSON")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def body() -> int:
        from edge.evaluation import load_eval_config, run_eval

        overrides = parse_set_args(args.overrides)
        for key in ("batch", "threads", "device", "overlays"):
            if getattr(args, key) is not None:
                overrides[key] = getattr(args, key)
        if args.providers:
            overrides["providers"] = [s.strip() for s in args.providers.split(",") if s.strip()]
        overrides.update(provider_kwargs(args))
        output = run_eval(args.model, args.data, layout=args.layout, out_dir=args.out,
                          config=load_eval_config(overrides), cv=args.cv,
                          progress=not args.no_progress and not args.json)
        print(output.json() if args.json else output.text, end="")
        return 0

    return run_cli("edge-eval", body)


if __name__ == "__main__":
    sys.exit(main())
