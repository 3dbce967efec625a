"""kernels/modalities.py: depth/disparity, SNE normals, elevation, HHA, compute_modality."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import kernels
from edge.data.synthetic import SceneConfig, render_scene
from tests.helpers import dt_reference as ref


@pytest.fixture(scope="module")
def noisy():
    return render_scene(SceneConfig(height=120, width=160, anomalies=(2, 6)), 11, right=False)


@pytest.fixture(scope="module")
def clean():
    cfg = SceneConfig(height=120, width=160, anomalies=(3, 6), disparity_noise=0.0,
                      invalid_fraction=0.0)
    return render_scene(cfg, 12, right=False)


def truth_dt(frame) -> kernels.DTResult:
    """A DTResult carrying the exact road model of a synthetic frame."""
    dt = kernels.transform_disparity(frame.disparity, device="cpu")
    return dataclasses.replace(dt, roll=frame.truth.roll, coeffs=frame.truth.coeffs)


def world_points(frame) -> np.ndarray:
    """(3, H, W) world coordinates of every pixel from depth and the camera pose."""
    h, w = frame.depth.shape
    intr = frame.intrinsics
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    z = frame.depth.astype(np.float64)
    cam = np.stack([(uu - intr.cx) / intr.fx * z, (vv - intr.cy) / intr.fy * z, z])
    pose = frame.truth.pose
    world = np.tensordot(pose.rotation(), cam, axes=1)
    return world + np.array([pose.x, pose.y, pose.height])[:, None, None]


def test_depth_disparity_round_trip_and_invalid_pixels():
    intr = kernels.Intrinsics(fx=500.0, fy=500.0, cx=10.0, cy=8.0, baseline=0.1)
    depth = np.array([[1.0, 2.5, 0.0, -1.0], [np.nan, np.inf, 50.0, 0.25]], np.float32)
    disp = kernels.depth_to_disparity(depth, intr)
    want = np.where(np.isfinite(depth) & (depth > 0), 50.0 / np.where(depth > 0, depth, 1), 0)
    np.testing.assert_allclose(disp, want, rtol=1e-6)
    assert disp.dtype == np.float32
    back = kernels.disparity_to_depth(disp, intr)
    ok = disp > 0
    np.testing.assert_allclose(back[ok], depth[ok], rtol=1e-6)
    assert np.all(back[~ok] == 0)
    with pytest.raises(TypeError, match="uint16"):
        kernels.depth_to_disparity(np.ones((2, 2), np.uint16), intr)
    with pytest.raises(TypeError, match="Intrinsics"):
        kernels.depth_to_disparity(depth, (500.0, 0.1))


def test_intrinsics_helpers():
    intr = kernels.Intrinsics(fx=100.0, fy=90.0, cx=49.5, cy=29.5, baseline=0.2)
    half = intr.scaled(0.5)
    assert (half.fx, half.fy, half.cx, half.cy) == (50.0, 45.0, 24.5, 14.5)
    crop = intr.cropped(10, 5)
    assert (crop.cx, crop.cy, crop.fx, crop.baseline) == (39.5, 24.5, 100.0, 0.2)
    assert intr.focal_baseline == pytest.approx(20.0)
    with pytest.raises(ValueError, match="baseline"):
        kernels.Intrinsics(100.0, 100.0, 0.0, 0.0, 0.0)


def test_normals_equal_reference(noisy):
    intr = noisy.intrinsics
    got = kernels.surface_normals(noisy.disparity, intr, device="cpu")
    want = ref.normals_ref(noisy.disparity, intr.fx, intr.fy, intr.cx, intr.cy)
    assert got.shape == (3,) + noisy.disparity.shape and got.dtype == np.float32
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_normals_of_a_clean_scene_match_the_geometry(clean):
    n = kernels.surface_normals(clean.disparity, clean.intrinsics, device="cpu")
    up = clean.truth.pose.rotation().T @ np.array([0.0, 0.0, 1.0])     # world up, camera frame
    road = clean.label == 1
    # interior road pixels (their 3x3 neighbourhood is road too) see exactly the ground plane
    interior = road.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            interior &= np.roll(np.roll(road, dy, 0), dx, 1)
    cos = np.tensordot(up, n.astype(np.float64), axes=1)[interior]
    assert cos.min() > 0.9999
    norms = np.linalg.norm(n, axis=0)
    np.testing.assert_allclose(norms[clean.disparity > 0], 1.0, atol=1e-5)


def test_fronto_parallel_wall_faces_the_camera():
    intr = kernels.Intrinsics(50.0, 50.0, 15.5, 10.5, 0.1)
    d = np.full((22, 32), 4.0, np.float32)
    n = kernels.surface_normals(d, intr, device="cpu")
    np.testing.assert_allclose(n[:, 5:-5, 5:-5], np.array([0, 0, -1.0])[:, None, None] *
                               np.ones((1, 12, 22)), atol=1e-6)


def test_elevation_is_the_height_above_the_ground(clean):
    dt = truth_dt(clean)
    e = kernels.elevation(clean.disparity, clean.intrinsics, dt)
    z_world = world_points(clean)[2]
    valid = clean.disparity > 0
    assert e.dtype == np.float32
    np.testing.assert_allclose(e[valid], z_world[valid], atol=2e-3)
    assert np.abs(e[clean.label == 1]).max() < 1e-3
    up, height = kernels.modalities.ground_plane(dt, clean.intrinsics)
    assert height == pytest.approx(clean.truth.pose.height, rel=1e-4)
    np.testing.assert_allclose(up, clean.truth.pose.rotation().T @ [0, 0, 1], atol=1e-5)


def test_elevation_and_hha_equal_reference(noisy):
    intr = noisy.intrinsics
    dt = kernels.transform_disparity(noisy.disparity, device="cpu")
    e = kernels.elevation(noisy.disparity, intr, dt)
    er = ref.elevation_ref(noisy.disparity, dt.plane, intr.fx, intr.fy, intr.cx, intr.cy,
                           intr.baseline)
    np.testing.assert_allclose(e, er, atol=1e-5)
    normals = ref.normals_ref(noisy.disparity, intr.fx, intr.fy, intr.cx, intr.cy)
    h = kernels.hha(noisy.disparity, intr, dt, device="cpu")
    hr = ref.hha_ref(noisy.disparity, normals, dt.plane, intr.fx, intr.fy, intr.cx, intr.cy,
                     intr.baseline)
    np.testing.assert_allclose(h, hr, atol=1e-4)


def test_hha_channels_of_a_clean_scene(clean):
    dt = truth_dt(clean)
    h = kernels.hha(clean.disparity, clean.intrinsics, dt, device="cpu")
    np.testing.assert_array_equal(h[0], clean.disparity)
    road = clean.label == 1
    assert np.median(h[2][road]) < 1e-3                    # the road normal is "up"
    assert np.abs(h[1][road]).max() < 1e-3
    assert h[2].max() <= math.pi + 1e-6 and h[2].min() >= 0


@pytest.mark.parametrize("name", sorted(kernels.MODALITY_CHANNELS))
def test_compute_modality_shapes_and_invalid_pixels(noisy, name):
    d = noisy.disparity.copy()
    d[::9, ::7] = np.nan
    result = kernels.compute_modality(name, d, noisy.intrinsics, device="cpu")
    c = kernels.MODALITY_CHANNELS[name]
    assert result.name == name
    assert result.data.shape == (c,) + d.shape and result.data.dtype == np.float32
    assert np.all(np.isfinite(result.data))
    invalid = ~(np.isfinite(d) & (d > 0))
    assert np.all(result.data[:, invalid] == 0)
    assert result.dt.status == "ok" and result.dt.tdisp.shape == d.shape
    mean, std = kernels.MODALITY_DEFAULT_NORM[name]
    assert len(mean) == len(std) == c and min(std) > 0


def test_compute_modality_uses_the_given_dt_and_roll(noisy):
    d = noisy.disparity
    dt = kernels.transform_disparity(d, roll=0.01, device="cpu")
    got = kernels.compute_modality("tdisp", d, noisy.intrinsics, dt=dt)
    assert got.dt is dt and np.array_equal(got.data[0], dt.tdisp)
    fixed = kernels.compute_modality("elevation", d, noisy.intrinsics, roll=0.01, device="cpu")
    assert fixed.dt.roll == 0.01
    np.testing.assert_allclose(fixed.data[0], kernels.elevation(d, noisy.intrinsics, dt),
                               atol=1e-6)


def test_compute_modality_errors(noisy):
    with pytest.raises(ValueError, match="unknown modality 'depth'"):
        kernels.compute_modality("depth", noisy.disparity, noisy.intrinsics)
    with pytest.raises(TypeError, match="Intrinsics"):
        kernels.compute_modality("tdisp", noisy.disparity, {"fx": 1.0})
    with pytest.raises(ValueError, match="shape"):
        dt = kernels.transform_disparity(noisy.disparity[:50], device="cpu")
        kernels.compute_modality("tdisp", noisy.disparity, noisy.intrinsics, dt=dt)


def test_all_invalid_frame_gives_zero_modalities():
    intr = kernels.Intrinsics(50.0, 50.0, 15.5, 10.5, 0.1)
    d = np.zeros((20, 30), np.float32)
    for name in kernels.MODALITY_CHANNELS:
        result = kernels.compute_modality(name, d, intr, device="cpu")
        assert result.dt.status.startswith("degraded")
        assert not result.data.any()


def test_coefficient_of_variation():
    rng = np.random.default_rng(1)
    feat = rng.normal(10.0, 2.0, (3, 20, 30))
    mask = rng.random((20, 30)) > 0.3
    per_channel = kernels.coefficient_of_variation(feat, mask)
    want = feat[:, mask].std(axis=1) / np.abs(feat[:, mask].mean(axis=1))
    np.testing.assert_allclose(per_channel, want)
    assert kernels.coefficient_of_variation(feat[0], mask) == pytest.approx(want[0])
    assert math.isnan(kernels.coefficient_of_variation(feat[0], np.zeros((20, 30), bool)))
    with pytest.raises(ValueError, match="mask"):
        kernels.coefficient_of_variation(feat, mask[:10])
    with pytest.raises(TypeError, match="bool"):
        kernels.coefficient_of_variation(feat, mask.astype(np.uint8))


def test_hha_angle_polynomial_is_within_2e8_of_acos(noisy):
    """The fused HHA kernel's acos (Abramowitz & Stegun 4.4.46) against numpy's arccos."""
    intr = noisy.intrinsics
    dt = kernels.transform_disparity(noisy.disparity, device="cpu")
    up, _ = kernels.modalities.ground_plane(dt, intr)
    h, w = 64, 1000
    c = np.linspace(-1.0, 1.0, h * w)
    # unit normals whose dot product with up sweeps [-1, 1]
    side = np.cross(up, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    n = (c[:, None] * up + np.sqrt(1.0 - c * c)[:, None] * side).T.reshape(3, h, w)
    n = n.astype(np.float32)
    disp = np.full((h, w), 5.0, np.float32)
    got = kernels.hha(disp, intr, dt, normals=n)[2].astype(np.float64)
    want = np.arccos(np.clip(np.tensordot(up, n.astype(np.float64), axes=1), -1.0, 1.0))
    assert np.abs(got - want).max() <= 2.4e-7        # float32 rounding of the angle
    with pytest.raises(ValueError, match="normals"):
        kernels.hha(disp, intr, dt, normals=n[:2])
