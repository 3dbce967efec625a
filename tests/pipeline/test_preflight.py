"""Start-up checks (edge/pipeline/preflight.py) and what a run says about its input:
a corrupt first frame, no readable frame, per-frame fault counters, a damaged video."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from edge.cli.run import main
from tests.helpers.media import count_video_frames, write_sbs_video


@pytest.fixture
def dataset(tmp_path):
    from edge.data.synthetic import SceneConfig, write_dataset

    root = tmp_path / "ds"
    write_dataset(root, SceneConfig(height=48, width=64), count=6)
    return root


def _corrupt(root, *indices):
    for i in indices:
        png = root / "rgb" / f"synth_{i:06d}.png"
        png.write_bytes(png.read_bytes()[:40])              # a truncated PNG


def _run(root, out, *extra):
    return main(["--images", str(root), "--out", str(out), "--no-progress", "--json",
                 "--disparity", "stereo", *extra])


def test_a_corrupt_first_frame_is_skipped_like_any_other(dataset, tmp_path, capsys):
    _corrupt(dataset, 0, 3)
    rc = _run(dataset, tmp_path / "out")
    res = capsys.readouterr()
    assert rc == 0, res.err
    summary = json.loads(res.out)
    assert summary["frames_processed"] == 4 and summary["corrupt_frames"] == 2
    lines = [json.loads(x) for x in (tmp_path / "out/stats.jsonl").read_text().splitlines()]
    # counters as each frame saw them: frame 0 was corrupt, frame 3 comes later
    assert [(r["name"], r["corrupt_frames"]) for r in lines] == [
        ("synth_000001", 1), ("synth_000002", 1), ("synth_000004", 2), ("synth_000005", 2)]


def test_no_readable_frame_is_exit_2_and_leaves_nothing(dataset, tmp_path, capsys):
    _corrupt(dataset, *range(6))
    assert _run(dataset, tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert "no frame reads" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_later_faults_do_not_show_in_earlier_stats_lines(dataset, tmp_path, capsys):
    _corrupt(dataset, 4)
    assert _run(dataset, tmp_path / "out") == 0
    lines = [json.loads(x) for x in (tmp_path / "out/stats.jsonl").read_text().splitlines()]
    assert [r["corrupt_frames"] for r in lines] == [0, 0, 0, 0, 1]


def test_a_damaged_video_ends_with_a_warning_and_no_raw_decoder_lines(tmp_path):
    video = tmp_path / "walk.mp4"
    write_sbs_video(video, 12, height=48, width=64)
    data = bytearray(video.read_bytes())
    start, end = data.find(b"mdat") + 4, data.find(b"moov") - 4
    middle = start + (end - start) // 2
    data[middle:end] = bytes(end - middle)                 # the second half of the frames
    video.write_bytes(bytes(data))
    env = {k: v for k, v in os.environ.items() if k != "OPENCV_FFMPEG_LOGLEVEL"}
    # a process of its own: FFmpeg reads its log level once, at its first video
    proc = subprocess.run([sys.executable, "-m", "edge.cli.run", "--video", str(video),
                           "--out", str(tmp_path / "out"), "--no-progress", "--json"],
                          capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads(proc.stdout)
    n = summary["frames_processed"]
    assert 0 < n < 12 and summary["stopped_by"] == "end"
    assert summary["warnings"] == [f"video {video} ended after {n} of its 12 frames "
                                   f"(a truncated or damaged file?)"]
    assert "ended after" in proc.stderr and "[mpeg4 @" not in proc.stderr   # no raw lines
    assert count_video_frames(tmp_path / "out/overlay.mp4") == n


@pytest.mark.parametrize("args, message", [
    (["--demo", "--size", "100000x100000"], "a side over 8192 px"),
    (["--video", "{tmp}"], "is a folder; pass a side-by-side stereo video"),
    (["--demo", "--model", "{tmp}"], "is a folder; pass the .onnx file"),
])
def test_sizes_and_folders_given_as_files_are_one_line_errors(args, message, tmp_path, capsys):
    rc = main([a.format(tmp=tmp_path) for a in args] + ["--frames", "1", "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and "Traceback" not in err


def test_the_first_frame_is_computed_once_and_its_result_is_the_runs_first():
    from edge.pipeline import DemoSource, Pipeline, RunOptions, run

    class Counting(Pipeline):
        def __init__(self):
            super().__init__()
            self.stages = {"geometry": [], "inference": 0}

        def geometry_stage(self, frame):
            self.stages["geometry"].append(frame.name)
            return super().geometry_stage(frame)

        def inference_stage(self, prepared, **kw):
            self.stages["inference"] += 1
            return super().inference_stage(prepared, **kw)

    pipe, results = Counting(), []
    summary = run(DemoSource(height=48, width=64, frames=3), pipe, RunOptions(progress=False),
                  on_result=lambda result, frame: results.append((frame.name, result)))
    names = [f"seq_0000_{i:06d}" for i in range(3)]
    assert pipe.stages == {"geometry": names, "inference": 3}      # the start-up run included
    assert [n for n, _ in results] == [r.name for _, r in results] == names
    assert summary.frames_processed == 3
    with DemoSource(height=48, width=64, frames=1) as demo:         # the first result as computed
        first = Pipeline().process_frame(demo.read())
    np.testing.assert_array_equal(results[0][1].classes, first.classes)
    assert results[0][1].timings_ms["geometry"] > 0                 # its own stage timings
