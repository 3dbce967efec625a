"""The rig file reader/writer (edge/rig.py): round trips, validation, rebuilt rectification."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import yaml

from edge.errors import ConfigError, InputError
from edge.rig import Rig, load_rig, rig_from_dict, save_rig

SIZE = (320, 240)


def _stereo_calibration():
    """A plausible calibrated pair: distortion, a small relative rotation, 0.12 m baseline."""
    K1 = np.array([[250.0, 0, 161.0], [0, 252.0, 118.0], [0, 0, 1]])
    K2 = np.array([[248.0, 0, 158.0], [0, 249.0, 121.0], [0, 0, 1]])
    D1 = np.array([-0.12, 0.03, 0.001, -0.0005, 0.0])
    D2 = np.array([-0.10, 0.02, -0.001, 0.0004, 0.0])
    R, _ = cv2.Rodrigues(np.array([0.01, -0.02, 0.005]))
    T = np.array([-0.12, 0.002, 0.001])
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(K1, D1, K2, D2, SIZE, R, T.reshape(3, 1),
                                                alpha=0)
    return K1, D1, K2, D2, R, T, R1, R2, P1, P2, Q


def _stereo_dict() -> dict:
    K1, D1, K2, D2, R, T, R1, R2, P1, P2, Q = _stereo_calibration()
    return {"image_size": list(SIZE), "left": {"K": K1.tolist(), "D": D1.tolist()},
            "right": {"K": K2.tolist(), "D": D2.tolist()}, "R": R.tolist(), "T": T.tolist(),
            "rectification": {"R1": R1.tolist(), "R2": R2.tolist(), "P1": P1.tolist(),
                              "P2": P2.tolist(), "Q": Q.tolist()},
            "roll": 0.015, "road": {"a0": -30.5, "a1": 0.27}}


def _rgbd_dict() -> dict:
    return {"image_size": [640, 480],
            "depth": {"K": [[615.0, 0, 320.5], [0, 615.5, 240.5], [0, 0, 1]], "scale": 0.001},
            "baseline": 0.055}


def test_stereo_round_trip_keeps_every_value_and_unknown_keys(tmp_path):
    data = {**_stereo_dict(), "calibration": {"rms_px": 0.21, "tool": "edge-calibrate"}}
    rig = rig_from_dict(data, source="t")
    assert rig.kind == "stereo"
    assert rig.baseline == pytest.approx(np.linalg.norm(data["T"]))
    path = save_rig(rig, tmp_path / "rig.yaml")
    back = load_rig(path)
    for key in ("R", "T"):
        np.testing.assert_array_equal(getattr(back, key), np.asarray(data[key]))
    for key in ("R1", "R2", "P1", "P2", "Q"):
        np.testing.assert_array_equal(getattr(back.rectification, key),
                                      np.asarray(data["rectification"][key]))
    np.testing.assert_array_equal(back.left.D, np.asarray(data["left"]["D"]))
    assert back.roll == 0.015 and back.road.a0 == -30.5 and back.road.a1 == 0.27
    assert back.extra == {"calibration": {"rms_px": 0.21, "tool": "edge-calibrate"}}
    assert yaml.safe_load(path.read_text())["image_size"] == list(SIZE)
    intr = back.intrinsics()
    P1 = np.asarray(data["rectification"]["P1"])
    assert (intr.fx, intr.fy, intr.cx, intr.cy) == (P1[0, 0], P1[1, 1], P1[0, 2], P1[1, 2])
    assert intr.baseline == pytest.approx(0.12, rel=0.01)


def test_rgbd_round_trip(tmp_path):
    rig = rig_from_dict(_rgbd_dict())
    assert rig.kind == "rgbd"
    back = load_rig(save_rig(rig, tmp_path / "rgbd.yaml"))
    assert back.depth.scale == 0.001 and back.baseline == 0.055
    intr = back.intrinsics()
    assert (intr.fx, intr.cy, intr.baseline) == (615.0, 240.5, 0.055)
    with pytest.raises(ConfigError, match="RGB-D rig has no stereo rectification"):
        back.rectify_maps()


def test_rebuilt_maps_rectify_a_projected_point_onto_equal_rows():
    """A 3-D point seen by both raw (distorted) cameras lands on one row after rectifying.

    The rebuilt maps must send the rectified pixel P_i R_i X back to the raw
    pixel where the distorted camera i sees X (left: X; right: R X + T).
    """
    K1, D1, K2, D2, R, T, R1, R2, P1, P2, Q = _stereo_calibration()
    maps = rig_from_dict(_stereo_dict()).rectify_maps()
    points = np.array([[0.3, 0.2, 2.0], [-0.5, 0.4, 3.0], [0.1, -0.3, 1.5], [0.6, 0.5, 4.0]])
    for X in points:
        rect = []
        for (map1, map2), P, K, D, Xc in (
                (maps.left, P1, K1, D1, X), (maps.right, P2, K2, D2, R @ X + T)):
            # rectified pixel: P projects points given in the rectified left camera frame
            x = P @ np.append(R1 @ X, 1.0)
            u, v = x[0] / x[2], x[1] / x[2]
            raw, _ = cv2.projectPoints(Xc[None], np.zeros(3), np.zeros(3), K, D)
            fx, _ = cv2.convertMaps(map1, map2, cv2.CV_32FC2)
            ui, vi = int(round(u)), int(round(v))
            looked_up = fx[vi, ui]
            # the map is sampled at the rounded pixel: allow the local Jacobian (~1 px/px)
            np.testing.assert_allclose(looked_up, raw[0, 0], atol=1.0)
            rect.append((u, v))
        assert rect[0][1] == pytest.approx(rect[1][1], abs=1e-6)   # same row
        assert rect[0][0] > rect[1][0]                             # positive disparity


@pytest.mark.parametrize("drop", ["image_size", "left", "right.D", "R", "T",
                                  "rectification", "rectification.P2", "road.a1"])
def test_missing_stereo_keys_are_one_line_config_errors(drop, tmp_path):
    data = _stereo_dict()
    head, _, tail = drop.partition(".")
    if tail:
        del data[head][tail]
    else:
        del data[head]
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load_rig(path)
    assert f"missing key {drop!r}" in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("drop", ["depth.scale", "depth.K", "baseline"])
def test_missing_rgbd_keys(drop):
    data = _rgbd_dict()
    head, _, tail = drop.partition(".")
    if tail:
        del data[head][tail]
    else:
        del data[head]
    with pytest.raises(ConfigError, match=f"missing key {drop!r}"):
        rig_from_dict(data)


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(T=[-120.0, 0.0, 0.0]), "divide millimetres by 1000"),
    (lambda d: d.update(roll=3.0), "roll is in radians"),
    (lambda d: d["left"].update(K=[[1, 0], [0, 1]]), r"left.K must be 3x3"),
    (lambda d: d["left"].update(D=[0.1, 0.2, 0.3]), "OpenCV takes 4, 5"),
    (lambda d: d["rectification"].update(Q=[[float("nan")] * 4] * 4), "non-finite"),
    (lambda d: d.update(image_size=[320]), r"image_size must be \[width, height\]"),
    (lambda d: d.update(baseline=0.5), "disagrees with"),
])
def test_bad_values_name_the_key(change, message):
    data = _stereo_dict()
    change(data)
    with pytest.raises(ConfigError, match=message):
        rig_from_dict(data)


def test_file_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_rig(tmp_path / "none.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("image_size: [320, 240\nleft: {")
    with pytest.raises(ConfigError, match="not valid YAML at line"):
        load_rig(bad)
    cv = tmp_path / "cv.yaml"
    cv.write_text("%YAML:1.0\n---\nK1: !!opencv-matrix\n  rows: 3\n")
    with pytest.raises(ConfigError, match="OpenCV FileStorage"):
        load_rig(cv)
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="YAML mapping"):
        load_rig(tmp_path / "list.yaml")


def test_constructed_rigs_are_checked():
    with pytest.raises(ConfigError, match="missing left, right, rectification"):
        Rig(image_size=SIZE, left=None, right=None, R=np.eye(3), T=np.zeros(3))
    rig = rig_from_dict(_stereo_dict())
    with pytest.raises(InputError, match="calibrated at 320x240"):
        rig.check_image_size(640, 480, "camera 0")
    assert math.isclose(rig.baseline, float(np.linalg.norm(rig.T)))
