"""KITTI road protocol: the bird's-eye-view geometry and MaxF / 11-point AP."""

from __future__ import annotations

import math

import numpy as np
import pytest

from edge.data.readers import parse_kitti_calib
from edge.metrics import BirdsEyeView, KittiRoadMetrics
from tests.helpers.metrics_reference import devkit_scores, kitti_calib_text, threshold_counts

H, W = 375, 1242
P2 = np.array([[721.5377, 0.0, 609.5593, 44.85728],
               [0.0, 721.5377, 172.854, 0.2163791],
               [0.0, 0.0, 1.0, 0.002745884]])


def _road_transform(height: float, pitch: float) -> np.ndarray:
    """Camera -> road frame: camera ``height`` m above the road, pitched down by ``pitch``."""
    c, s = math.cos(pitch), math.sin(pitch)
    rot = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])   # camera axes in road axes
    return np.hstack([rot, np.array([[0.0], [-height], [0.0]])])


@pytest.fixture
def calib(tmp_path):
    r0 = np.array([[0.9999239, 0.00983776, -0.007445048],
                   [-0.009869795, 0.9999421, -0.004278459],
                   [0.007402527, 0.004351614, 0.9999631]])
    path = tmp_path / "um_000000.txt"
    path.write_text(kitti_calib_text(P2, _road_transform(1.65, 0.02), r0))
    return parse_kitti_calib(path.read_text(), str(path))


def _expected_pixel(calib, x: float, z: float) -> tuple[float, float]:
    tr = calib.Tr_cam_to_road
    rot, t = tr[:, :3], tr[:, 3]
    cam = rot.T @ (np.array([x, 0.0, z]) - t)        # invert the rigid transform by hand
    rect = calib.R0_rect @ cam
    uvw = P2 @ np.append(rect, 1.0)
    return uvw[0] / uvw[2], uvw[1] / uvw[2]


def test_grid_matches_the_benchmark():
    view = BirdsEyeView(P2, _road_transform(1.65, 0.0), (H, W))
    assert view.shape == (800, 400)
    assert view.x[0] == pytest.approx(-9.975) and view.x[-1] == pytest.approx(9.975)
    assert view.z[0] == pytest.approx(45.975) and view.z[-1] == pytest.approx(6.025)


def test_known_point_projects_and_lands_in_its_cell(calib):
    view = BirdsEyeView.from_calib(calib, (H, W))
    x, z = 2.025, 19.975                                   # a cell centre
    u_ref, v_ref = _expected_pixel(calib, x, z)
    u, v = view.project(x, z)
    assert (float(u), float(v)) == pytest.approx((u_ref, v_ref), abs=1e-9)
    # flat camera, no rectification: the pinhole formula itself
    flat = BirdsEyeView(P2, _road_transform(1.65, 0.0), (H, W))
    u0, v0 = flat.project(2.0, 20.0)
    assert float(u0) == pytest.approx((721.5377 * 2.0 + 609.5593 * 20.0 + 44.85728)
                                      / (20.0 + 0.002745884), abs=1e-9)
    assert float(v0) == pytest.approx((721.5377 * 1.65 + 172.854 * 20.0 + 0.2163791)
                                      / (20.0 + 0.002745884), abs=1e-9)
    image = np.zeros((H, W), np.uint8)
    image[int(round(v_ref)), int(round(u_ref))] = 7
    bev = view.transform(image)
    row, col = view.cell(x, z)
    assert (row, col) == (int((46 - z) / 0.05), int((x + 10) / 0.05))
    assert bev[row, col] == 7
    marked = np.argwhere(bev == 7)
    assert len(marked) < 20                                 # one pixel covers a few cells
    assert np.all(np.abs(view.z[marked[:, 0]] - z) < 0.5)
    assert np.all(np.abs(view.x[marked[:, 1]] - x) < 0.1)


def test_cells_outside_the_image_are_invalid():
    view = BirdsEyeView(P2, _road_transform(1.65, 0.0), (H, W))
    # at z = 6 m the image spans about +-5 m laterally: the grid's corners are outside
    assert not view.valid[-1, 0] and not view.valid[-1, -1]
    assert view.valid[0, 200]
    assert view.transform(np.full((H, W), 3, np.uint8), fill=255)[-1, 0] == 255


def test_perfect_prediction_scores_one(calib):
    label = np.zeros((H, W), np.uint8)
    label[250:, 300:900] = 1
    label[:120] = 255
    m = KittiRoadMetrics()
    m.update(label.astype(np.float32), label, calib)
    r = m.result()
    for view in ("perspective", "bev"):
        assert r[view]["maxf"] == pytest.approx(1.0)
        assert r[view]["ap"] == pytest.approx(1.0)


def test_scores_equal_the_devkit_loop(calib):
    rng = np.random.default_rng(0)
    label = np.zeros((H, W), np.uint8)
    label[220:, 250:1000] = 1
    label[:100] = 255
    prob = np.clip(0.55 * label + rng.random((H, W)) * 0.6, 0, 1).astype(np.float32)
    m = KittiRoadMetrics()
    m.update(prob, label, calib)
    got = m.result()
    levels = np.floor(prob.astype(np.float64) * 255 + 0.5).astype(int)
    tp, fp, n_pos = threshold_counts(levels, label == 1, label != 255, 256)
    maxf, ap = devkit_scores(tp, fp, n_pos)
    assert got["perspective"]["maxf"] == pytest.approx(maxf, abs=1e-8)
    assert got["perspective"]["ap"] == pytest.approx(ap, abs=1e-8)
    view = BirdsEyeView.from_calib(calib, (H, W))
    lb = view.transform(label, fill=255)
    tp, fp, n_pos = threshold_counts(view.transform(levels), lb == 1, lb != 255, 256)
    maxf_b, ap_b = devkit_scores(tp, fp, n_pos)
    assert got["bev"]["maxf"] == pytest.approx(maxf_b, abs=1e-8)
    assert got["bev"]["ap"] == pytest.approx(ap_b, abs=1e-8)
    assert 0.5 < maxf < 1.0


def test_bev_needs_the_road_transform():
    m = KittiRoadMetrics()
    with pytest.raises(ValueError, match="Tr_cam_to_road"):
        m.update(np.zeros((4, 4)), np.zeros((4, 4), np.uint8), None)
