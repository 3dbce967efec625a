"""Rule 6: the anomaly's outline from the colour image, and colour as the second cue."""

from __future__ import annotations

import numpy as np
import pytest

from edge._kernels import kernels
from edge.geometry.segment import GeometryConfig, segment_geometry
from tests.helpers.flat_road import INTR, H, W, flat_road


def _road_rgb(seed: int = 0) -> np.ndarray:
    """A grey road with pixel noise (std 6 grey levels)."""
    rng = np.random.default_rng(seed)
    return np.clip(rng.normal(120, 6, (H, W, 3)), 0, 255).astype(np.uint8)


def _segment(rgb: np.ndarray, disp: np.ndarray, **cfg):
    return segment_geometry(rgb, disp, kernels.transform_disparity(flat_road()),
                            GeometryConfig(**cfg), intrinsics=INTR)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


def test_the_outline_follows_the_colour_edge_not_the_fattened_depth():
    truth = np.zeros((H, W), bool)
    truth[70:90, 60:80] = True
    rgb = _road_rgb()
    rgb[truth] = (190, 50, 40)                         # a red box
    disp = flat_road()
    # its disparity spread 6 px left of its colour silhouette and 2 px wider (depth bleed
    # and a registration offset), at the height of its top
    disp[70:90, 52:76] = disp[89, 60] + 6.0
    raw = _segment(rgb, disp, colour_refine=False).classes == 2
    refined = _segment(rgb, disp).classes == 2
    assert _iou(raw, truth) < 0.65
    assert _iou(refined, truth) > 0.9
    again = _segment(rgb, disp).classes == 2
    assert np.array_equal(refined, again)              # seeded: one answer per frame


def test_a_blob_colour_does_not_confirm_is_kept_only_when_geometrically_sure():
    rgb = _road_rgb(1)
    noise = {"stereo_sigma": 1.0}                      # sigma_d 1 px: z = the rise in pixels
    for rise, sure in ((4.0, False), (8.0, True)):
        disp = flat_road()
        disp[76:92, 50:90] += rise
        raw = _segment(rgb, disp, colour_refine=False, **noise)
        z = raw.geometry.residual[76:92, 50:90] / raw.geometry.sigma_d[76:92, 50:90]
        assert np.median(z) == pytest.approx(rise, abs=0.01)
        assert (raw.classes[76:92, 50:90] == 2).all()          # rules 1-4 find both
        found = _segment(rgb, disp, **noise).classes[76:92, 50:90] == 2
        # a median of 4 sigmas: within reach of correlated noise; 8 >= sure_sigmas (5)
        assert found.all() if sure else not found.any(), (rise, found.mean())
    # the shallow blob with a colour of its own stands out: kept
    disp = flat_road()
    disp[76:92, 50:90] += 4.0
    rgb[76:92, 50:90] = (40, 60, 170)
    assert (_segment(rgb, disp, **noise).classes[78:90, 52:88] == 2).all()
