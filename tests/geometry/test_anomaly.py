"""The anomaly rules: physical size, the road's border, signed hysteresis, persistence."""

from __future__ import annotations

import numpy as np
import pytest

from edge._kernels import kernels
from edge.geometry.anomaly import Persistence
from edge.geometry.segment import GeometryConfig, segment_geometry
from tests.helpers.flat_road import INTR, H, W, flat_road


def _run(disp: np.ndarray, **cfg) -> np.ndarray:
    """Rules 1-4 on a flat grey image (rule 6, the colour outline, has its own tests)."""
    cfg.setdefault("colour_refine", False)
    rgb = np.full((H, W, 3), 110, np.uint8)
    res = segment_geometry(rgb, disp, kernels.transform_disparity(flat_road()),
                           GeometryConfig(**cfg), intrinsics=INTR)
    return res.classes == 2


def test_min_area_is_physical_cm2_from_depth():
    disp = flat_road()
    disp[96:100, 78:82] += 6.0       # 4 x 4 px at d ~ 34 px: Z ~ 0.42 m, ~1.9 cm^2
    disp[80:92, 40:60] += 6.0        # 12 x 20 px at d ~ 29 px: Z ~ 0.5 m, ~40 cm^2
    area = [(m * (INTR.focal_baseline / disp[r, c] / INTR.fx) ** 2 * 1e4)
            for m, r, c in ((16, 97, 80), (240, 86, 50))]
    assert area[0] < 5.0 < area[1] < 100.0
    found = _run(disp, min_area=5.0)
    assert not found[96:100, 78:82].any() and found[80:92, 40:60].all()
    found = _run(disp, min_area=100.0)                   # larger than both
    assert not found.any()


def test_same_side_hysteresis_and_min_height():
    disp = flat_road()
    disp[80:90, 60:80] += 6.0        # an obstacle top
    disp[90:94, 60:80] -= 1.0        # below the road right under it (a mirror, a shadow)
    found = _run(disp, min_area=0.5)
    assert found[80:90, 60:80].all()
    assert not found[90:94, 60:80].any()         # sinking pixels do not join a rising seed
    low = flat_road()
    low[80:90, 60:80] += 0.6         # 1.6 px... under 3 sigma and under min_height
    assert not _run(low, min_area=0.5).any()


def test_persistence_needs_k_of_n_frames():
    p = Persistence(2, 3, radius=2)
    blob = np.zeros((20, 20), bool)
    blob[5:9, 5:9] = True
    other = np.zeros((20, 20), bool)
    other[14:17, 14:17] = True
    assert not p.update(blob).any()              # first sighting
    out = p.update(blob | other)
    assert out[5:9, 5:9].all() and not out[14:17, 14:17].any()
    moved = np.roll(blob, 1, axis=1)             # the robot moved: within the radius
    assert p.update(moved)[5:9, 6:10].all()
    assert Persistence(1, 1).update(other).sum() == other.sum()
    with pytest.raises(ValueError):
        Persistence(3, 2)


def test_the_pipeline_applies_persistence_on_sequences():
    from edge.pipeline import Pipeline, PipelineConfig

    disp = flat_road()
    disp[80:92, 40:60] += 6.0
    rgb = np.full((H, W, 3), 110, np.uint8)
    rgb[80:92, 40:60] = (200, 40, 40)          # a red box (rule 6 cuts it out by colour)
    config = PipelineConfig(geometry=GeometryConfig(persist_k=2, persist_n=3))
    pipe = Pipeline(config=config, precompile=False, intrinsics=INTR)
    first = pipe.process(rgb, disparity=disp)
    assert not (first.classes == 2).any() and (first.classes[80:92, 40:60] == 0).all()
    second = pipe.process(rgb, disparity=disp)
    assert (second.classes[80:92, 40:60] == 2).all()
    single = Pipeline(precompile=False, intrinsics=INTR).process(rgb, disparity=disp)
    assert (single.classes[80:92, 40:60] == 2).all()


def test_a_tall_obstacle_beyond_the_sure_range_seeds_an_anomaly():
    """Rule 1 limits what is called free road, not what is called an obstacle (far_seeds)."""
    disp = flat_road()
    disp[42:48, 60:80] += 3.5        # 3.5 sigmas of a 1 px matcher, ~15 cm at Z ~ 2.6 m
    rgb = np.full((H, W, 3), 110, np.uint8)
    dt = kernels.transform_disparity(flat_road())
    found = {}
    for far in (True, False):
        cfg = GeometryConfig(stereo_sigma=1.0, colour_refine=False, far_seeds=far)
        res = segment_geometry(rgb, disp, dt, cfg, intrinsics=INTR)
        assert not res.sure[42:48, 60:80].any()          # 3 sigma_h > 10 cm there
        found[far] = res.classes[42:48, 60:80] == 2
    assert found[True].all() and not found[False].any()
