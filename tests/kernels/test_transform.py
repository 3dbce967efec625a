"""kernels/transform/ (options, cpu, road_line, solver, driver): the disparity
transformation against the numpy reference, synthetic ground truth and the two real
GMRP frames."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import kernels
from edge.data.readers import open_dataset
from edge.data.synthetic import SceneConfig, render_scene
from tests.helpers import dt_reference as ref
from tests.helpers.shared_data import gmrp_dir

GMRP_DIR = str(gmrp_dir())


@pytest.fixture(scope="module")
def scenes() -> list:
    cfg = SceneConfig(height=240, width=320, anomalies=(2, 8))
    return [render_scene(cfg, seed, right=False) for seed in range(4)]


@pytest.fixture(scope="module")
def gmrp() -> list:
    return list(open_dataset(GMRP_DIR))


# ----------------------------------------------------------------------------- parity


def test_v_disparity_equals_reference(scenes):
    opts = kernels.DTOptions(bin_width=0.5, max_disparity=40.0)
    for frame in scenes:
        for stride in (1, 2, 3):
            got = kernels.v_disparity(frame.disparity, opts, stride=stride)
            want = ref.vdisparity_ref(frame.disparity, opts, stride)
            assert got.dtype == np.int32 and got.shape == (frame.disparity.shape[0], 80)
            np.testing.assert_array_equal(got, want)
    full = kernels.v_disparity(scenes[0].disparity)
    d = scenes[0].disparity
    assert full.sum() == np.count_nonzero((d > 0) & (d < 256))


@pytest.mark.parametrize("fixed_roll", [False, True])
def test_numba_equals_numpy_reference(scenes, fixed_roll):
    for frame in scenes:
        roll = frame.truth.roll if fixed_roll else None
        got = kernels.transform_disparity(frame.disparity, roll=roll, device="cpu")
        want = ref.transform_ref(frame.disparity, roll=roll)
        assert got.status == want.status == "ok"
        assert abs(got.roll - want.roll) <= 1e-6
        assert np.abs(got.tdisp - want.tdisp).max() <= 1e-3
        np.testing.assert_allclose(got.coeffs, want.coeffs, rtol=1e-6, atol=1e-6)
        assert got.iterations == want.iterations
        # a pixel exactly on the window edge may flip between implementations
        assert np.count_nonzero(got.road_mask != want.road_mask) <= 1e-4 * got.road_mask.size
        assert got.inliers == pytest.approx(want.inliers, abs=5)
        assert got.residual_std == pytest.approx(want.residual_std, rel=1e-6)
        assert got.line == pytest.approx(want.line)


def test_parity_on_real_gmrp_frames(gmrp):
    for frame in gmrp:
        got = kernels.transform_disparity(frame.disparity, device="cpu")
        want = ref.transform_ref(frame.disparity)
        assert abs(got.roll - want.roll) <= 1e-6
        assert np.abs(got.tdisp - want.tdisp).max() <= 1e-3


def test_closed_form_minimises_the_energy():
    """The closed-form theta is the argmin of E(theta) (paper Eq. 2) found by brute force."""
    rng = np.random.default_rng(3)
    h, w = 60, 90
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    for theta_true in (-0.08, 0.0, 0.03, 0.3):
        d = 40 + 0.4 * (vv * math.cos(theta_true) - uu * math.sin(theta_true))
        d += rng.normal(0, 0.3, d.shape)
        d = d.astype(np.float32)
        assert d.min() > 0
        theta, coeffs = ref.fit_road_model(d, np.ones(d.shape, bool))
        got = kernels.transform_disparity(d, device="cpu", refine_iterations=0, fit_stride=1,
                                          line_tolerance=1e3, max_inlier_tolerance=1e3)
        grid = np.linspace(theta_true - 0.02, theta_true + 0.02, 4001)
        energies = []
        for t in grid:
            design = np.stack([np.ones(d.size), (vv * math.cos(t) - uu * math.sin(t)).ravel()], 1)
            _, res, _, _ = np.linalg.lstsq(design, d.ravel().astype(np.float64), rcond=None)
            energies.append(res[0])
        brute = grid[int(np.argmin(energies))]
        assert abs(theta - brute) < 2e-5
        assert abs(got.roll - theta) < 1e-6
        assert got.coeffs == pytest.approx(coeffs, rel=1e-6, abs=1e-6)


# ----------------------------------------------------------------------------- accuracy


def test_accuracy_on_fifty_synthetic_scenes():
    """|theta| <= 5 deg, 0.5 px noise, 20 % invalid, anomalies up to 20 % of the frame."""
    cfg = SceneConfig(height=320, width=480, max_roll=math.radians(5.0), disparity_noise=0.5,
                      invalid_fraction=0.2, anomalies=(6, 20), max_anomaly_fraction=0.2)
    errors, ratios, covers = [], [], []
    for seed in range(50):
        frame = render_scene(cfg, seed, right=False)
        dt = kernels.transform_disparity(frame.disparity, device="cpu")
        assert dt.status == "ok"
        errors.append(abs(math.degrees(dt.roll - frame.truth.roll)))
        road = (frame.label == 1) & (frame.disparity > 0)
        ratios.append(float(dt.tdisp[road].std()) / cfg.disparity_noise)
        covers.append(float((frame.label == 2).mean()))
        assert abs(frame.truth.roll) <= math.radians(5.0)
        assert np.mean(frame.disparity == 0) == pytest.approx(0.2, abs=0.01)
    assert max(covers) <= 0.2 and max(covers) > 0.15       # the cap is actually exercised
    assert np.median(errors) <= 0.05
    assert max(errors) <= 0.2
    assert max(ratios) <= 1.5


def test_rolled_wide_frames():
    """At 1242 columns a 5 deg roll smears the road over ~30 px of v-disparity: the
    coarse roll from the vertical strips must recover it (and the numpy reference agrees)."""
    cfg = SceneConfig(height=375, width=1242, anomalies=(6, 20))
    for seed in (1, 5, 8, 10):          # rolls of 2.8, -2.9, -4.9, 4.6 deg
        frame = render_scene(cfg, seed, right=False)
        assert abs(math.degrees(frame.truth.roll)) > 2.5
        dt = kernels.transform_disparity(frame.disparity, device="cpu")
        assert dt.status == "ok"
        assert abs(math.degrees(dt.roll - frame.truth.roll)) <= 0.1
        assert abs(dt.roll - ref.transform_ref(frame.disparity).roll) <= 1e-6
        no_strips = kernels.transform_disparity(frame.disparity, device="cpu", roll_strips=1)
        assert abs(math.degrees(no_strips.roll - frame.truth.roll)) > 0.2   # what it fixes


def test_real_gmrp_frames_against_their_labels(gmrp):
    """BRIEF §5: the coarse road must come first; fitting all pixels gives a wild roll."""
    for frame in gmrp:
        drivable = frame.label == 1
        theta_label, coeffs_label = ref.fit_road_model(frame.disparity, drivable)
        dt = kernels.transform_disparity(frame.disparity, device="cpu")
        assert dt.status == "ok"
        assert abs(math.degrees(dt.roll - theta_label)) <= 0.5
        assert abs(math.degrees(dt.roll)) < 1.0
        iou = (dt.road_mask & drivable).sum() / (dt.road_mask | drivable).sum()
        assert iou >= 0.6
        ours = ref.road_residual_std(frame.disparity, drivable, dt.roll, dt.coeffs)
        label = ref.road_residual_std(frame.disparity, drivable, theta_label, coeffs_label)
        assert ours <= 1.3 * label
        theta_all, _ = ref.fit_road_model(frame.disparity, np.ones(drivable.shape, bool))
        assert abs(math.degrees(theta_all)) > 3.0


def test_fixed_roll_recovers_the_road_model(scenes):
    for frame in scenes:
        dt = kernels.transform_disparity(frame.disparity, roll=frame.truth.roll, device="cpu")
        assert dt.status == "ok" and dt.roll == frame.truth.roll
        a0, a1 = frame.truth.coeffs
        assert dt.coeffs[1] == pytest.approx(a1, rel=0.03)
        # the model on the road pixels (not the extrapolated intercept) within half the noise
        h, w = frame.disparity.shape
        vv, uu = np.mgrid[0:h, 0:w]
        road = frame.label == 1
        slant = vv * math.cos(dt.roll) - uu * math.sin(dt.roll)
        model = dt.coeffs[0] + dt.coeffs[1] * slant
        assert np.abs(model - (a0 + a1 * slant))[road].max() < 0.25


def test_fixed_roll_at_the_fitted_roll_reproduces_the_free_fit(scenes):
    frame = scenes[0]
    free = kernels.transform_disparity(frame.disparity, device="cpu")
    fixed = kernels.transform_disparity(frame.disparity, roll=free.roll, device="cpu")
    # the two refinements start differently and stop at the same model within 0.01 px
    assert fixed.coeffs == pytest.approx(free.coeffs, rel=1e-3)
    assert np.abs(fixed.tdisp - free.tdisp).max() < 1e-2


# ----------------------------------------------------------------------------- the transform


def test_invalid_pixels_stay_zero_and_valid_pixels_never_read_invalid(scenes):
    frame = scenes[0]
    d = frame.disparity.copy()
    d[::11, ::13] = np.nan
    d[5::17, ::7] = np.inf
    d[3::19, 2::5] = -4.0
    d[200:, :40] = 0.5            # far below the road model: would go negative
    dt = kernels.transform_disparity(d, device="cpu", delta=5.0)
    invalid = ~(np.isfinite(d) & (d > 0))
    assert dt.tdisp.dtype == np.float32 and dt.tdisp.shape == d.shape
    assert np.all(dt.tdisp[invalid] == 0)
    assert np.all(dt.tdisp[~invalid] >= dt_epsilon(dt))
    assert not dt.road_mask[invalid].any()


def dt_epsilon(dt: kernels.DTResult) -> float:
    return kernels.DTOptions().epsilon if dt is not None else 0.0


def test_delta_is_pinned_and_shifts_the_output(scenes):
    d = scenes[1].disparity
    base = kernels.transform_disparity(d, device="cpu")
    assert base.delta == 30.0
    shifted = kernels.transform_disparity(d, device="cpu", delta=40.0)
    both = base.tdisp > 1.0
    np.testing.assert_allclose(shifted.tdisp[both] - base.tdisp[both], 10.0, atol=1e-4)
    road = base.road_mask
    assert abs(float(np.median(base.tdisp[road])) - 30.0) < 0.1


def test_options_are_a_frozen_hashable_cache_key():
    a = kernels.DTOptions()
    b = kernels.DTOptions(delta=30)
    assert a == b and hash(a) == hash(b) and isinstance(b.delta, float)
    assert {a: 1}[b] == 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.delta = 1.0
    assert a.replace(refine_iterations=2).refine_iterations == 2
    with pytest.raises(ValueError, match="bin_width"):
        kernels.DTOptions(bin_width=0)
    with pytest.raises(TypeError, match="n_slopes"):
        kernels.DTOptions(n_slopes=2.5)
    with pytest.raises(ValueError, match="max_slope"):
        kernels.DTOptions(min_slope=1.0, max_slope=0.5)


def test_overrides_match_an_options_object(scenes):
    d = scenes[2].disparity
    a = kernels.transform_disparity(d, device="cpu", refine_iterations=2)
    b = kernels.transform_disparity(d, device="cpu",
                                    options=kernels.DTOptions(refine_iterations=2))
    assert a.roll == b.roll and np.array_equal(a.tdisp, b.tdisp)
    assert a.iterations <= 2


# ----------------------------------------------------------------------------- degenerate input


@pytest.mark.parametrize("case", ["zeros", "constant", "nan", "inf", "negative", "one_pixel",
                                  "one_row", "noise"])
def test_degenerate_inputs_degrade_without_raising(case):
    rng = np.random.default_rng(0)
    shapes = {"one_pixel": (1, 1), "one_row": (1, 200)}
    d = np.full(shapes.get(case, (60, 80)), 7.5, np.float32)
    if case == "zeros":
        d[:] = 0
    elif case == "nan":
        d[:] = np.nan
    elif case == "inf":
        d[:] = np.inf
    elif case == "negative":
        d[:] = -3.0
    elif case == "noise":
        d = rng.uniform(1, 50, (60, 80)).astype(np.float32)
    dt = kernels.transform_disparity(d, device="cpu")
    assert dt.status.startswith("degraded: "), dt.status
    assert dt.tdisp.shape == d.shape and dt.tdisp.dtype == np.float32
    assert np.all(np.isfinite(dt.tdisp))
    valid = np.isfinite(d) & (d > 0)
    assert np.all(dt.tdisp[~valid] == 0)
    assert np.all(dt.tdisp[valid] >= kernels.DTOptions().epsilon)
    assert math.isfinite(dt.roll)


def test_constant_disparity_reads_as_delta():
    d = np.full((60, 80), 12.0, np.float32)
    dt = kernels.transform_disparity(d, device="cpu")
    assert dt.status.startswith("degraded")
    np.testing.assert_allclose(dt.tdisp, 30.0, atol=1e-4)


@pytest.mark.parametrize("bad, error, words", [
    (np.zeros((4, 4), np.uint16), TypeError, "uint16"),
    (np.zeros((4, 4), np.int32), TypeError, "int32"),
    (np.zeros((4, 4, 1), np.float32), ValueError, "(4, 4, 1)"),
    (np.zeros((0, 4), np.float32), ValueError, "(0, 4)"),
    ([[1.0, 2.0]], TypeError, "list"),
])
def test_bad_inputs_raise_errors_naming_the_problem(bad, error, words):
    with pytest.raises(error, match=words.replace("(", r"\(").replace(")", r"\)")):
        kernels.transform_disparity(bad, device="cpu")


def test_bad_arguments_raise():
    d = np.ones((8, 8), np.float32)
    with pytest.raises(ValueError, match="device"):
        kernels.transform_disparity(d, device="tpu")
    with pytest.raises(ValueError, match="roll"):
        kernels.transform_disparity(d, roll=float("nan"), device="cpu")
    with pytest.raises(TypeError, match="unknown DT option"):
        kernels.transform_disparity(d, device="cpu", refine=3)
    with pytest.raises(TypeError, match="DTOptions"):
        kernels.transform_disparity(d, device="cpu", options={"delta": 3})


def test_float64_input_is_accepted_as_float32(scenes):
    d = scenes[3].disparity
    a = kernels.transform_disparity(d, device="cpu")
    b = kernels.transform_disparity(d.astype(np.float64), device="cpu")
    assert a.roll == b.roll and np.array_equal(a.tdisp, b.tdisp)


def test_pairwise_sum_equals_numpys_sum_bit_for_bit():
    from kernels.transform.cpu import _pairwise_sum

    rng = np.random.default_rng(3)
    for n in (0, 1, 7, 8, 9, 127, 128, 129, 255, 256, 300, 1000, 4097):
        a = rng.normal(size=n) * 10.0 ** rng.uniform(-6, 6, size=n)   # rounding-sensitive
        assert _pairwise_sum(a, 0, n) == a.sum(), n
        assert _pairwise_sum(a, n // 3, n - n // 3) == a[n // 3:].sum(), n


@pytest.mark.parametrize("strips", [2, 4, 9, 16])
def test_strip_plane_equals_reference(strips):
    from kernels.transform.road_line import _strip_plane

    frame = render_scene(SceneConfig(height=375, width=1242), 8, right=False)   # -4.9 deg
    opts = kernels.DTOptions(roll_strips=strips)
    c1 = ref.hough_line_ref(ref.vdisparity_ref(frame.disparity, opts, 2), opts)[1]
    votes = ref.strip_votes_ref(frame.disparity, c1, opts, strips, 2)
    got = _strip_plane(votes, c1, frame.disparity.shape, opts)
    want = ref.strip_plane_ref(votes, frame.disparity.shape[1], opts)
    assert got is not None and want is not None
    assert got == pytest.approx(want, rel=1e-9, abs=1e-9)
    assert abs(got[1]) > 0.01       # rolled: the bottom-row disparity changes across the image


def _speckled(frame, seed: int) -> np.ndarray:
    """The scene's disparity with every kind of invalid pixel and values at max_disparity."""
    d = frame.disparity.copy()
    rng = np.random.default_rng(seed)
    for value in (0.0, np.nan, np.inf, -np.inf, -3.0, 256.0, 300.0):
        d.flat[rng.choice(d.size, 500, replace=False)] = value
    return d


