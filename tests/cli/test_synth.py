"""edge/cli/synth.py: edge-synth writes a readable dataset; user errors exit 2."""

from __future__ import annotations

import json

import numpy as np

from edge.cli.synth import main
from edge.data.readers import open_dataset


def test_writes_a_dataset_every_reader_can_open(tmp_path, capsys):
    out = tmp_path / "synth"
    code = main([str(out), "--count", "2", "--seed", "3", "--height", "48", "--width", "64",
                 "--set", "max_roll=0.02", "--set", "anomalies=[1, 2]", "--no-progress",
                 "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["frames"] == 2 and summary["height"] == 48
    for sub in ("rgb", "right", "depth_u16", "label"):
        assert sorted(p.name for p in (out / sub).iterdir()) == [
            "synth_000003.png", "synth_000004.png"]
    truth = json.loads((out / "truth.json").read_text())
    assert truth["generator"]["max_roll"] == 0.02 and truth["sequence"] is False
    ds = open_dataset(out)
    assert ds.layout == "synthetic" and len(ds) == 2
    assert all(abs(f.truth.roll) <= 0.02 for f in ds)
    assert ds[0].rgb.shape == (48, 64, 3)


def test_sequence_mode(tmp_path, capsys):
    out = tmp_path / "seq"
    assert main([str(out), "--count", "3", "--sequence", "--height", "32", "--width", "48",
                 "--no-progress"]) == 0
    assert "wrote 3 sequence frames (48x32)" in capsys.readouterr().out
    frames = open_dataset(out)
    stamps = [f.timestamp for f in frames]
    assert stamps == [0.0, 0.1, 0.2]
    assert np.diff([f.truth.pose.y for f in frames]).min() > 0


def test_user_errors_exit_2_with_one_line(tmp_path, capsys):
    for args in (["--count", "0"], ["--set", "colour=red"], ["--set", "height=abc"],
                 ["--set", "invalid_fraction=2"], ["--set", "novalue"]):
        assert main([str(tmp_path / "x"), "--no-progress", *args]) == 2, args
        err = capsys.readouterr().err.strip()
        assert err.startswith("edge-synth: error: ") and "\n" not in err
    assert not (tmp_path / "x" / "truth.json").exists()
