"""Geometry-only mode: drivable area and anomalies from SGBM + DT against ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from edge._kernels import kernels
from edge.data.synthetic import SceneConfig, render_scene
from edge.pipeline import GeometryConfig, Pipeline, PipelineConfig, segment_geometry
from edge.rig import rig_from_dict


def _iou(confusion: np.ndarray, k: int) -> float:
    tp = confusion[k, k]
    return float(tp / (confusion[k].sum() + confusion[:, k].sum() - tp))


def test_drivable_iou_on_rendered_stereo_pairs_through_sgbm(record_property):
    """Acceptance: SGBM on rendered pairs (not the true disparity), IoU over the set >= 0.85."""
    pipe = Pipeline()
    cfg = SceneConfig(height=240, width=320)
    confusion = np.zeros((3, 3), np.int64)
    for seed in range(100, 108):          # held out: the defaults were chosen on seeds 0-11
        frame = render_scene(cfg, seed)
        result = pipe.process(frame.rgb, frame.right)
        assert result.mode == "geometry" and not result.degraded
        assert abs(result.roll - frame.truth.roll) < 0.01   # radians, fitted on SGBM
        gt = frame.label.ravel()
        confusion += np.bincount(gt.astype(np.int64) * 3 + result.classes.ravel(),
                                 minlength=9).reshape(3, 3)
    drivable, anomaly = _iou(confusion, 1), _iou(confusion, 2)
    record_property("drivable_iou", round(drivable, 4))
    record_property("anomaly_iou", round(anomaly, 4))
    print(f"geometry-only mode, 8 scenes 320x240, SGBM: drivable IoU {drivable:.3f}, "
          f"anomaly IoU {anomaly:.3f}")
    assert drivable >= 0.85
    assert anomaly > 0.1                  # reported; only a sanity bound


def _plane(h=120, w=160, roll=0.02, a0=-20.0, a1=0.5):
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    return (a0 + a1 * (v * np.cos(roll) - u * np.sin(roll))).astype(np.float32)


def test_obstacle_and_pothole_on_a_plane_are_anomalies():
    rng = np.random.default_rng(0)
    disp = _plane() + rng.normal(0, 0.1, (120, 160)).astype(np.float32)
    disp[disp < 0.5] = 0.0
    truth = np.zeros(disp.shape, bool)
    # a box standing on the road at rows 70-95 (its foot at row 95): constant disparity
    foot = float(_plane()[95, 80])
    disp[70:96, 70:90] = foot
    truth[70:96, 70:90] = True
    # a pothole 4 px farther than the road: about 3 cm deep here (h_c 0.24 m, d ~ 32 px,
    # the fallback camera fx = 120 px, B = 0.12 m), over min_height (2 cm)
    disp[100:110, 120:140] -= 4.0
    truth[100:110, 120:140] = True
    # a 1.5 cm dip (2 px) is under min_height: road, not an anomaly
    disp[100:110, 20:40] -= 2.0
    rgb = np.full((120, 160, 3), 128, np.uint8)
    rgb[70:96, 70:90] = (200, 40, 40)                 # a red box
    rgb[100:110, 120:140] = 60                        # the pothole's shadowed inside
    dt = kernels.transform_disparity(disp)
    assert dt.ok
    res = segment_geometry(rgb, disp, dt)
    anomaly = res.classes == 2
    hit = (anomaly & truth).sum() / truth.sum()
    assert hit > 0.7, hit                             # most of the box and the pothole
    assert (anomaly & ~truth).sum() < 0.2 * truth.sum()
    assert (res.classes[disp > 0][~truth[disp > 0]] == 1).mean() > 0.8
    # the box's foot rows barely depart: they are grown from the strong top, not missed
    assert anomaly[90:96, 72:88].mean() > 0.5
    assert not anomaly[100:110, 20:40].any()


def test_clean_plane_has_no_anomaly_and_a_degraded_dt_gives_background():
    disp = _plane()
    disp[disp < 0.5] = 0.0
    rgb = np.full((120, 160, 3), 90, np.uint8)
    res = segment_geometry(rgb, disp, kernels.transform_disparity(disp))
    assert (res.classes == 2).sum() == 0
    assert (res.classes[disp > 0] == 1).mean() > 0.95
    empty = np.zeros_like(disp)
    dt = kernels.transform_disparity(empty)
    assert not dt.ok
    res = segment_geometry(rgb, empty, dt)
    assert res.classes.max() == 0


def test_a_degraded_dt_falls_back_to_the_rig_road_model():
    """No usable fit (forced: min_pixels above the frame size) -> the rig's road model is used."""
    roll, a0, a1 = 0.05, -20.0, 0.5
    disp = _plane(roll=roll, a0=a0, a1=a1)
    disp[disp < 0.5] = 0.0
    disp[40:60, 60:80] = float(disp[60, 70])                 # a box standing on the road
    rgb = np.full(disp.shape + (3,), 100, np.uint8)
    config = PipelineConfig(dt={"min_pixels": 10**7})
    intr = kernels.Intrinsics(120.0, 120.0, 79.5, 59.5, 0.1)
    plain = Pipeline(config=config, precompile=False, intrinsics=intr)
    res = plain.process(rgb, disparity=disp)
    assert res.degraded and "valid disparities" in res.status
    assert res.classes.max() == 0                            # no road model: no claim
    rig = rig_from_dict({"image_size": [160, 120], "baseline": 0.1, "roll": roll,
                         "road": {"a0": a0, "a1": a1},
                         "depth": {"K": [[120, 0, 79.5], [0, 120, 59.5], [0, 0, 1]],
                                   "scale": 0.001}})
    res = Pipeline(rig=rig, config=config, precompile=False).process(rgb, disparity=disp)
    assert res.degraded and res.status.endswith("rig road model used")
    road = (disp > 0) & (res.tdisp > 0)
    road[40:60, 60:80] = False
    assert (res.classes[road] == 1).mean() > 0.9
    assert (res.classes[40:60, 60:80] == 2).mean() > 0.5
    assert res.roll == roll and res.road == (a0, a1)


def test_geometry_config_is_validated():
    from edge.errors import ConfigError

    with pytest.raises(ConfigError, match="weak_threshold"):
        GeometryConfig(anomaly_threshold=1.0, weak_threshold=2.0)
    with pytest.raises(ConfigError, match="anomaly_threshold"):
        GeometryConfig(anomaly_threshold=0.0)


def test_the_road_hull_from_row_extremes_is_the_hull_of_every_pixel():
    # reference: OpenCV's hull of all the mask's pixels, filled
    import cv2

    from edge.geometry.segment import _convex_hull

    rng = np.random.default_rng(3)
    for density in (0.002, 0.05, 0.6):
        for _ in range(40):
            h, w = (int(v) for v in rng.integers(1, 50, 2))
            mask = rng.random((h, w)) < density
            want = np.zeros((h, w), np.uint8)
            points = cv2.findNonZero(mask.view(np.uint8))
            if points is not None and len(points) >= 3:
                cv2.fillConvexPoly(want, cv2.convexHull(points), 1)
            np.testing.assert_array_equal(_convex_hull(mask), want.view(bool))
