"""calibration/stereo.py against chessboard pairs ray-traced through a known rig."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from calibration.stereo import (
    BoardSpec,
    StereoOptions,
    StereoPair,
    calibrate_stereo,
    detect_board,
    find_pairs,
    save_stereo,
)
from edge.errors import ConfigError, InputError
from edge.rig import load_rig
from tests.helpers.chessboard import BOARD, angle_deg, default_rig, session_pairs, write_pairs


@pytest.fixture(scope="module")
def pairs_dir(tmp_path_factory):
    return session_pairs(tmp_path_factory)


@pytest.fixture(scope="module")
def board():
    cols, rows, square = BOARD
    return BoardSpec(cols, rows, square)


@pytest.fixture(scope="module")
def result(pairs_dir, board):
    return calibrate_stereo(pairs_dir, board)


def test_recovers_the_known_rig(result):
    truth = default_rig()
    rig = result.rig
    assert rig.image_size == truth.size
    assert abs(result.baseline / truth.baseline - 1) < 0.005
    for K, K0 in ((rig.left.K, truth.K1), (rig.right.K, truth.K2)):
        assert abs(K[0, 0] / K0[0, 0] - 1) < 0.01
        assert abs(K[1, 1] / K0[1, 1] - 1) < 0.01
        assert np.allclose(K[:2, 2], K0[:2, 2], atol=3.0)
    assert angle_deg(rig.R, truth.R) < 0.1
    # direction of T (the baseline's axis) within 1 degree
    cos = float(rig.T @ truth.T) / (np.linalg.norm(rig.T) * np.linalg.norm(truth.T))
    assert cos > np.cos(np.radians(1.0))
    assert np.allclose(rig.left.D[:2], truth.D1[:2], atol=0.01)
    assert rig.left.D[4] == 0.0                          # k3 fixed by default
    assert max(result.rms_left, result.rms_right, result.rms_stereo) < 0.2
    assert result.epipolar_rms < 0.2
    assert len(result.pairs) == 12 and not result.rejected


def test_rectification_aligns_rows_of_the_true_geometry(result):
    """A 3-D point seen through the true rig lands on one row of both rectified images."""
    truth = default_rig()
    rig = result.rig
    rng = np.random.default_rng(5)
    pts = rng.uniform([-0.5, -0.3, 1.0], [0.5, 0.3, 4.0], (50, 3))
    left = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), truth.K1, truth.D1)[0]
    right = cv2.projectPoints(pts, cv2.Rodrigues(truth.R)[0], truth.T, truth.K2, truth.D2)[0]
    r = rig.rectification
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-9)
    a = cv2.undistortPoints(left, rig.left.K, rig.left.D, R=r.R1, P=r.P1, criteria=crit)
    b = cv2.undistortPoints(right, rig.right.K, rig.right.D, R=r.R2, P=r.P2, criteria=crit)
    assert np.max(np.abs(a[:, 0, 1] - b[:, 0, 1])) < 0.3
    # rectified disparity = f B / Z
    z = pts[:, 2]
    expected = r.P1[0, 0] * truth.baseline / z
    assert np.allclose(a[:, 0, 0] - b[:, 0, 0], expected, rtol=0.01, atol=0.3)


def test_rig_file_round_trip_and_report(result, tmp_path):
    rig_path, report_path = save_stereo(result, tmp_path / "rig.yaml")
    assert report_path == tmp_path / "rig.stereo.json"
    rig = load_rig(rig_path)
    assert np.array_equal(rig.left.K, result.rig.left.K)
    assert np.array_equal(rig.T, result.rig.T) and rig.roll is None and rig.road is None
    maps = rig.rectify_maps()
    assert maps.size == (640, 480)
    report = json.loads(report_path.read_text())
    assert report["board"] == {"cols": 9, "rows": 6, "square": 0.04}
    assert report["options"]["detector"] == "classic"
    assert report["pairs_used"] == 12 and len(report["per_pair"]) == 12
    assert report["baseline_m"] == pytest.approx(result.baseline)
    assert not list(tmp_path.glob(".*tmp*"))              # atomic writes left no temporaries


def test_joint_refinement(pairs_dir, board):
    joint = calibrate_stereo(pairs_dir, board, StereoOptions(joint=True, k3=True))
    truth = default_rig()
    assert abs(joint.baseline / truth.baseline - 1) < 0.005
    assert abs(joint.rig.left.K[0, 0] / truth.K1[0, 0] - 1) < 0.01
    assert joint.options.joint and joint.rms_stereo < 0.2


def test_sb_detector_finds_the_same_corners(pairs_dir, board):
    grey = cv2.imread(str(pairs_dir / "left" / "pair_003.png"), cv2.IMREAD_GRAYSCALE)
    classic = detect_board(grey, board, "classic")
    sb = detect_board(grey, board, "sb")
    assert classic is not None and sb is not None and sb.shape == classic.shape
    if float((sb[-1, 0] - sb[0, 0]) @ (classic[-1, 0] - classic[0, 0])) < 0:
        sb = sb[::-1]
    assert np.max(np.linalg.norm(sb - classic, axis=-1)) < 0.5


def test_pairs_by_suffix_and_unmatched_files(tmp_path):
    rig = default_rig(320, 240)
    write_pairs(tmp_path, rig, 2, seed=3, square=0.02, layout="suffix")
    cv2.imwrite(str(tmp_path / "lonely_left.png"), np.zeros((240, 320), np.uint8))
    (tmp_path / "notes.txt").write_text("not an image")
    pairs = find_pairs(tmp_path)
    assert [p.name for p in pairs] == ["pair_000", "pair_001"]
    assert pairs[0].left.name == "pair_000_left.png"
    assert pairs[0].right.name == "pair_000_right.png"


def test_corner_order_of_a_turned_board_is_made_to_agree(pairs_dir, board):
    """The right image turned by 180 degrees lists its corners from the other end;
    the pair still calibrates (the right list is reversed to match the left one)."""
    grey = cv2.imread(str(pairs_dir / "left" / "pair_000.png"), cv2.IMREAD_GRAYSCALE)
    corners = detect_board(grey, board)
    turned = detect_board(np.ascontiguousarray(grey[::-1, ::-1]), board)
    assert corners is not None and turned is not None
    h, w = grey.shape
    back = np.array([w - 1, h - 1], np.float32) - turned
    order = np.argmin(np.linalg.norm(back[:, 0, None] - corners[None, :, 0], axis=-1), axis=1)
    assert sorted(order) == list(range(len(order)))       # the same corners ...
    from calibration.stereo import _agree

    fixed = _agree(corners, back)
    assert np.allclose(fixed, corners, atol=0.3)          # ... in the left view's order


def test_rejects_pairs_without_the_board_and_counts_them(pairs_dir, board, tmp_path):
    pairs = find_pairs(pairs_dir)[:5]
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((480, 640), 128, np.uint8))
    pairs.append(StereoPair("blank", pairs[0].left, blank))
    result = calibrate_stereo(pairs, board)
    assert result.pairs == [p.name for p in pairs[:5]]
    assert result.rejected == [{"name": "blank",
                                "reason": "no 9x6 chessboard in the right image"}]
    assert result.views_left == 6 and result.views_right == 5


def test_user_errors(tmp_path, pairs_dir, board):
    with pytest.raises(InputError, match="no stereo pairs"):
        find_pairs(tmp_path)
    with pytest.raises(InputError, match="not a folder"):
        find_pairs(tmp_path / "missing")
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((480, 640), 128, np.uint8))
    with pytest.raises(InputError, match="no 9x6 chessboard found in both images of any of"):
        calibrate_stereo([StereoPair("blank", blank, blank)], board)
    with pytest.raises(InputError, match="only 2 of 2 pairs"):
        calibrate_stereo(find_pairs(pairs_dir)[:2], board)
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((240, 320), np.uint8))
    first = find_pairs(pairs_dir)[0]
    with pytest.raises(InputError, match="must share one size"):
        calibrate_stereo([StereoPair("x", first.left, small)], board)
    with pytest.raises(ConfigError, match="COLSxROWS"):
        BoardSpec.parse("nine by six", 0.04)
    with pytest.raises(ConfigError, match="metres"):
        BoardSpec.parse("9x6", 25.0)
    with pytest.raises(ConfigError, match="alpha"):
        StereoOptions(alpha=2.0)
