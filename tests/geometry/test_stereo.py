"""edge/geometry/stereo.py: the stereo matcher against shifted textures and the synthetic
scenes' exact disparity; input checks."""

from __future__ import annotations

import numpy as np
import pytest

from edge.data.synthetic import SceneConfig, render_scene
from edge.errors import ConfigError, InputError
from edge.geometry.stereo import StereoConfig, StereoMatcher, match_stereo


def test_shifted_random_texture_gives_its_shift():
    rng = np.random.default_rng(0)
    base = (rng.random((60, 200)) * 255).astype(np.uint8)
    base = np.repeat(np.repeat(base, 2, axis=0), 2, axis=1)[:80, :240]
    left = np.repeat(base[..., None], 3, axis=2)
    right = np.roll(left, -12, axis=1)
    d = match_stereo(left, right, max_disparity=32)
    assert d.dtype == np.float32 and d.shape == (80, 240)
    inner = d[10:-10, 60:-20]
    assert np.median(inner[inner > 0]) == pytest.approx(12.0, abs=0.1)


def test_bad_inputs():
    img = np.zeros((20, 30, 3), np.uint8)
    with pytest.raises(InputError, match="differ in size"):
        match_stereo(img, img[:10])
    with pytest.raises(InputError, match="uint8"):
        match_stereo(img.astype(np.float32), img)
    with pytest.raises(ConfigError, match="block_size"):
        match_stereo(img, img, block_size=4)


def test_narrow_images_do_not_trip_opencv():
    rng = np.random.default_rng(1)
    left = (rng.random((40, 90, 3)) * 255).astype(np.uint8)
    d = match_stereo(left, np.roll(left, -5, axis=1), max_disparity=128)
    assert d.shape == (40, 90)


@pytest.fixture(scope="module")
def scene():
    return render_scene(SceneConfig(height=120, width=160, disparity_noise=0.0,
                                    invalid_fraction=0.0), seed=3)


def _errors(disp, truth):
    both = (disp > 0) & (truth > 0)
    return np.abs(disp[both] - truth[both]), both


def test_sgbm_matches_the_true_disparity(scene):
    m = StereoMatcher()
    disp = m.compute(scene.rgb, scene.right)
    assert disp.shape == scene.rgb.shape[:2] and disp.dtype == np.float32
    err, both = _errors(disp, scene.disparity)
    assert both.mean() > 0.85
    assert np.median(err) < 0.5 and (err > 2).mean() < 0.02
    assert m.params["num_disparities"] == 32          # 160 / 8 -> 20 -> next multiple of 16
    assert m.params["p1"] == 8 * 25 and m.params["p2"] == 32 * 25


def test_left_padding_recovers_the_left_band(scene):
    band = np.s_[:, :32]
    plain = StereoMatcher(StereoConfig(pad_left=False)).compute(scene.rgb, scene.right)
    padded = StereoMatcher().compute(scene.rgb, scene.right)
    assert (plain[band] > 0).mean() == 0.0            # OpenCV leaves the band empty
    assert (padded[band] > 0).mean() > 0.6
    err, _ = _errors(padded[band], scene.disparity[band])
    assert np.median(err) < 1.0


def test_block_matching_is_sparser_but_right(scene):
    disp = StereoMatcher(StereoConfig(method="bm")).compute(scene.rgb, scene.right)
    err, both = _errors(disp, scene.disparity)
    assert both.mean() > 0.3 and np.median(err) < 1.0


def test_bad_settings_and_inputs():
    with pytest.raises(ConfigError, match="multiple of 16; use 48"):
        StereoConfig(num_disparities=40)
    with pytest.raises(ConfigError, match="odd"):
        StereoConfig(block_size=4)
    with pytest.raises(ConfigError, match="not one of"):
        StereoConfig(method="census")
    m = StereoMatcher()
    a = np.zeros((20, 30, 3), np.uint8)
    with pytest.raises(InputError, match="differ in size"):
        m.compute(a, np.zeros((20, 32, 3), np.uint8))
    with pytest.raises(InputError, match="uint8"):
        m.compute(a.astype(np.float32), a)


