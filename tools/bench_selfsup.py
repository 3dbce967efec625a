"""Self-supervised training from geometry labels on synthetic sequences, and the geometry mode
on the two real GMRP frames: tables of IoU.

Synthetic part (ground truth used only to score): rendered stereo sequences
(the smoke recipe's scenes at 240 x 320) recorded as several drives, each its own
seed (road, textures, anomalies), as a robot records (:func:`write_drives`);
SGBM on every pair; ``edge-label``'s geometry labels (255 = ignore) of each
training drive into its own folder; a tiny DFM-RTFNet (the smoke recipe's network, at
``--input``) trained on all those folders (``edge-train --data`` once per drive: the
README's recipe) **without ground truth**, and the same network trained on the
ground-truth labels of the same frames (same inputs, epochs and steps). Scored
on held-out drives: the geometry mode itself (every pixel), its labels
(labelled pixels only, and their share) and both models (every pixel, their
inputs from SGBM as well); IoU and the anomaly precision (a model that paints
what its labels never show as anomaly has a low one). Each model chooses its
operating point (``edge-train --set operating_point=true``) on ``--val-drives``
more drives, the label model on their geometry labels only, and is scored at it
and at argmax. With ``--weak-weight W`` (default 0.2) a third model is the label
model trained with ``edge-label``'s weak labels too (``--set weak_weight=W``).

The checkpoint validation chose (2026-12-24, an AVX2-only EPYC): each model is scored as
``best.pt``, the epoch of the best validation mIoU on the validation drives' labels (the
recipe's export), not ``last.pt``. The defaults (``--seeds 0 0``, 36 min alone; the same
data and models, to the digit, as the run below): with weak labels epoch 4, the outline at
p >= 0.65 0.707 every pixel (precision 0.964), 0.792 on the labels' pixels: above the
geometry mode (0.686) and its labels (0.772); plain at p >= 0.770 0.572; without weak
labels epoch 4, 0.636 / 0.789; the ground-truth model's best epoch is its last. ``--seed
1000 --seeds 0 0`` (other drives, 46 min, every best.pt the last epoch): the mode 0.399,
the labels 0.539 on their 89 %; with weak labels and the outline 0.618 / 0.703 (plain
0.509 / 0.616), without weak labels 0.618 / 0.698, ground truth 0.827 (plain 0.706). At
256 x 320 (``--input 256 320``; that run's models predate ``outline_point``, so the
threshold by training's own ``validate(..., outline=True)`` over its ``--work``): with
weak labels best.pt (epoch 4) at p >= 0.75 0.686 / 0.780 (the mode 0.686, 0.6862 against
0.6858), without them 0.694 / 0.783; last.pt at 0.90 0.673 / 0.754.

The colour outline (2026-12-24, an AVX2-only EPYC, the defaults, 52 min beside other
jobs; ``--no-outline`` skips it; the models then were each run's ``last.pt``): every model
trained with ``outline_point`` too, so it carries the threshold of its best anomaly IoU
with its anomalies cut from the image by colour (:func:`edge.postprocess.colour_outline`),
chosen on the validation drives (the label models on their geometry labels). Plain ->
outline, every pixel: the ground-truth model 0.676 -> 0.804 (p >= 0.55, precision 0.967);
with weak labels 0.571 -> 0.671 (p >= 0.90, precision 0.979), on the labels' pixels 0.692
-> 0.753; without them 0.507 -> 0.671: the last epoch's threshold on geometry labels
(0.90) counts every anomaly the network finds beyond them as false; at 0.75 the same
model scores 0.718 / 0.800 (a scratch sweep over ``--work``).

The geometry's seeds beyond the sure range (``geometry.far_seeds``, 2026-12-24, an
AVX2-only EPYC, the defaults, 33 min; before: ``--pipeline-set geometry.far_seeds=false``):
the geometry mode 0.686 on every pixel (0.594), its labels 0.772 on their 88 % (0.736);
the label model at p >= 0.949 0.507, 0.612 on the labels' pixels (argmax 0.384, precision
0.41: the labels now mark far anomalies and leave the far road at 255); with weak labels
at p >= 0.889 0.571, 0.692 (drivable 0.942, precision 0.81): better on every figure; the
ground-truth model 0.676 (unchanged: the same inputs), under the geometry mode.
The 40 rendered seeds (``--seeds``) 0.661 (0.629), precision 0.898 (0.908); GMRP unchanged.
At the scenes' size (``--input 256 320 --seeds 0 0``, 53 min) the ground-truth model beats the
mode (0.747 at p >= 0.759), the label models do not: with weak labels 0.604 at p >= 0.893,
0.712 on the labels' pixels against their 0.772; without them 0.515, 0.711.

Weak labels (2026-12-24, an AVX2-only EPYC, the defaults, 31 min): at its point
(p >= 0.840) drivable IoU 0.941 and anomaly 0.512, precision 0.826, on every pixel,
against the label model's 0.923, 0.532, 0.791; on the labels' pixels 0.620 (0.662). Its
false anomaly pixels away from any anomaly on the pixels the labels ignore: 0.9 k at
p >= 0.7 (4.1 k). Scratch runs over the same kept ``--work`` (the same seeds give the same
data and, here, the same label model to the digit): the weak labels without the
``colour_band`` gap around each anomaly taught thinner anomalies (best IoU over the
threshold 0.535 every pixel, as without weak labels); with it 0.555, on the labels'
pixels 0.669 (without weak labels 0.698); at 256 x 320 with the flip average 0.597 every
pixel (the geometry mode 0.594), 0.721 on the labels' pixels (0.736). A threshold chosen on
the drives' geometry labels, or on their labels and weak labels together (0.85, 0.90),
lands above the best one on ground truth (0.6-0.7): it chooses the teacher's caution.

With the operating point (2026-12-24, an AVX2-only EPYC, the defaults then, 22 min): the
label model at p >= 0.863 scores 0.532 on every pixel, precision 0.791 (argmax 0.481,
0.575), and 0.662 on the labels' pixels (argmax 0.661) against the labels' 0.736; the
ground-truth model at p >= 0.720 0.676 (argmax 0.651). The threshold trades the label
model's fat blobs for precision; it does not make it beat its labels. The budget of the
closest model (256 x 320, the flip average, t = 0.4; 0.721 on the labels' pixels): it
clears 4.1 k of the labels' 4.7 k false anomaly pixels and recovers ~3 k of their misses,
but adds 4.7 k false pixels of its own (3.3 k within 5 px of a true anomaly) and misses
3.85 k the labels mark: it loses through its soft outlines, not through its labels.

Defaults: 1536 training frames in 64 drives of 24, 6 epochs. The lever was the
number of drives (2026-12-21, model on geometry labels / on ground truth, anomaly IoU
every pixel): 192 frames in 8 drives for 24 epochs (4608 frame visits) 0.290 / 0.255,
for 96 epochs 0.298 / 0.294 (the learning rate has decayed to nothing by epoch 40 and
the training loss sits at 0.035: the network had learnt its 8 drives); at 9216 visits
768 frames in 32 drives for 12 epochs 0.481 / 0.517, 1536 in 64 for 6 epochs 0.502 /
0.664 with the drives merged into one folder, 0.450 / 0.700 with one folder per drive
(another frame order and other augmentation draws: the label model's spread). Earlier
(8 drives, the helper's runs): one drive of 192 frames instead of 8: drivable IoU 0.747
vs 0.887; input 192 x 256 rather than 128 x 192 (anomalies shrunk to a few pixels):
0.887 / 0.077 vs 0.805 / 0.054 drivable / anomaly IoU (on ground truth 0.929 / 0.363
vs 0.849 / 0.098); anomaly class weight 2 instead of the recipe's 5: 0.875 / 0.054,
kept at 5. The labels' rule for far background (``edge/geometry/labels.py``) came from
this bench: with everything beyond the sure range but anomalies at 255 the network
painted the never-labelled backdrop as anomaly (precision 0.08). Subtracting log 5
from the anomaly logit at test time (undoing the class weight's bias) moved the
8-drive model's anomaly IoU by 0.02 at most; on the 64-drive model at 256 x 320 below
it gave 0.517 / 0.690 from 0.443 / 0.661 and cost the ground-truth model 0.03: an
operating point on the PR curve, not a fix.

The same 64 drives, both models retrained (2026-12-21; every pixel / the labels' pixels):
``--input 256 320`` (the scenes' width; 256 rows, the next multiple of 32 above 240):
model on geometry labels 0.443 / 0.661, on ground truth 0.784 / 0.847 (from 0.664): the
resolution helps the model on ground truth, not the one on labels; adding ``--set
class_weights=[1,1,1]`` (the recipe's anomaly weight 5 dropped): 0.480 / 0.671, anomaly
precision 0.62 / 0.91. Where the geometry-label model errs (256 x 320, weight 5, scratch
script over ``--work``): it recalls 96 % of the anomaly pixels its labels mark and 23 %
of those they call road or background (the ground-truth model 83 %), and clears 78 % of
the labels' false anomaly pixels; but it paints 64 k false anomaly pixels where the
labels have 4.7 k, three quarters of them on pixels the labels leave at 255 (far road,
the halo around each anomaly), where it never had a label. Its recall on the labels'
pixels (0.72 at weight 1) stays under theirs (0.78): it learns their systematic misses,
the low bases and flat anomalies the geometry cannot tell from the road.

Six more levers on the 64 drives in one folder (2026-12-21, retrained over a kept
``--work``; every pixel / the labels' pixels; that run's default 0.502 / 0.651):
``--margin 0`` (89 % labelled; the labels 0.717 on their pixels) 0.463 / 0.635;
``--border 0`` (the drivable pixels beside each anomaly labelled; 90 %, the labels 0.728)
0.475 / 0.673; the road beyond the sure range labelled drivable instead of 255 (a trial rule in
``edge/geometry/labels.py``, not kept: 93 % labelled, the labels 0.706) 0.484 / 0.601,
anomaly precision 0.60 -> 0.69, drivable IoU 0.921 -> 0.931; ``--epochs 24`` (4x the
budget, the learning rate annealed to 0.0005, training loss 0.022) 0.433 / 0.623, its false
anomaly pixels on never-labelled pixels away from any anomaly 9.9 k -> 24.8 k: a longer
training fits the labels' errors and the unlabelled pixels more, not less; the learning
rate annealed within 6 epochs (``--set lr_decay=0.68``) 0.482 / 0.631; every measured pixel
keeping the geometry class (255 on holes only, a trial rule: the labels 0.603 on their 98 %)
0.455 / 0.556, drivable 0.938. An offset on the anomaly logit at test time traces the PR
curve: the default model's best every-pixel IoU is 0.531 (offset -1, precision 0.73), on
the labels' pixels 0.667 (-0.5); the ground-truth model's 0.684.

The default again (2026-12-23, an AVX2-only EPYC; a scratch decomposition over ``--work``):
the labels 0.736 on their 88 %; model on geometry labels 0.430 / 0.596, on ground truth
0.630 / 0.706. So at this budget even a model trained on ground truth does not beat the
labels on their own pixels; at 256 x 320 it does (0.847). The geometry-label model finds
more of the anomalies than its labels: 76 k true anomaly pixels against their 60 k, some
of them far ones the labels leave at 255. But it paints 25.9 k false anomaly pixels where
its labels say drivable (the ground-truth model 7.2 k) and 49.6 k on ignored pixels
(18.9 k). 69 % of those lie within 12 px of a true anomaly: blobs fatter than the objects,
whose outline no label bounds. The rest lie at the image's side edges and on the far road.
The two levers that tightened them, together (``--border 0 --set class_weights=[1,1,1]``,
retrained over the same ``--work``): 0.496 on every pixel, 0.651 on the default labels'
pixels, 0.628 against its own labels' 0.728. Its false anomaly pixels fell from 81.6 k to
22.2 k, and its true ones from 76 k to 58 k: a precision for recall trade, not a fix.
The same kept ``--work``, a decision threshold on the anomaly probability (anomaly where
p > t, else the larger of the other two) chosen on eight training drives' geometry labels
only: t = 0.9 (their IoU 0.742; argmax 0.642), on the test drives 0.538 / 0.675 against
the labels' 0.736 (false anomaly pixels on the labels' pixels 10.6 k at t = 0.8, the
labels' 4.7 k; true ones 58.9 k, theirs 59.9 k). The ground-truth model at its own t = 0.7:
0.682 / 0.747, above the labels. The class weight's bias undone, the geometry-label model
still learns its labels' misses (16.8 k true anomaly pixels they call road or background).
At 256 x 320 (2026-12-24, the same kept ``--work``; the ``--border 0`` labels, ``--set
class_weights=[1,1,1]``, 6 epochs in 828 s): the threshold chosen on the training drives'
own labels (t = 0.7) gives 0.452 on every pixel and 0.665 on the default labels' pixels
(at the best threshold, t = 0.4: 0.709); the average with the horizontally flipped input
at test time (t = 0.6) 0.460 / 0.694 (best 0.721), against the labels' 0.736. The default model at
192 x 256 with the flip average: 0.543 / 0.684 (t = 0.8). Closer on the labels' pixels,
not above them; further on every pixel. At t = 0.4 (flip average) its counts on the labels'
pixels are its labels' own within 1 k pixels: 59.1 k true, 5.3 k false and 17.6 k missed
anomaly pixels against their 59.9 k, 4.7 k and 16.8 k. The student reproduces its teacher
where the teacher speaks; it could beat it only where the teacher's errors vary from frame
to frame, and these do not: of the 16.8 k, 10.8 k are anomalies beside the road region
(cut off by the image's side, or above the region's top row) labelled background, and
5.9 k anomalies too flat for the height rule labelled drivable, in every drive.

Real part: the geometry mode on the two shared GMRP frames, scored on the
reader's crop (rows 0:690, columns 180:1100), as the issue's table; with
``--baseline-masks DIR`` also the masks of an earlier run (``edge-run
--images ../shared/data/gmrp --save-masks`` with older code); and on the rendered
single scenes of ``--seeds`` (default 200-239, held out). ``--pipeline-set KEY=VALUE``
(edge-run's ``--set`` keys) changes every geometry run of the bench: the labels, the
mode, the real frames and the seeds.

    python tools/bench_selfsup.py                # 45-50 min on 2 cores, ~4 GB in the temp dir
    python tools/bench_selfsup.py --train-frames 192 --drives 8 --epochs 24  # 8 min, weaker
    python tools/bench_selfsup.py --skip-synthetic --baseline-masks runs/before/masks
    python tools/bench_selfsup.py --pipeline-set geometry.far_seeds=false  # the rule before
    python tools/bench_selfsup.py --device cuda --train-frames 6144 --drives 256  # a GPU
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from edge.data.readers import open_dataset
from edge.data.synthetic import SceneConfig, render_scene, write_dataset
from edge.geometry.labels import LabelConfig
from edge.overrides import parse_set_args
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


def write_drives(out: Path, scene: SceneConfig, frames: int, drives: int, seed: int
                 ) -> list[Path]:
    """``drives`` recorded drives of ``frames // drives`` frames each, one folder per drive.

    Drive k is ``write_dataset(out / f"drive{k:03d}", ..., seed + k, sequence=True)`` (its
    own road, textures and anomalies; frames ``seq_<seed + k>_<index>``), as a robot records
    several drives. Returns the drive folders in order.
    """
    if drives < 1 or frames < drives:
        raise SystemExit(f"{frames} frames in {drives} drives: need 1 <= drives <= frames")
    return [write_dataset(out / f"drive{k:03d}", scene, frames // drives, seed + k,
                          sequence=True).parent for k in range(drives)]


def _frames(folders: list[Path]) -> list:
    """The frames of several dataset folders, in order (one list to score)."""
    return [frame for folder in folders for frame in open_dataset(folder)]


def _label(drives: list[Path], out: Path, config, labels: LabelConfig
           ) -> tuple[list[Path], float]:
    """``edge-label`` of every drive into ``out/<drive>``: (label folders, labelled share)."""
    folders, labelled, total = [], 0.0, 0
    for drive in drives:
        summary = label_source(SourceSpec("path", drive), out / drive.name, config=config,
                               labels=labels)
        n = summary["frames"]
        folders.append(out / drive.name)
        labelled += summary["labelled"] * n
        total += n
    return folders, labelled / total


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


def _train(data: list[Path], out: Path, args: argparse.Namespace,
           val: list[Path] | None = None, weak_weight: float = 0.0) -> Path:
    """The checkpoint of the network trained on ``data`` that the recipe exports: with
    ``val`` (label folders, no ground truth for the geometry-label model) ``best.pt``, the
    epoch of the best validation mIoU, its operating point chosen there
    (``operating_point``); without, ``last.pt``. ``weak_weight`` > 0 also learns the
    folders' weak labels (``weak/``)."""
    from edge.training.engine import train

    overrides = {**SMOKE_RECIPE.model, **SMOKE_RECIPE.train, "epochs": args.epochs,
                 "input_height": args.input[0], "input_width": args.input[1],
                 "val_fraction": 0.0, "cache_dir": str(out.parent / "cache"),
                 "operating_point": bool(val), "outline_point": bool(val) and args.outline,
                 "weak_weight": weak_weight,
                 **parse_set_args(args.overrides)}
    result = train(SMOKE_RECIPE.setup, data, val_data=val or None, out_dir=out,
                   overrides=overrides, device=args.device, progress=False)
    return result.best or result.last


