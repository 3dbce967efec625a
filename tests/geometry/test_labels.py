"""Geometry labels: 255 = ignore on holes, beyond the range and near thresholds; the weak
labels where they abstain."""

from __future__ import annotations

import numpy as np
import pytest

from edge._kernels import kernels
from edge.errors import ConfigError
from edge.geometry.labels import IGNORE, LabelConfig, geometry_labels, weak_labels
from edge.geometry.segment import GeometryConfig, segment_geometry

H, W = 120, 160
INTR = kernels.Intrinsics(120.0, 120.0, 79.5, 59.5, 0.12)


def _frame():
    v = np.mgrid[0:H, 0:W][0].astype(np.float32)
    disp = np.where(-20.0 + 0.5 * v > 0.5, -20.0 + 0.5 * v, 0).astype(np.float32)
    disp[80:92, 60:80] += 6.0                 # an obstacle
    disp[100:104, 20:30] = 0.0                # a hole in the road
    disp[60:64, 100:110] += 0.6               # 2.4 sigma: inside the ground window's margin
    rgb = np.full((H, W, 3), 100, np.uint8)
    rgb[80:92, 60:80] = (200, 40, 40)         # the obstacle is red (rule 6 cuts it by colour)
    return rgb, disp


def test_labels_ignore_holes_far_range_and_near_thresholds():
    rgb, disp = _frame()
    cfg = GeometryConfig()
    res = segment_geometry(rgb, disp, kernels.transform_disparity(disp), cfg, intrinsics=INTR)
    label, conf = geometry_labels(res, cfg, LabelConfig(border=0))
    assert label.dtype == np.uint8 and set(np.unique(label)) <= {0, 1, 2, IGNORE}
    assert (label[100:104, 20:30] == IGNORE).all()             # hole
    assert (label[disp == 0] == IGNORE).all()
    assert (label[61:63, 102:108] == IGNORE).all()             # near the ground threshold
    assert (label[82:90, 62:78] == 2).all()                    # the obstacle keeps its class
    assert (label[110:118, 40:120] == 1).all()                 # the near road
    # confidence: 0 where ignored, high on the flat near road and the obstacle's top
    assert (conf[label == IGNORE] == 0).all()
    assert conf[110:118, 40:120].min() > 200 and conf[82:86, 62:78].min() > 200
    # beyond a set range: rows farther than 1 m (d < f B / 1 = 14.4 px) are ignored
    far, _ = geometry_labels(res, cfg, LabelConfig(border=0, max_range=1.0))
    assert (far[(disp > 0) & (disp < 14.0)] == IGNORE).all()
    assert (far[110:118, 40:120] == 1).all()
    # the drivable boundary band
    banded, _ = geometry_labels(res, cfg, LabelConfig(border=2))
    assert (banded == IGNORE).sum() > (label == IGNORE).sum()


def test_beyond_the_sure_range_only_the_road_region_is_ignored():
    rgb, disp = _frame()
    disp[10:36, :] = 4.0                      # a far backdrop facing the camera, off the road
    cfg = GeometryConfig(stereo_sigma=1.0)    # sigma_h = h_c / d m: sure where d >= ~7 px
    res = segment_geometry(rgb, disp, kernels.transform_disparity(disp), cfg, intrinsics=INTR)
    label, _ = geometry_labels(res, cfg, LabelConfig(border=0))
    beyond = (disp > 0) & ~res.sure
    assert (beyond & res.region).sum() > 200 and (beyond & ~res.region).sum() > 2000
    assert (label[beyond & res.region & (res.classes != 2)] == IGNORE).all()  # far road: unsure
    assert (label[10:36, :] == 0).all()       # far background off the road stays background
    assert (label[110:118, 40:120] == 1).all()


def test_weak_labels_give_the_geometry_class_where_the_labels_abstain():
    rgb, disp = _frame()
    cfg = GeometryConfig()
    res = segment_geometry(rgb, disp, kernels.transform_disparity(disp), cfg, intrinsics=INTR)
    label, _ = geometry_labels(res, cfg, LabelConfig(border=2))
    weak = weak_labels(res, label, band=4)
    assert weak.dtype == np.uint8 and weak.shape == label.shape
    has = weak != IGNORE
    assert not (has & (label != IGNORE)).any()                 # only where the labels abstain
    np.testing.assert_array_equal(weak[has], res.classes[has])  # the geometry's own class
    assert (weak[disp == 0] == IGNORE).all()                    # nothing measured: no class
    assert (weak[61:63, 102:108] == 1).all()                    # near the threshold: drivable
    anomaly = np.argwhere(res.classes == 2)
    near = np.zeros_like(has)                                   # the band around the obstacle
    near[anomaly[:, 0].min() - 4:anomaly[:, 0].max() + 5,
         anomaly[:, 1].min() - 4:anomaly[:, 1].max() + 5] = True
    assert not (has & near).any()
    assert (has & ~near & (label == IGNORE) & (disp > 0)).sum() > 100   # the boundary band
    assert (weak_labels(res, label, band=0)[near & (label == IGNORE) & (disp > 0)]
            != IGNORE).any()


def test_no_road_model_is_all_ignore_and_config_is_checked():
    rgb = np.zeros((H, W, 3), np.uint8)
    empty = np.zeros((H, W), np.float32)
    res = segment_geometry(rgb, empty, kernels.transform_disparity(empty))
    label, conf = geometry_labels(res, GeometryConfig())
    assert (label == IGNORE).all() and not conf.any()
    assert (weak_labels(res, label, band=4) == IGNORE).all()
    with pytest.raises(ConfigError, match="max_range"):
        LabelConfig(max_range=0.0)