@pytest.mark.parametrize("stride", [1, 2, 3])
def test_sampling_pass_keeps_exactly_the_valid_samples(scenes, stride):
    """Stage 1's pass: the v-disparity and the compacted samples the refits read."""
    from kernels.transform import cpu

    opts = kernels.DTOptions()
    d = _speckled(scenes[1], stride)
    hist, row_ptr, cols, vals = cpu._sample(d, 1.0 / opts.bin_width, opts.n_bins,
                                            opts.max_disparity, stride)
    np.testing.assert_array_equal(hist, ref.vdisparity_ref(d, opts, stride))
    sub = d[::stride, ::stride]
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(sub) & (sub > 0) & (sub < opts.max_disparity)
    rows, where = np.nonzero(ok)                     # row-major, as the kernel writes them
    np.testing.assert_array_equal(row_ptr, np.r_[0, np.cumsum(ok.sum(1))])
    np.testing.assert_array_equal(cols, where * stride)
    np.testing.assert_array_equal(vals, sub[rows, where])
    assert cols.dtype == np.int32 and vals.dtype == np.float32


@pytest.mark.parametrize("max_d", [256.0, 40.3])
def test_road_sums_of_frame_and_samples_equal_the_reference(scenes, max_d):
    """Every invalid kind, a bound that float32 cannot hold (40.3) and the fallback's
    infinite window: integer sums exact, disparity sums to rounding."""
    from kernels.transform import cpu

    opts = kernels.DTOptions()
    d = _speckled(scenes[2], 7)
    h, w = d.shape
    dt = kernels.transform_disparity(scenes[2].disparity, device="cpu")
    road = (dt.coeffs[0] + dt.plane[1] * (w - 1) / 2 + dt.plane[2] * (h - 1) / 2,
            dt.plane[1], dt.plane[2], 2 * dt.residual_std)
    for q0, pu, pv, tol in (road, (0.0, 0.0, 0.0, math.inf)):
        for stride in (1, 2):
            want = ref.road_sums_ref(d, q0, pu, pv, tol, max_d, stride)[0]
            frame = cpu._road_sums(d, q0, pu, pv, tol, max_d, stride)
            row_ptr, cols, vals = cpu._sample(d, 1.0, opts.n_bins, max_d, stride)[1:]
            sampled = cpu._sample_sums(row_ptr, cols, vals, h, w, stride, q0, pu, pv, tol)
            for got in (frame, sampled):
                assert want[0] > 1000
                np.testing.assert_array_equal(got[[0, 1, 2, 4, 5, 8]], want[[0, 1, 2, 4, 5, 8]])
                np.testing.assert_allclose(got, want, rtol=1e-12)
    top = np.float32(40.3)                           # rounds below 40.3: valid
    edge = np.full((4, 6), top, np.float32)
    assert cpu._road_sums(edge, 0.0, 0.0, 0.0, math.inf, 40.3, 1)[0] == edge.size
    assert cpu._road_sums(edge, 0.0, 0.0, 0.0, math.inf, float(top), 1)[0] == 0


