"""The training loop: run folder, resume, validation = edge-eval, DDP = doubled batch."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import torch
import yaml

from edge.evaluation import EvalConfig, evaluate
from edge.models import build_model, read_checkpoint
from edge.training import train
from tests.helpers.training_data import TINY_TRAIN_MODEL, write_tiny_dataset


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("train_data")
    return write_tiny_dataset(root / "train", 6, 11), write_tiny_dataset(root / "val", 3, 500)


def _weights(path):
    return read_checkpoint(path)["model"]


def _max_rel_diff(a, b):
    """Largest |a - b| of a tensor relative to its largest |value|, floored at 1e-2.

    The floor: BatchNorm biases start at 0 and stay under 1e-3 in three steps;
    their gradients are sums over every pixel of the batch with heavy
    cancellation, whose float rounding differs between one and two processes
    (measured: 1.0e-7 after three steps at lr 0.01 in deconv5.0.bn1.bias,
    1e-4 of a 1e-3 floor). The weights of the layers are 1e-2 .. 1, and a
    wrong gradient average or batch split moves them by 1e-2 of that or more.
    """
    worst = 0.0
    for k, v in a.items():
        if v.is_floating_point():
            scale = max(float(v.abs().max()), 1e-2)
            worst = max(worst, float((v - b[k]).abs().max()) / scale)
    return worst


def test_run_folder_resume_and_validation(data, tmp_path):
    train_dir, val_dir = data
    over = {**TINY_TRAIN_MODEL, "batch_size": 3, "cache_dir": str(tmp_path / "cache"),
            "epochs": 1}
    run = tmp_path / "run"
    first = train("E", train_dir, val_data=val_dir, out_dir=run, overrides=over,
                  device="cpu", progress=False)
    assert {p.name for p in run.iterdir()} >= {"config.yaml", "log.jsonl", "last.pt",
                                               "curve.png"}
    assert first.curve == run / "curve.png"
    resolved = yaml.safe_load((run / "config.yaml").read_text())
    assert resolved["model"]["depth"] == 18 and resolved["train"]["epochs"] == 1
    assert resolved["train"]["lr"] == 0.01 and resolved["data"]["val_frames"] == 3
    records = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in records] == [1] and records[0]["best"]
    assert len(first.step_losses) == 2                           # 6 frames / batch 3

    # validation inside training = edge-eval of the saved checkpoint
    assert first.best is not None
    best = read_checkpoint(first.best)
    evaluated = evaluate(first.best, val_dir, config=EvalConfig(batch=1)).metrics
    for key in ("miou", "mfscore", "map"):
        assert evaluated[key] == pytest.approx(best["metrics"][key], abs=0.01)

    # resuming to epoch 2 = training 2 epochs straight
    resumed = train(None, train_dir, val_data=val_dir, out_dir=run, resume=run / "last.pt",
                    overrides={"epochs": 2}, device="cpu", progress=False)
    assert [r["epoch"] for r in resumed.history] == [1, 2]
    assert resumed.history[-1]["lr"] == pytest.approx(0.01 * 0.95)   # ExponentialLR
    ckpt = read_checkpoint(run / "last.pt")
    assert ckpt["epoch"] == 2 and ckpt["scheduler"]["last_epoch"] == 2
    straight = train("E", train_dir, val_data=val_dir, out_dir=tmp_path / "straight",
                     overrides={**over, "epochs": 2}, device="cpu", progress=False)
    assert resumed.step_losses == pytest.approx(straight.step_losses[2:], rel=1e-5)
    assert _max_rel_diff(_weights(run / "last.pt"), _weights(straight.last)) < 1e-4


@pytest.mark.slow
def test_ddp_two_gloo_processes_match_one_process_with_doubled_batch(tmp_path):
    data = write_tiny_dataset(tmp_path / "ddp_data", 12, 21)
    common = {**TINY_TRAIN_MODEL, "freeze_bn": True, "crop": 0.0, "flip": False,
              "shuffle": False, "steps_per_epoch": 3, "epochs": 1, "log_every": 1,
              "cache_dir": str(tmp_path / "cache")}
    one = train("E", data, out_dir=tmp_path / "one", overrides={**common, "batch_size": 4},
                device="cpu", progress=False)
    sets = [arg for k, v in {**common, "batch_size": 2}.items()
            for arg in ("--set", f"{k}={v}")]
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
           "-m", "edge.cli.train", "--setup", "E", "--data", str(data), "--device", "cpu",
           "--out", str(tmp_path / "two"), "--no-progress", *sets]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    records = [json.loads(line) for line in (tmp_path / "two" / "log.jsonl").read_text()
               .splitlines()]
    two = [r["loss"] for r in records if r["event"] == "step"]
    assert len(two) == len(one.step_losses) == 3
    assert two == pytest.approx(one.step_losses, rel=1e-4)
    assert yaml.safe_load((tmp_path / "two" / "config.yaml").read_text())["world_size"] == 2
    assert _max_rel_diff(_weights(tmp_path / "two" / "last.pt"), _weights(one.last)) < 1e-4
    # the steps really moved the weights (so equal weights are not trivially equal)
    torch.manual_seed(0)
    assert one.step_losses[0] != one.step_losses[-1]


def test_a_long_warmup_leaves_the_first_steps_almost_still(data, tmp_path):
    """warmup_steps 1e7: two steps at lr * 1e-7 and 2e-7 barely move the weights."""
    train_dir, _ = data
    over = {**TINY_TRAIN_MODEL, "batch_size": 3, "cache_dir": str(tmp_path / "cache"),
            "epochs": 1, "flip": False, "crop": 0.0, "optimizer": "sgd", "lr": 0.5}
    moved = {}
    for warmup in (0, 10_000_000):
        run = train("E", train_dir, out_dir=tmp_path / f"w{warmup}",
                    overrides={**over, "warmup_steps": warmup}, device="cpu", progress=False)
        torch.manual_seed(0)                  # the engine's seeding: the initial weights
        init = build_model("E", **TINY_TRAIN_MODEL).state_dict()
        after = _weights(run.last)
        moved[warmup] = max(float((after[k] - init[k]).abs().max()) for k in init
                            if k.endswith("conv1.weight"))
    assert moved[0] > 1e-3 and moved[10_000_000] < 1e-6


def test_operating_point_is_chosen_on_validation_and_saved_with_the_weights(data, tmp_path):
    from edge.errors import ConfigError
    from edge.training.engine import _set_operating_point

    train_dir, val_dir = data
    over = {**TINY_TRAIN_MODEL, "batch_size": 3, "cache_dir": str(tmp_path / "cache"),
            "epochs": 2, "operating_point": True, "lr": 0.02}
    run = train("E", train_dir, val_data=val_dir, out_dir=tmp_path / "run", overrides=over,
                device="cpu", progress=False)
    points = [r["operating_point"] for r in run.history]
    last = read_checkpoint(run.last)
    assert all(0 < p["threshold"] < 1 for p in points)      # seeded: both epochs choose
    assert last["config"]["anomaly_prob"] == points[-1]["threshold"]
    assert last["metadata"]["anomaly_prob"] == points[-1]["threshold"]
    # edge-eval of the checkpoint on the validation set decides at its point, with its IoU
    evaluated = evaluate(run.last, val_dir, config=EvalConfig(batch=1)).metrics
    assert evaluated["decision"] == {"class": "anomaly", "threshold": points[-1]["threshold"]}
    assert evaluated["classes"]["anomaly"]["iou"] == pytest.approx(points[-1]["iou"], abs=0.01)
    with pytest.raises(ConfigError, match="operating_point=true chooses"):
        train("E", train_dir, out_dir=tmp_path / "none", overrides=over, device="cpu",
              progress=False)

    # the rule itself: the best threshold in (0, 1) is taken, 0 (all anomaly) is not
    model = build_model("E", **TINY_TRAIN_MODEL)
    assert _set_operating_point(model, {"best_threshold": {"anomaly": {
        "iou": 40.0, "threshold": 0.62}}}) == {"iou": 40.0, "threshold": 0.62}
    assert model.config.anomaly_prob == 0.62
    assert _set_operating_point(model, {"best_threshold": {"anomaly": {
        "iou": 5.0, "threshold": 0.0}}}) is None
    assert model.config.anomaly_prob == 0.62


def test_weak_weight_needs_the_weak_labels_of_edge_label(data, tmp_path):
    from edge.errors import ConfigError, InputError

    over = {**TINY_TRAIN_MODEL, "epochs": 1, "cache_dir": str(tmp_path / "cache"),
            "weak_weight": 0.2}
    with pytest.raises(InputError, match="weak/ folder edge-label writes"):
        train("E", data[0], out_dir=tmp_path / "run", overrides=over, device="cpu",
              progress=False)
    with pytest.raises(ConfigError, match="weak_weight"):
        train("E", data[0], out_dir=tmp_path / "run2", overrides={**over, "weak_weight": 2},
              device="cpu", progress=False)


def test_outline_point_is_chosen_with_the_colour_outline_and_edge_eval_cuts_at_it(data,
                                                                                    tmp_path):
    from edge.errors import ConfigError
    from edge.training.validation import OUTLINE_GRID

    train_dir, val_dir = data
    over = {**TINY_TRAIN_MODEL, "batch_size": 3, "cache_dir": str(tmp_path / "cache"),
            "epochs": 1, "operating_point": True, "outline_point": True, "lr": 0.02}
    run = train("E", train_dir, val_data=val_dir, out_dir=tmp_path / "run", overrides=over,
                device="cpu", progress=False)
    point = run.history[-1]["operating_point"]
    chosen = point["outline"]
    last = read_checkpoint(run.last)
    assert chosen["threshold"] in OUTLINE_GRID
    assert last["config"]["outline_prob"] == chosen["threshold"]
    assert last["metadata"]["outline_prob"] == chosen["threshold"]
    assert last["config"]["anomaly_prob"] == point["threshold"]
    # edge-eval of the checkpoint on the validation set (its grid, as validation) cuts the
    # outlines at that threshold by default, with validation's IoU; other thresholds of
    # the grid score no more
    cfg = {"batch": 1, "resolution": "network", "overlays": 0}
    got = evaluate(run.last, val_dir, config=EvalConfig(**cfg)).metrics
    assert got["outline"] == "colour"
    assert got["decision"] == {"class": "anomaly", "threshold": chosen["threshold"]}
    assert got["classes"]["anomaly"]["iou"] == pytest.approx(chosen["iou"], abs=0.01)
    for t in (0.2, 0.5, 0.8):
        other = evaluate(run.last, val_dir, config=EvalConfig(
            **cfg, decision=str(t), outline="colour")).metrics
        assert other["classes"]["anomaly"]["iou"] <= chosen["iou"] + 0.01
    plain = evaluate(run.last, val_dir, config=EvalConfig(**cfg, outline="none")).metrics
    assert plain["outline"] == "none" and plain["decision"]["threshold"] == point["threshold"]
    with pytest.raises(ConfigError, match="outline_point: chooses a threshold"):
        train("E", train_dir, val_data=val_dir, out_dir=tmp_path / "x", device="cpu",
              overrides={**over, "operating_point": False}, progress=False)