@pytest.fixture(scope="module")
def wide_scene():
    return render_scene(SceneConfig(height=240, width=320, disparity_noise=0.0,
                                    invalid_fraction=0.0), seed=3)


def test_half_resolution_matching_is_in_input_pixels_within_bounds(wide_scene):
    # measured at seed 3: full / half coverage 0.988 / 0.984, median |error| 0.11 / 0.35 px,
    # > 1 px 1.0 / 2.0 %, > 3 px 0.17 / 0.22 %, median d / truth 0.987 / 1.002
    truth = wide_scene.disparity
    full = StereoMatcher().compute(wide_scene.rgb, wide_scene.right)
    m = StereoMatcher(StereoConfig(downscale=2))
    half = m.compute(wide_scene.rgb, wide_scene.right)
    assert half.shape == truth.shape and half.dtype == np.float32
    assert m.params["num_disparities"] == 32          # at the matched 160 px: 20 -> 32
    for disp, bad1 in ((full, 0.02), (half, 0.05)):
        err, both = _errors(disp, truth)
        assert both.mean() > 0.95
        assert np.median(err) < 0.5 and (err > 1).mean() < bad1 and (err > 3).mean() < 0.01
        # the same units as the truth and as full resolution: pixels of the input image
        assert np.median(disp[both] / truth[both]) == pytest.approx(1.0, abs=0.03)
    assert (half > 0).sum() > 0.95 * (full > 0).sum()
    assert half.min() == 0.0 and half.max() <= full.max() + 2.0


def test_matching_every_other_row_keeps_full_horizontal_resolution(wide_scene):
    truth = wide_scene.disparity
    m = StereoMatcher(StereoConfig(row_downscale=2))
    rows = m.compute(wide_scene.rgb, wide_scene.right)
    assert rows.shape == truth.shape and rows.dtype == np.float32
    assert m.params["num_disparities"] == StereoMatcher().config.resolved(
        truth.shape[1])["num_disparities"]              # the width, and so the range, kept
    err, both = _errors(rows, truth)
    assert both.mean() > 0.95
    assert np.median(err) < 0.5 and (err > 1).mean() < 0.03 and (err > 3).mean() < 0.01
    # the columns at full resolution: closer to the truth than matching at half of both
    half_err, _ = _errors(StereoMatcher(StereoConfig(downscale=2)).compute(
        wide_scene.rgb, wide_scene.right), truth)
    assert np.median(err) < 0.8 * np.median(half_err)


def test_upsampling_never_blends_a_no_match_into_a_match():
    from edge.geometry.stereo import _upsample

    low = np.array([[10.0, 10.0, 0.0, 20.0], [10.0, 10.0, 20.0, 20.0]], np.float32)
    up = _upsample(low, 8, 4)
    assert up.shape == (4, 8)
    # every output is a low-res value or a blend of matches only: none in (0, 10)
    assert not ((up > 0) & (up < 10.0)).any()
    assert (up == 0).any() and np.allclose(up[:, :2], 10.0)
    np.testing.assert_allclose(_upsample(np.full((3, 5), 7.5, np.float32), 10, 6), 7.5)


def test_each_sgbm_mode_reaches_opencv_and_matches(scene):
    from edge.geometry.stereo import SGBM_MODES

    out = {}
    for mode in SGBM_MODES:
        disp = StereoMatcher(StereoConfig(sgbm_mode=mode)).compute(scene.rgb, scene.right)
        err, both = _errors(disp, scene.disparity)
        assert both.mean() > 0.85 and np.median(err) < 0.5 and (err > 2).mean() < 0.02, mode
        out[mode] = disp
    assert not np.array_equal(out["3way"], out["sgbm"])     # the mode is really passed on
    assert not np.array_equal(out["3way"], out["hh4"])


def test_bad_mode_and_downscale():
    with pytest.raises(ConfigError, match="sgbm_mode='fast' is not one of 3way"):
        StereoConfig(sgbm_mode="fast")
    for bad in (0, 5):
        with pytest.raises(ConfigError, match=f"downscale={bad} must be 1"):
            StereoConfig(downscale=bad)
        with pytest.raises(ConfigError, match=f"row_downscale={bad} must be 1"):
            StereoConfig(row_downscale=bad)