def test_strip_votes_of_the_samples_equal_the_reference(scenes):
    from kernels.transform import cpu

    opts = kernels.DTOptions()
    d = _speckled(scenes[0], 3)
    h, w = d.shape
    row_ptr, cols, vals = cpu._sample(d, 1.0, opts.n_bins, opts.max_disparity, 2)[1:]
    for c1, strips in ((0.8, 4), (0.35, 9)):
        got = cpu._sample_votes(row_ptr, cols, vals, h, w, 2, c1, 1.0, opts.n_bins, strips)
        np.testing.assert_array_equal(got, ref.strip_votes_ref(d, c1, opts, strips, 2))


def test_tdisp_in_float32_is_within_ulps_of_the_float64_form(scenes):
    """``_apply`` runs in float32: a few ulps from float64, invalid pixels 0."""
    from kernels.transform import cpu

    d = _speckled(scenes[3], 5)
    h, w = d.shape
    q0, pu, pv, delta, eps, tol, max_d = 25.0, 0.013, 0.19, 30.0, 0.01, 1.2, 256.0
    tdisp, mask = cpu._apply(d, q0, pu, pv, delta, eps, tol, max_d)
    vc = np.arange(h)[:, None] - (h - 1) / 2.0
    uc = np.arange(w)[None, :] - (w - 1) / 2.0
    d64 = d.astype(np.float64)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(d64) & (d64 > 0)
        r = d64 - ((q0 + pv * vc) + pu * uc)
        want = np.where(valid, np.maximum(r + delta, eps), 0.0)
        want_mask = valid & (d64 < max_d) & (np.abs(r) <= tol)
    assert tdisp.dtype == np.float32 and np.all(tdisp[~valid] == 0)
    assert np.abs(tdisp - want).max() <= 4 * np.spacing(np.float32(want.max()))
    assert np.count_nonzero(mask != want_mask) <= 2
    assert 1000 < mask.sum() < valid.sum()
