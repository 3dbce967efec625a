"""edge-train: a tiny run through the CLI, and one-line errors with exit 2."""

from __future__ import annotations

import json

import pytest
import torch
import yaml

from edge.cli.train import main
from edge.models import build_model, read_checkpoint
from tests.helpers.training_data import TINY_TRAIN_MODEL, write_tiny_dataset

TINY_SETS = [arg for k, v in TINY_TRAIN_MODEL.items() for arg in ("--set", f"{k}={v}")]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return write_tiny_dataset(tmp_path_factory.mktemp("cli_train") / "d", 4, 31)


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("edge-train: error: ")
    return err[0]


def test_tiny_run_with_a_held_out_fraction(data, tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["--setup", "E", "--data", str(data), "--out", str(out), "--epochs", "1",
                 "--batch-size", "3", "--device", "cpu", *TINY_SETS,
                 "--set", "val_fraction=0.25", "--set", f"cache_dir={tmp_path / 'c'}",
                 "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["epochs"] == 1 and summary["world_size"] == 1
    assert summary["val"]["miou"] is not None
    ckpt = read_checkpoint(out / "best.pt")
    assert ckpt["config"]["depth"] == 18 and ckpt["train_config"]["val_fraction"] == 0.25
    assert {"optimizer", "scheduler"} <= set(ckpt)
    # resuming with a different second modality cannot load the weights
    assert main(["--resume", str(out / "best.pt"), "--data", str(data), "--set",
                 "second_modality=normal", "--set", "second_channels=3"]) == 2
    assert "cannot resume" in _error_line(capsys)


def test_several_data_folders_train_as_one_set(data, tmp_path, capsys):
    second = write_tiny_dataset(tmp_path / "drive2", 4, 32)
    out = tmp_path / "run"
    code = main(["--setup", "E", "--data", str(data), "--data", str(second), "--out",
                 str(out), "--epochs", "1", "--batch-size", "3", "--device", "cpu",
                 *TINY_SETS, "--set", "val_fraction=0.1", "--set",
                 f"cache_dir={tmp_path / 'c'}", "--json"])
    assert code == 0
    assert json.loads(capsys.readouterr().out)["val"]["miou"] is not None
    resolved = yaml.safe_load((out / "config.yaml").read_text())["data"]
    assert resolved["val_frames"] == 2                    # one held out of each (of 8: 1)
    assert resolved["train"] == [str(data), str(second)]
    assert resolved["folder_frames"] == [3, 3] and resolved["train_frames"] == 6
    assert len(resolved["cache"]) == 2 and resolved["layout"] == "synthetic"
    records = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert records[0]["steps"] == 2                       # 6 frames / batch 3
    # several validation folders: every frame of each validates
    held = write_tiny_dataset(tmp_path / "drive3", 2, 33)
    assert main(["--setup", "E", "--data", str(second), "--val-data", str(data),
                 "--val-data", str(held), "--out", str(tmp_path / "run2"), "--epochs", "1",
                 "--batch-size", "4", "--device", "cpu", *TINY_SETS, "--set",
                 f"cache_dir={tmp_path / 'c'}", "--json"]) == 0
    capsys.readouterr()
    resolved = yaml.safe_load((tmp_path / "run2" / "config.yaml").read_text())["data"]
    assert resolved["val"] == [str(data), str(held)] and resolved["val_frames"] == 6
    # a folder named twice, and name lists with several folders
    assert main(["--setup", "E", "--data", str(data), "--data", str(data) + "/", "--out",
                 str(tmp_path / "r")]) == 2
    assert "twice" in _error_line(capsys)
    lst = tmp_path / "val.txt"
    lst.write_text("000000\n")
    assert main(["--setup", "E", "--data", str(data), "--data", str(second), "--out",
                 str(tmp_path / "r"), *TINY_SETS, "--set", f"val_list={lst}"]) == 2
    assert "several --data or --val-data folders" in _error_line(capsys)


def test_missing_data_dir(tmp_path, capsys):
    assert main(["--setup", "E", "--data", str(tmp_path / "nope"), "--out",
                 str(tmp_path / "r")]) == 2
    assert "does not exist" in _error_line(capsys)


def test_unknown_set_key(data, tmp_path, capsys):
    assert main(["--setup", "E", "--data", str(data), "--out", str(tmp_path / "r"),
                 "--set", "learning_rate=0.1"]) == 2
    assert "unknown --set key 'learning_rate'" in _error_line(capsys)


def test_modality_and_channels_disagree(data, tmp_path, capsys):
    assert main(["--setup", "E", "--data", str(data), "--out", str(tmp_path / "r"),
                 "--set", "second_modality=normal", "--set", "second_channels=1"]) == 2
    assert "second_channels" in _error_line(capsys)


def test_init_checkpoint_of_another_modality(data, tmp_path, capsys):
    path = tmp_path / "normal.pth"
    torch.save(build_model("A", depth=18, second_modality="normal",
                           second_channels=3).state_dict(), path)
    assert main(["--setup", "E", "--data", str(data), "--out", str(tmp_path / "r"),
                 *TINY_SETS, "--init-checkpoint", str(path)]) == 2
    assert "channel(s)" in _error_line(capsys)


def test_conflicting_and_unavailable_options(data, tmp_path, capsys):
    assert main(["--data", str(data), "--out", str(tmp_path / "r"), "--resume",
                 str(tmp_path / "last.pt"), "--init-checkpoint", str(tmp_path / "x.pth")]) == 2
    assert "--resume" in _error_line(capsys)
    assert main(["--data", str(data), "--out", str(tmp_path / "r")]) == 2
    assert "name a setup" in _error_line(capsys)
    if not torch.cuda.is_available():
        assert main(["--setup", "E", "--data", str(data), "--out", str(tmp_path / "r"),
                     "--device", "cuda"]) == 2
        assert "CUDA is not available" in _error_line(capsys)