def _model_scores(checkpoint: Path, data: list[Path], device: str, decision: str = "model",
                  outline: str = "model") -> tuple[float, float, float]:
    """(drivable IoU, anomaly IoU, anomaly precision), 0..1, every labelled pixel of the
    folders ``data``; ``decision``: ``model`` (its operating point) or ``argmax``;
    ``outline``: ``model`` (the colour outline where the model has its threshold) or
    ``none``."""
    from edge.evaluation import EvalConfig, evaluate

    config = EvalConfig(resolution="source", batch=8, device=device, decision=decision,
                        outline=outline)
    m = evaluate(checkpoint, _frames(data), config=config, dataset_name="test").metrics
    c = m["classes"]
    return (c["drivable"]["iou"] / 100.0, c["anomaly"]["iou"] / 100.0,
            c["anomaly"]["precision"] / 100.0)


def _point(checkpoint: Path, outline: bool = False) -> str:
    """The checkpoint's operating point (with ``outline``: the colour outline's), for the
    table's note."""
    from edge.models import read_checkpoint

    config = read_checkpoint(checkpoint)["config"]
    t = config.get("outline_prob") if outline else config.get("anomaly_prob")
    return "argmax" if t is None else (f"anomaly where p >= {t:.3f}"
                                       + (", colour outline" if outline else ""))


