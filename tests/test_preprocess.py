"""edge/preprocess.py: the model feed of a frame, its disparity and the rig road fallback."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from edge._kernels import kernels
from edge.data.frame import Frame
from edge.data.synthetic import SceneConfig, render_scene
from edge.errors import InputError
from edge.metadata import INPUT_NAMES, RGB, SECOND
from edge.preprocess import frame_inputs
from tests.helpers.toy_model import toy_metadata


def _plane(h=120, w=160, roll=0.05, a0=-20.0, a1=0.5):
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    return (a0 + a1 * (v * np.cos(roll) - u * np.sin(roll))).astype(np.float32)


def test_feed_names_shapes_and_a_stereo_only_frame():
    frame = render_scene(SceneConfig(height=96, width=128), seed=1)
    meta = toy_metadata(height=64, width=96)
    bundle = frame_inputs(frame, meta)
    assert tuple(bundle.feed) == INPUT_NAMES
    assert bundle.feed[RGB].shape == (1, 3, 64, 96) and bundle.feed[RGB].dtype == np.float32
    assert bundle.feed[SECOND].shape == (1, 1, 64, 96)
    assert bundle.modality.data.shape == (1, 96, 128)          # at the source resolution
    assert bundle.label.shape == (64, 96)
    with pytest.raises(InputError, match="has no disparity or depth; compute a disparity"):
        frame_inputs(dataclasses.replace(frame, disparity=None, depth=None), meta)


def test_a_degraded_dt_falls_back_on_the_given_road_model():
    """Forced degraded fit (min_pixels above the frame size): T-Disp from the road model."""
    roll, a0, a1 = 0.05, -20.0, 0.5
    disp = _plane(roll=roll, a0=a0, a1=a1)
    disp[disp < 0.5] = 0.0
    disp[40:60, 60:80] = float(disp[60, 70])                 # a box standing on the road
    frame = Frame(name="plane", rgb=np.full(disp.shape + (3,), 100, np.uint8),
                  intrinsics=kernels.Intrinsics(120.0, 120.0, 79.5, 59.5, 0.1),
                  disparity=disp)
    meta = toy_metadata()
    options = kernels.DTOptions(min_pixels=10**7)
    plain = frame_inputs(frame, meta, roll=roll, options=options).modality.dt
    assert not plain.ok and not plain.has_road
    dt = frame_inputs(frame, meta, roll=roll, road=(a0, a1), options=options).modality.dt
    assert dt.status.startswith(plain.status) and dt.status.endswith("rig road model used")
    assert dt.has_road and not dt.ok
    assert dt.roll == roll and dt.coeffs == (a0, a1)
    valid = disp > 0
    expected = np.maximum(disp - _plane(roll=roll, a0=a0, a1=a1) + options.delta,
                          options.epsilon)
    np.testing.assert_allclose(dt.tdisp[valid], expected[valid], atol=1e-3)
    assert np.all(dt.tdisp[~valid] == 0)
    assert dt.road_mask[valid].mean() > 0.9 and not dt.road_mask[40:46, 60:80].any()   # box top


def test_normalise_rgb_is_the_per_channel_formula():
    from edge.preprocess import normalise_rgb

    rgb = np.random.default_rng(4).integers(0, 256, (7, 11, 3), dtype=np.uint8)
    mean, std = (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)
    got = normalise_rgb(rgb[:, 1:], mean, std)             # a non-contiguous view too
    want = ((rgb[:, 1:] / 255.0 - np.array(mean)) / np.array(std)).transpose(2, 0, 1)
    assert got.dtype == np.float32 and got.shape == (3, 7, 10) and got.flags.c_contiguous
    np.testing.assert_allclose(got, want, rtol=0, atol=2e-6)
