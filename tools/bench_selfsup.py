"""Self-supervised training from geometry labels on synthetic sequences, and the geometry mode
on the two real GMRP frames: tables of IoU.

Synthetic part (ground truth used only to score): rendered stereo sequences
(the smoke recipe's scenes at 240 x 320) recorded as several drives, each its own
seed (road, textures, anomalies), as a robot records (:func:`write_drives`);
SGBM on every pair; ``edge-label``'s geometry labels (255 = ignore) of the
training drives; a tiny DFM-RTFNet (the smoke recipe's network, at ``--input``)
trained on them **without ground truth**, and the same network trained on the
ground-truth labels of the same frames (same inputs, epochs and steps). Scored
on held-out drives: the geometry mode itself (every pixel), its labels
(labelled pixels only, and their share) and both models (every pixel, their
inputs from SGBM as well); IoU and the anomaly precision (a model that paints
what its labels never show as anomaly has a low one).

Defaults: 1536 training frames in 64 drives of 24, 6 epochs. The lever was the
number of drives (2026-12-21, model on geometry labels / on ground truth, anomaly IoU
every pixel): 192 frames in 8 drives for 24 epochs (4608 frame visits) 0.290 / 0.255,
for 96 epochs 0.298 / 0.294 (the learning rate has decayed to nothing by epoch 40 and
the training loss sits at 0.035: the network had learnt its 8 drives); at 9216 visits
768 frames in 32 drives for 12 epochs 0.481 / 0.517, 1536 in 64 for 6 epochs 0.502 /
0.664. Earlier
(8 drives, the helper's runs): one drive of 192 frames instead of 8: drivable IoU 0.747
vs 0.887; input 192 x 256 rather than 128 x 192 (anomalies shrunk to a few pixels):
0.887 / 0.077 vs 0.805 / 0.054 drivable / anomaly IoU (on ground truth 0.929 / 0.363
vs 0.849 / 0.098); anomaly class weight 2 instead of the recipe's 5: 0.875 / 0.054,
kept at 5. The labels' rule for far background (``edge/geometry/labels.py``) came from
this bench: with everything beyond the sure range but anomalies at 255 the network
painted the never-labelled backdrop as anomaly (precision 0.08). Subtracting log 5
from the anomaly logit at test time (undoing the class weight's bias) moved the
8-drive model's anomaly IoU by 0.02 at most: not a lever.

Real part: the geometry mode on the two shared GMRP frames, scored on the
reader's crop (rows 0:690, columns 180:1100), as the issue's table; with
``--baseline-masks DIR`` also the masks of an earlier run (``edge-run
--images ../shared/data/gmrp --save-masks`` with older code).

    python tools/bench_selfsup.py                # 15 min on 2 cores, ~4 GB in the temp dir
    python tools/bench_selfsup.py --train-frames 192 --drives 8 --epochs 24  # 8 min, weaker
    python tools/bench_selfsup.py --skip-synthetic --baseline-masks runs/before/masks
    python tools/bench_selfsup.py --device cuda --train-frames 6144 --drives 256  # a GPU
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from edge.data.readers import open_dataset
from edge.data.synthetic import SceneConfig, write_dataset
from edge.io import write_json_atomic
from edge.pipeline import Pipeline
from edge.pipeline.app import SourceSpec, pipeline_config
from edge.pipeline.labeler import label_source
from edge.profile.environment import cpu_isa, cpu_model, load_average
from edge.training.smoke import SMOKE_RECIPE

CROP = (0, 690, 180, 1100)


class Tally:
    """Pixel counts per class (drivable 1, anomaly 2) against labels; 255 is not counted."""

    def __init__(self) -> None:
        self.tp, self.fp, self.fn = np.zeros(3), np.zeros(3), np.zeros(3)
        self.kept = self.total = 0

    def add(self, pred: np.ndarray, truth: np.ndarray, keep: np.ndarray | None = None) -> None:
        keep = (truth != 255) if keep is None else keep & (truth != 255)
        self.kept += int(keep.sum())
        self.total += truth.size
        for k in (1, 2):
            p, t = (pred == k) & keep, (truth == k) & keep
            self.tp[k] += (p & t).sum()
            self.fp[k] += (p & ~t).sum()
            self.fn[k] += (~p & t).sum()

    def iou(self, k: int) -> float:
        return float(self.tp[k] / max(1.0, self.tp[k] + self.fp[k] + self.fn[k]))

    def precision(self, k: int) -> float:
        return float(self.tp[k] / max(1.0, self.tp[k] + self.fp[k]))


def write_drives(out: Path, scene: SceneConfig, frames: int, drives: int, seed: int) -> Path:
    """``drives`` recorded drives of ``frames // drives`` frames each, in one edge-synth folder.

    Drive k is ``write_dataset(..., seed + k, sequence=True)`` (its own road, textures and
    anomalies; frames ``seq_<seed + k>_<index>``), as a robot records several drives; the
    folders are merged into ``out`` with one ``truth.json`` (the drives' frame entries in
    order, ``seed`` the first drive's, ``drives`` all seeds). Returns ``out``.
    """
    if drives < 1 or frames < drives:
        raise SystemExit(f"{frames} frames in {drives} drives: need 1 <= drives <= frames")
    parts = out.with_name(out.name + ".drives")
    entries: list[dict] = []
    truth: dict = {}
    for k in range(drives):
        drive = parts / str(k)
        truth_k = json.loads(write_dataset(drive, scene, frames // drives, seed + k,
                                           sequence=True).read_text(encoding="utf-8"))
        truth = truth or truth_k
        entries += truth_k["frames"]
        for sub in ("rgb", "right", "depth_u16", "label"):
            (out / sub).mkdir(parents=True, exist_ok=True)
            for path in (drive / sub).iterdir():
                path.replace(out / sub / path.name)
    write_json_atomic(out / "truth.json", {**truth, "frames": entries,
                                           "drives": list(range(seed, seed + drives))})
    shutil.rmtree(parts)
    return out


def _with_truth(inputs: Path, truth: Path, out: Path, *, keep_ignore: bool = False) -> Path:
    """A copy of a labelled folder whose label/ holds the ground truth of the same frames;
    with ``keep_ignore`` only where the folder's own labels are not 255 (255 elsewhere)."""
    shutil.copytree(inputs, out)
    for path in sorted((out / "label").iterdir()):
        gt = cv2.imread(str(truth / "label" / path.name), cv2.IMREAD_UNCHANGED)
        if keep_ignore:
            gt[cv2.imread(str(path), cv2.IMREAD_UNCHANGED) == 255] = 255
        cv2.imwrite(str(path), gt)
    return out


def _train(data: Path, out: Path, args: argparse.Namespace) -> Path:
    from edge.training.engine import train

    overrides = {**SMOKE_RECIPE.model, **SMOKE_RECIPE.train, "epochs": args.epochs,
                 "input_height": args.input[0], "input_width": args.input[1],
                 "val_fraction": 0.0, "cache_dir": str(out.parent / "cache")}
    result = train(SMOKE_RECIPE.setup, data, out_dir=out, overrides=overrides,
                   device=args.device, progress=False)
    return result.last


def _model_scores(checkpoint: Path, data: Path, device: str) -> tuple[float, float, float]:
    """(drivable IoU, anomaly IoU, anomaly precision), 0..1, every labelled pixel of ``data``."""
    from edge.evaluation import EvalConfig, evaluate

    config = EvalConfig(resolution="source", batch=8, device=device)
    m = evaluate(checkpoint, data, config=config).metrics
    c = m["classes"]
    return (c["drivable"]["iou"] / 100.0, c["anomaly"]["iou"] / 100.0,
            c["anomaly"]["precision"] / 100.0)


def synthetic(args: argparse.Namespace, work: Path) -> list[tuple[str, float, float, float, str]]:
    # the smoke recipe's scenes at 240 x 320: at 128 x 192 a 0.12 m baseline resolves 10 cm
    # only up to ~2.5 m (the sure range), short of the scenes' 1.2-4 m anomalies
    scene = SceneConfig.from_dict({**SMOKE_RECIPE.scene, "height": 240, "width": 320})
    train_dir = write_drives(work / "train", scene, args.train_frames, args.drives, args.seed)
    test_dir = write_drives(work / "test", scene, args.test_frames, args.test_drives,
                            args.seed + 10_000)
    stereo = pipeline_config(disparity="stereo")
    t0 = time.perf_counter()
    geo = label_source(SourceSpec("path", train_dir), work / "train_geo", config=stereo)
    test_geo = label_source(SourceSpec("path", test_dir), work / "test_geo", config=stereo)
    t_label = time.perf_counter() - t0
    gt_train = _with_truth(work / "train_geo", train_dir, work / "train_gt")
    test_eval = _with_truth(work / "test_geo", test_dir, work / "test_eval")
    test_labelled = _with_truth(work / "test_geo", test_dir, work / "test_labelled",
                                keep_ignore=True)

    mode, labels = Tally(), Tally()
    pipe = Pipeline(config=stereo)
    truth, frames = open_dataset(test_dir), open_dataset(work / "test_geo")
    for i in range(len(truth)):
        gt = truth[i].label
        mode.add(pipe.process_frame(truth[i]).classes, gt)
        labels.add(frames[i].label, gt, frames[i].label != 255)

    rows = [("geometry mode (SGBM), every pixel", mode.iou(1), mode.iou(2), mode.precision(2),
             ""),
            ("geometry labels, labelled pixels", labels.iou(1), labels.iou(2),
             labels.precision(2),
             f"{100 * labels.kept / labels.total:.0f}% labelled (train: "
             f"{100 * geo['labelled']:.0f}%, test: {100 * test_geo['labelled']:.0f}%)")]
    t0 = time.perf_counter()
    a = _train(work / "train_geo", work / "run_geo", args)
    t_a = time.perf_counter() - t0
    t0 = time.perf_counter()
    b = _train(gt_train, work / "run_gt", args)
    t_b = time.perf_counter() - t0
    rows.append(("model trained on geometry labels", *_model_scores(a, test_eval, args.device),
                 f"no ground truth; {t_a:.0f} s"))
    rows.append(("the same model, the labels' labelled pixels",
                 *_model_scores(a, test_labelled, args.device),
                 "the pixels of the labels' row"))
    rows.append(("model trained on ground truth", *_model_scores(b, test_eval, args.device),
                 f"same inputs and budget; {t_b:.0f} s"))
    print(f"(labelling {args.train_frames + args.test_frames} frames: {t_label:.1f} s)")
    return rows


def _gmrp_dir() -> Path:
    """The two shared GMRP samples: ../shared beside the checkout, or /work/shared."""
    for base in (Path(__file__).resolve().parents[2] / "shared", Path("/work/shared")):
        if (base / "data" / "gmrp" / "sample1_rgb.png").is_file():
            return base / "data" / "gmrp"
    raise SystemExit("the GMRP samples are not in ../shared/data/gmrp nor /work/shared/data/gmrp")


def real(baseline: Path | None) -> list[tuple[str, str, float, float, str, float]]:
    ds = open_dataset(_gmrp_dir())
    pipe = Pipeline()
    runs: dict[str, dict[str, np.ndarray]] = {"after (this code)": {}}
    for i in range(len(ds)):
        frame = ds[i]
        runs["after (this code)"][frame.name] = pipe.process_frame(frame).classes
    if baseline is not None:
        y0, y1, x0, x1 = CROP
        runs = {"before (--baseline-masks)": {}, **runs}
        for name in ds.names:
            mask = cv2.imread(str(baseline / f"{name}.png"), cv2.IMREAD_UNCHANGED)
            runs["before (--baseline-masks)"][name] = (
                mask if mask.shape == (y1 - y0, x1 - x0) else mask[y0:y1, x0:x1])
    rows = []
    for run, masks in runs.items():
        pooled = Tally()
        for i, name in enumerate(ds.names):
            t = Tally()
            gt = ds[i].label
            t.add(masks[name], gt)
            pooled.add(masks[name], gt)
            n_gt, n_pred = int((gt == 2).sum()), int((masks[name] == 2).sum())
            rows.append((run, name, t.iou(1), t.iou(2), f"{n_gt:,} / {n_pred:,}",
                         t.precision(2)))
        rows.append((run, "pooled", float("nan"), pooled.iou(2), "", pooled.precision(2)))
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--train-frames", type=int, default=1536)
    p.add_argument("--drives", type=int, default=64,
                   help="the training frames are this many drives (sequences of own seeds)")
    p.add_argument("--test-frames", type=int, default=48)
    p.add_argument("--test-drives", type=int, default=4)
    p.add_argument("--input", type=int, nargs=2, default=(192, 256), metavar=("H", "W"),
                   help="network input size, pixels (the scenes are 240 x 320)")
    p.add_argument("--epochs", type=int, default=6)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2, help="torch threads (1 on a loaded machine)")
    p.add_argument("--device", default="cpu",
                   help="torch device of training and evaluation (cpu, cuda: a budget of "
                        "hundreds of epochs in minutes)")
    p.add_argument("--work", type=Path, help="keep the data and runs here (default: a temp dir)")
    p.add_argument("--skip-synthetic", action="store_true")
    p.add_argument("--baseline-masks", type=Path, help="masks/ of an earlier edge-run")
    args = p.parse_args()
    import torch

    torch.set_num_threads(args.threads)
    load = load_average()
    print(f"CPU: {cpu_model()} ({' '.join(cpu_isa()) or 'no AVX2'}), device {args.device}, "
          f"torch threads "
          f"{torch.get_num_threads()}, load average {'?' if load is None else f'{load:.2f}'}")
    print("\nGeometry mode on the two real GMRP frames (scored on the crop 0:690, 180:1100)\n")
    print("| run | frame | drivable IoU | anomaly IoU | anomaly px labelled / predicted | "
          "anomaly precision |\n|---|---|---:|---:|---:|---:|")
    for run, name, d, a, px, pr in real(args.baseline_masks):
        dv = "" if np.isnan(d) else f"{d:.3f}"
        print(f"| {run} | {name} | {dv} | {a:.3f} | {px} | {pr:.3f} |")
    if args.skip_synthetic:
        return
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        print(f"\nSelf-supervised on synthetic sequences ({args.train_frames} training frames "
              f"in {args.drives} drives, {args.test_frames} held-out in {args.test_drives}, "
              f"320x240, network {args.input[1]}x{args.input[0]}, {args.epochs} epochs, "
              f"seed {args.seed})\n")
        rows = synthetic(args, work)
        print("| labels / model | drivable IoU | anomaly IoU | anomaly precision | note |\n"
              "|---|---:|---:|---:|---|")
        for name, d, a, pr, note in rows:
            print(f"| {name} | {d:.3f} | {a:.3f} | {pr:.3f} | {note} |")


if __name__ == "__main__":
    main()
