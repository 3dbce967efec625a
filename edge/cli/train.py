"""edge-train: train or fine-tune a setup on a labelled set (CPU, CUDA, torchrun + DDP)."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from edge.cli import run_cli
from edge.overrides import parse_set_args

EPILOG = """\
Writes RUN_DIR/config.yaml (resolved model + train config), log.jsonl (one JSON record per
epoch: loss, lr, validation metrics), last.pt and best.pt (best validation mIoU; both
resumable with --resume) and, at the end, curve.png (loss and validation IoU per epoch).
--set takes any ModelConfig key (depth, width, dfm_groups, input_height,
second_modality ...) or TrainConfig key (lr, momentum, weight_decay, lr_decay,
warmup_steps, optimizer, epochs, batch_size, crop, flip, class_weights, freeze_bn,
head_bias, val_fraction, train_list, val_list, cache, delta, roll, log_every,
operating_point ...). operating_point=true saves with the weights the anomaly probability
threshold of the best validation anomaly IoU (ModelConfig anomaly_prob), which
edge-export, edge-eval and edge-run apply instead of argmax; outline_point=true with it
also saves the threshold of the best IoU with the anomalies' outlines cut by colour
(outline_prob), where edge-eval and edge-run then cut them.

examples:
  edge-train --setup E --data data/gmrp_train --val-data data/gmrp_val --out runs/e \\
      --backbone-weights resnet50-0676ba61.pth
  edge-train --setup E --data data/gmrp --set val_list=splits/val.txt --out runs/e \\
      --init-checkpoint RTFNet_50.pth
  edge-train --resume runs/e/last.pt --epochs 150          # continue to epoch 150
  edge-train --setup E --data labels/drive1 --data labels/drive2 --data labels/drive3 \\
      --val-data labels/drive4 --set operating_point=true --set outline_point=true \\
      --set weak_weight=0.2 --out runs/selfsup                            # drives
  edge-train --setup E --set depth=18 --set input_height=64 --set input_width=96 \\
      --data out/synth --set val_fraction=0.2 --epochs 5 --out runs/tiny
  torchrun --standalone --nproc_per_node=4 --no-python edge-train --setup E \\
      --data data/gmrp_train --val-data data/gmrp_val --device cuda --out runs/e4
"""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="edge-train", description=__doc__, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--setup", help="setup (A-G, fusenet, dfm-fusenet) or YAML config; "
                                   "optional with --resume")
    p.add_argument("--data", required=True, action="append", metavar="DIR",
                   help="training dataset folder; repeat for several (each drive's "
                        "edge-label folder): they train as one set")
    p.add_argument("--val-data", action="append", metavar="DIR",
                   help="validation dataset folder; repeat for several (held-out drives)")
    p.add_argument("--layout", default="auto", choices=["auto", "gmrp", "synthetic", "kitti"],
                   help="dataset layout (default: detected)")
    p.add_argument("--set", dest="overrides", action="append", metavar="KEY=VALUE",
                   help="ModelConfig or TrainConfig key (repeatable), e.g. lr=0.005")
    p.add_argument("--out", help="run folder (default: runs/<setup>-<time>; with --resume "
                                 "the checkpoint's folder)")
    p.add_argument("--epochs", type=int, help="total epochs (key epochs)")
    p.add_argument("--batch-size", type=int, help="samples per step per process (key "
                                                  "batch_size)")
    p.add_argument("--workers", type=int, help="DataLoader workers per process (key workers)")
    p.add_argument("--resume", help="continue a run from its last.pt / best.pt")
    p.add_argument("--backbone-weights", help="torchvision-layout ImageNet ResNet weights "
                                              "for both encoders")
    p.add_argument("--init-checkpoint", help="official RTFNet checkpoint (non-strict load)")
    p.add_argument("--device", default="auto", help="auto, cpu, cuda or cuda:N (default auto)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true", help="print a JSON summary at the end")
    return p


def _default_out(args: argparse.Namespace) -> Path:
    if args.resume:
        return Path(args.resume).parent
    run_id = os.environ.get("TORCHELASTIC_RUN_ID") if int(os.environ.get("WORLD_SIZE", "1")) > 1 \
        else None
    label = Path(str(args.setup or "run")).stem
    return Path("runs") / f"{label}-{run_id or time.strftime('%Y%m%d-%H%M%S')}"


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def body() -> int:
        from edge.training.engine import train

        overrides = parse_set_args(args.overrides)
        for key in ("epochs", "batch_size", "workers"):
            if getattr(args, key) is not None:
                overrides[key] = getattr(args, key)
        out = Path(args.out) if args.out else _default_out(args)
        result = train(args.setup, args.data, out_dir=out, val_data=args.val_data,
                       layout=args.layout, overrides=overrides, resume=args.resume,
                       backbone_weights=args.backbone_weights,
                       init_checkpoint=args.init_checkpoint, device=args.device,
                       progress=not args.no_progress and not args.json)
        if int(os.environ.get("RANK", "0")) != 0:
            return 0
        if args.json:
            json.dump(result.summary(), sys.stdout, indent=2)
            print()
        else:
            print("\n".join(result.lines()))
        return 0

    return run_cli("edge-train", body)


if __name__ == "__main__":
    sys.exit(main())
