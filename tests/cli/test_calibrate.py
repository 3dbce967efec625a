"""edge/cli/calibrate.py: the three subcommands end to end; user errors exit 2 in one line."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from calibration.road import demo_scene, rig_from_frame
from edge.cli.calibrate import main
from edge.data.synthetic import render_sequence, write_dataset
from edge.rig import load_rig, save_rig
from tests.helpers.chessboard import default_rig, session_pairs


def _one_line_error(capsys, prog: str) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"{prog}: error: ") and "\n" not in err, err
    return err


def test_stereo_writes_the_rig_and_its_report(tmp_path_factory, tmp_path, capsys):
    pairs = session_pairs(tmp_path_factory)
    out = tmp_path / "rig.yaml"
    code = main(["stereo", "--pairs", str(pairs), "--board", "9x6", "--square", "0.04",
                 "-o", str(out), "--no-progress", "--json"])
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    assert report["rig"] == str(out) and report["pairs_used"] == 12
    assert abs(report["baseline_m"] / default_rig().baseline - 1) < 0.005
    assert json.loads((tmp_path / "rig.stereo.json").read_text())["rms_stereo_px"] < 0.2
    assert load_rig(out).kind == "stereo"
    code = main(["stereo", "--pairs", str(pairs), "--board", "9x6", "--square", "0.04",
                 "-o", str(out), "--no-progress"])
    text = capsys.readouterr().out
    assert code == 0 and "RMS reprojection error" in text and "baseline 120." in text


def test_road_demo_then_update_in_place(tmp_path, capsys):
    out = tmp_path / "demo_rig.yaml"
    assert main(["road", "--demo", "--frames", "3", "--seed", "1", "-o", str(out),
                 "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "frames: 3 used, 0 rejected" in text and "roll " in text
    rig = load_rig(out)
    truth = next(render_sequence(demo_scene(), seed=1, n_frames=1, right=False)).truth
    assert abs(math.degrees(rig.roll - truth.roll)) < 0.15      # SGBM disparities
    assert rig.road.a1 == pytest.approx(truth.coeffs[1], rel=0.03)
    # the same rig updated in place from a dataset at its size: roll/road replaced, rest kept
    data = tmp_path / "seq"
    write_dataset(data, demo_scene(), count=3, seed=2, sequence=True)
    assert main(["road", "--source", str(data), "--rig", str(out), "-o", str(out),
                 "--no-progress", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    updated = load_rig(out)
    assert updated.roll == pytest.approx(report["roll_rad"]) != pytest.approx(rig.roll)
    assert np.array_equal(updated.rectification.P1, rig.rectification.P1)
    assert json.loads((tmp_path / "demo_rig.road.json").read_text())["frames_used"] == 3


def test_road_from_a_side_by_side_video(tmp_path, capsys):
    cfg = demo_scene(height=240, width=320)
    frames = list(render_sequence(cfg, seed=3, n_frames=3))
    video = tmp_path / "drive.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"FFV1"), 10, (640, 240))
    assert writer.isOpened()
    for f in frames:
        writer.write(cv2.cvtColor(np.hstack([f.rgb, f.right]), cv2.COLOR_RGB2BGR))
    writer.release()
    rig = save_rig(rig_from_frame(frames[0]), tmp_path / "rig.yaml")   # ideal, rectified
    assert main(["road", "--source", str(video), "--rig", str(rig), "-o", str(rig),
                 "--no-progress", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["source"] == f"video {video}" and report["frames_used"] == 3
    assert abs(report["roll_deg"] - math.degrees(frames[0].truth.roll)) < 0.15


def test_user_errors_exit_2_with_one_line(tmp_path, capsys):
    blank = tmp_path / "blank"
    for eye in ("left", "right"):
        (blank / eye).mkdir(parents=True)
        cv2.imwrite(str(blank / eye / "a.png"), np.full((120, 160), 128, np.uint8))
    empty = tmp_path / "empty"
    empty.mkdir()
    cases = [
        (["stereo", "--pairs", str(empty), "--board", "9x6", "--square", "0.04"],
         "no stereo pairs"),
        (["stereo", "--pairs", str(blank), "--board", "9x6", "--square", "0.04"],
         "no 9x6 chessboard found"),
        (["stereo", "--pairs", str(blank), "--board", "9by6", "--square", "0.04"], "COLSxROWS"),
        (["road", "--source", str(empty)], "matches no dataset layout"),
        (["road", "--source", str(tmp_path / "nothing")], "does not exist"),
        (["road"], "exactly one of"),
        (["road", "--demo", "--frames", "0"], "--frames 0"),
        (["road", "--demo", "--set", "delta=3"], "prefix the key"),
        (["road", "--demo", "--rig", str(tmp_path / "missing.yaml")], "does not exist"),
    ]
    for args, message in cases:
        out = tmp_path / "out.yaml"
        code = main([*args, "-o", str(out), "--no-progress"])
        err = _one_line_error(capsys, f"edge-calibrate {args[0]}")
        assert code == 2 and message in err, (args, err)
        assert not out.exists()


def test_int8_end_to_end(smoke_model, tmp_path, capsys):
    out = tmp_path / "smoke.int8.onnx"
    code = main(["int8", str(smoke_model.onnx), "--data", str(smoke_model.val_dir),
                 "--frames", "8", "--eval-frames", "6", "--no-fp16", "--latency-iters", "1",
                 "--method", "entropy", "--no-reduce-range",
                 "--exclude", "none", "--threads", "2", "-o", str(out), "--no-progress",
                 "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["form"] == "custom" and summary["exclusion"] == []
    assert [r["precision"] for r in summary["rows"]] == ["fp32", "int8"]
    assert out.is_file() and (tmp_path / "smoke.int8.calibration.cache").is_file()
    report = json.loads((tmp_path / "smoke.int8.report.json").read_text())
    assert report["frames"] == 6 and report["calibration_frames"] == 8
    assert (tmp_path / "smoke.int8.report.md").read_text().startswith("# INT8 report")
    options = json.loads((tmp_path / "smoke.int8.options.json").read_text())
    assert options["options"]["method"] == "entropy" and options["form"] == "custom"
    assert options["options"]["reduce_range"] is False        # --no-reduce-range
    # the resolved config names the inputs: the model and the calibration data set
    assert options["model"] == str(smoke_model.onnx)
    assert options["data"] == str(smoke_model.val_dir)


def test_int8_user_errors_exit_2(smoke_model, tmp_path, capsys):
    from onnx import TensorProto, helper, save

    graph = helper.make_graph([helper.make_node("Relu", ["x"], ["y"])], "g",
                              [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3])],
                              [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 3])])
    foreign = tmp_path / "foreign.onnx"
    save(helper.make_model(graph), str(foreign))
    empty = tmp_path / "empty"
    (empty / "rgb").mkdir(parents=True)
    (empty / "depth_u16").mkdir()
    model, data = str(smoke_model.onnx), str(smoke_model.val_dir)
    cases = [
        ([str(foreign), "--data", data], "inputs 'rgb' and 'second'"),
        ([model, "--data", str(empty)], "no frames"),
        ([model, "--data", str(tmp_path / "nowhere")], "does not exist"),
        ([model, "--data", data, "--exclude", "bogus_node"], "neither a keyword"),
        ([model, "--data", data, "--frames", "0"], "--frames 0"),
    ]
    for args, message in cases:
        out = tmp_path / "o.int8.onnx"
        code = main(["int8", *args, "-o", str(out), "--no-progress", "--no-fp16"])
        err = _one_line_error(capsys, "edge-calibrate int8")
        assert code == 2 and message in err, (args, err)
        assert not out.exists()