def synthetic(args: argparse.Namespace, work: Path) -> list[tuple[str, float, float, float, str]]:
    # the smoke recipe's scenes at 240 x 320: at 128 x 192 a 0.12 m baseline resolves 10 cm
    # only up to ~2.5 m (the sure range), short of the scenes' 1.2-4 m anomalies
    scene = SceneConfig.from_dict({**SMOKE_RECIPE.scene, "height": 240, "width": 320})
    train_drives = write_drives(work / "train", scene, args.train_frames, args.drives,
                                args.seed)
    test_drives = write_drives(work / "test", scene, args.test_frames, args.test_drives,
                               args.seed + 10_000)
    val_drives = write_drives(work / "val", scene, args.val_drives * (
        args.train_frames // args.drives), args.val_drives, args.seed + 20_000) \
        if args.val_drives else []
    stereo = pipeline_config(args.pipeline, disparity="stereo")
    labels_config = LabelConfig(margin=args.margin, border=args.border)
    t0 = time.perf_counter()
    train_geo, train_share = _label(train_drives, work / "train_geo", stereo, labels_config)
    test_geo, test_share = _label(test_drives, work / "test_geo", stereo, labels_config)
    val_geo = _label(val_drives, work / "val_geo", stereo, labels_config)[0] \
        if val_drives else []
    t_label = time.perf_counter() - t0

    def with_truth(geo: list[Path], truth: list[Path], out: str, **kw) -> list[Path]:
        return [_with_truth(g, t, work / out / g.name, **kw) for g, t in zip(geo, truth)]

    train_gt = with_truth(train_geo, train_drives, "train_gt")
    val_gt = with_truth(val_geo, val_drives, "val_gt")
    test_eval = with_truth(test_geo, test_drives, "test_eval")
    test_labelled = with_truth(test_geo, test_drives, "test_labelled", keep_ignore=True)

    mode, labels = Tally(), Tally()
    pipe = Pipeline(config=stereo)
    for truth, geo in zip(_frames(test_drives), _frames(test_geo), strict=True):
        assert truth.name == geo.name, (truth.name, geo.name)
        mode.add(pipe.process_frame(truth).classes, truth.label)
        labels.add(geo.label, truth.label, geo.label != 255)

    rows = [("geometry mode (SGBM), every pixel", mode.iou(1), mode.iou(2), mode.precision(2),
             ""),
            ("geometry labels, labelled pixels", labels.iou(1), labels.iou(2),
             labels.precision(2),
             f"{100 * labels.kept / labels.total:.0f}% labelled (train: "
             f"{100 * train_share:.0f}%, test: {100 * test_share:.0f}%)")]
    t0 = time.perf_counter()
    a = _train(train_geo, work / "run_geo", args, val_geo)
    t_a = time.perf_counter() - t0
    t0 = time.perf_counter()
    b = _train(train_gt, work / "run_gt", args, val_gt)
    t_b = time.perf_counter() - t0
    label_models = [("model trained on geometry labels", a, t_a)]
    if args.weak_weight > 0:
        t0 = time.perf_counter()
        weak = _train(train_geo, work / "run_weak", args, val_geo, args.weak_weight)
        label_models.append((f"model trained on geometry and weak labels (weak_weight "
                             f"{args.weak_weight:g})", weak, time.perf_counter() - t0))
    # (decision, outline, colour outline shown): the colour outline at its own threshold,
    # the plain operating point, argmax
    decisions = [("model", "none", False), ("argmax", "none", False)] if val_drives \
        else [("model", "none", False)]
    if val_drives and args.outline:
        decisions.insert(0, ("model", "model", True))
    for name, ckpt, seconds in label_models:
        for decision, outline, shown in decisions:
            how = _point(ckpt, shown) if decision == "model" else "argmax"
            rows.append((f"{name} ({how})", *_model_scores(ckpt, test_eval, args.device,
                                                           decision, outline),
                         f"no ground truth; {seconds:.0f} s"))
            rows.append(("the same model, the labels' labelled pixels",
                         *_model_scores(ckpt, test_labelled, args.device, decision, outline),
                         "the pixels of the labels' row"))
    for decision, outline, shown in decisions:
        how = _point(b, shown) if decision == "model" else "argmax"
        rows.append((f"model trained on ground truth ({how})",
                     *_model_scores(b, test_eval, args.device, decision, outline),
                     f"same inputs and budget; {t_b:.0f} s"))
    print(f"(labelling {args.train_frames + args.test_frames} frames: {t_label:.1f} s)")
    return rows


def _gmrp_dir() -> Path:
    """The two shared GMRP samples: ../shared beside the checkout, or /work/shared."""
    for base in (Path(__file__).resolve().parents[2] / "shared", Path("/work/shared")):
        if (base / "data" / "gmrp" / "sample1_rgb.png").is_file():
            return base / "data" / "gmrp"
    raise SystemExit("the GMRP samples are not in ../shared/data/gmrp nor /work/shared/data/gmrp")


def real(baseline: Path | None, overrides: dict
         ) -> list[tuple[str, str, float, float, str, float]]:
    """Rows of the GMRP table; ``overrides``: ``--pipeline-set`` keys of the geometry run."""
    ds = open_dataset(_gmrp_dir())
    pipe = Pipeline(config=pipeline_config(overrides))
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


def rendered(seeds: range, overrides: dict) -> tuple[Tally, float]:
    """The geometry mode (SGBM) on rendered single scenes 320 x 240 of ``seeds``: the pooled
    tally and the median time of the mode itself per frame (the pipeline's ``inference``
    stage: after SGBM and the DT), ms."""
    pipe = Pipeline(config=pipeline_config(overrides))
    cfg = SceneConfig(height=240, width=320)
    tally, ms = Tally(), []
    for seed in seeds:
        frame = render_scene(cfg, seed)
        result = pipe.process(frame.rgb, frame.right)
        tally.add(result.classes, frame.label)
        ms.append(result.timings_ms["inference"])
    return tally, float(np.median(ms))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--train-frames", type=int, default=1536)
    p.add_argument("--drives", type=int, default=64,
                   help="the training frames are this many drives (sequences of own seeds)")
    p.add_argument("--test-frames", type=int, default=48)
    p.add_argument("--test-drives", type=int, default=4)
    p.add_argument("--val-drives", type=int, default=4,
                   help="more drives, labelled by the geometry only, where each model's "
                        "operating point is chosen (ground truth for the ground-truth "
                        "model); 0: argmax only, no validation")
    p.add_argument("--input", type=int, nargs=2, default=(192, 256), metavar=("H", "W"),
                   help="network input size, pixels (the scenes are 240 x 320)")
    p.add_argument("--epochs", type=int, default=6)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", dest="overrides", action="append", metavar="KEY=VALUE",
                   help="ModelConfig / TrainConfig key of both trainings (repeatable), "
                        "e.g. class_weights=[1,1,1]")
    p.add_argument("--margin", type=float, default=LabelConfig.margin,
                   help="edge-label --margin of the geometry labels, sigmas")
    p.add_argument("--border", type=int, default=LabelConfig.border,
                   help="edge-label --border of the geometry labels, pixels")
    p.add_argument("--weak-weight", type=float, default=0.2,
                   help="also train the label model with edge-label's weak labels at this "
                        "weight (edge-train --set weak_weight=); 0: not")
    p.add_argument("--no-outline", dest="outline", action="store_false",
                   help="no colour outline threshold (edge-train outline_point) or rows")
    p.add_argument("--threads", type=int, default=2, help="torch threads (1 on a loaded machine)")
    p.add_argument("--device", default="cpu",
                   help="torch device of training and evaluation (cpu, cuda: a budget of "
                        "hundreds of epochs in minutes)")
    p.add_argument("--work", type=Path, help="keep the data and runs here (default: a temp dir)")
    p.add_argument("--skip-synthetic", action="store_true")
    p.add_argument("--baseline-masks", type=Path, help="masks/ of an earlier edge-run")
    p.add_argument("--seeds", type=int, nargs=2, default=(200, 240), metavar=("FIRST", "END"),
                   help="also score the geometry mode on the rendered single scenes of "
                        "seeds FIRST..END-1 (held out: the rules were set on 0-11)")
    p.add_argument("--pipeline-set", action="append", metavar="KEY=VALUE",
                   help="edge-run --set key of every geometry run here (the labels, the "
                        "mode; repeatable), e.g. geometry.far_seeds=false")
    args = p.parse_args()
    args.pipeline = parse_set_args(args.pipeline_set)
    import torch

    torch.set_num_threads(args.threads)
    load = load_average()
    print(f"CPU: {cpu_model()} ({' '.join(cpu_isa()) or 'no AVX2'}), device {args.device}, "
          f"torch threads "
          f"{torch.get_num_threads()}, load average {'?' if load is None else f'{load:.2f}'}")
    print("\nGeometry mode on the two real GMRP frames (scored on the crop 0:690, 180:1100)\n")
    print("| run | frame | drivable IoU | anomaly IoU | anomaly px labelled / predicted | "
          "anomaly precision |\n|---|---|---:|---:|---:|---:|")
    for run, name, d, a, px, pr in real(args.baseline_masks, args.pipeline):
        dv = "" if np.isnan(d) else f"{d:.3f}"
        print(f"| {run} | {name} | {dv} | {a:.3f} | {px} | {pr:.3f} |")
    seeds = range(*args.seeds)
    if seeds:
        t, ms = rendered(seeds, args.pipeline)
        print(f"\nGeometry mode on {len(seeds)} rendered scenes 320x240 (SGBM, seeds "
              f"{seeds.start}-{seeds.stop - 1}): drivable IoU {t.iou(1):.3f}, anomaly IoU "
              f"{t.iou(2):.3f}, anomaly precision {t.precision(2):.3f}; the mode "
              f"{ms:.1f} ms per frame (median, after SGBM and the DT)")
    if args.skip_synthetic:
        return
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        print(f"\nSelf-supervised on synthetic sequences ({args.train_frames} training frames "
              f"in {args.drives} drives, {args.val_drives} validation drives, "
              f"{args.test_frames} held-out in {args.test_drives}, "
              f"320x240, network {args.input[1]}x{args.input[0]}, {args.epochs} epochs, "
              f"seed {args.seed}, labels --margin {args.margin:g} --border {args.border}, "
              f"weak_weight {args.weak_weight:g}"
              f"{', --set ' + ' '.join(args.overrides) if args.overrides else ''}"
              f"{''.join(', --pipeline-set ' + kv for kv in args.pipeline_set or ())})\n")
        rows = synthetic(args, work)
        print("| labels / model | drivable IoU | anomaly IoU | anomaly precision | note |\n"
              "|---|---:|---:|---:|---|")
        for name, d, a, pr, note in rows:
            print(f"| {name} | {d:.3f} | {a:.3f} | {pr:.3f} | {note} |")


if __name__ == "__main__":
    main()
