"""Post-processing: softmax, upsampling, class maps and overlays."""

from __future__ import annotations

import numpy as np

from edge.postprocess import (
    CLASS_COLOURS,
    class_map,
    colour_outline,
    overlay,
    softmax,
    to_source_resolution,
)


def test_softmax_matches_the_definition_and_is_stable():
    logits = np.array([[[1000.0]], [[1001.0]], [[999.0]]], dtype=np.float32)
    p = softmax(logits)
    e = np.exp(np.array([-1.0, 0.0, -2.0]))
    np.testing.assert_allclose(p[:, 0, 0], e / e.sum(), rtol=1e-6)


def test_upsampled_probabilities_sum_to_one_and_keep_the_argmax_of_flat_regions():
    probs = np.zeros((3, 4, 6), np.float32)
    probs[1, :, :3] = 1.0
    probs[2, :, 3:] = 1.0
    up = to_source_resolution(probs, 8, 12)
    np.testing.assert_allclose(up.sum(0), 1.0, rtol=1e-5)
    classes = class_map(up)
    assert classes.dtype == np.uint8 and (classes[:, :5] == 1).all() and (classes[:, 7:] == 2).all()


def test_overlay_tints_only_labelled_pixels():
    rgb = np.full((2, 2, 3), 100, np.uint8)
    classes = np.array([[0, 1], [2, 0]], np.uint8)
    out = overlay(rgb, classes, alpha=0.5)
    assert (out[0, 0] == 100).all() and (out[1, 1] == 100).all()
    np.testing.assert_array_equal(out[0, 1], (np.array([100] * 3) + CLASS_COLOURS[1]) // 2)
    assert rgb[0, 1, 0] == 100  # input untouched


def test_full_frame_puts_a_cropped_mask_back_into_its_frame():
    import pytest

    from edge.data.frame import Crop
    from edge.postprocess import MASK_FILL, full_frame

    mask = np.arange(12, dtype=np.uint8).reshape(3, 4)
    crop = Crop(1, 4, 2, 6, 5, 8)
    out = full_frame(mask, crop, MASK_FILL["labels"])
    assert out.shape == (5, 8) and out.dtype == np.uint8
    assert np.array_equal(out[1:4, 2:6], mask)
    out[1:4, 2:6] = 255
    assert (out == 255).all()                            # everything else is the fill
    rgb = np.ones((3, 4, 3), np.uint8)
    assert full_frame(rgb, crop, 0).shape == (5, 8, 3)
    assert full_frame(mask, None, 0) is mask
    with pytest.raises(ValueError, match="crop"):
        full_frame(np.zeros((2, 2), np.uint8), crop, 0)


def test_class_map_is_numpys_argmax_with_ties_to_the_first_class():
    rng = np.random.default_rng(3)
    for k in (2, 3, 9):
        # coarse values: many ties, which argmax gives to the first of the tied classes
        scores = rng.integers(0, 4, (k, 17, 23)).astype(np.float32)
        got = class_map(scores)
        assert got.dtype == np.uint8 and got.shape == (17, 23)
        np.testing.assert_array_equal(got, scores.argmax(axis=0))
    assert class_map(np.zeros((3, 2, 2), np.float32)).max() == 0


def test_class_map_at_an_operating_point_is_the_threshold_then_the_argmax_of_the_rest():
    rng = np.random.default_rng(4)
    probs = softmax(rng.normal(0, 2, (3, 31, 37)).astype(np.float32))
    for t in (0.05, 0.3, 0.5, 0.9):
        got = class_map(probs, (2, t))
        rest = np.where(probs[1] > probs[0], 1, 0)        # the argmax of classes 0 and 1
        np.testing.assert_array_equal(got, np.where(probs[2] >= np.float32(t), 2, rest))
    # an operating point below every other class's probability paints everything anomaly,
    # one above 1 nothing; the anomaly class elsewhere than last works the same
    assert (class_map(probs, (2, 1e-9)) == 2).all() and not (class_map(probs, (2, 1.0)) == 2).any()
    swapped = probs[[2, 0, 1]]
    np.testing.assert_array_equal(class_map(swapped, (0, 0.4)),
                                  np.where(probs[2] >= 0.4, 0, np.where(probs[1] > probs[0], 2, 1)))


def _blob_scene(halo: int, width: int = 96):
    """A red square on a noisy grey road, and a model's map whose anomaly is the square
    grown by ``halo`` pixels (a network's fat blob; < 0: shrunk): (rgb, classes, probs,
    square)."""
    import cv2

    rng = np.random.default_rng(0)
    h, w = 72, width
    rgb = np.clip(rng.normal(120, 6, (h, w, 3)), 0, 255).astype(np.uint8)
    square = np.zeros((h, w), bool)
    square[28:46, 40:58] = True
    rgb[square] = (200, 40, 30)
    grow = cv2.dilate if halo >= 0 else cv2.erode
    blob = grow(square.view(np.uint8), np.ones((2 * abs(halo) + 1,) * 2, np.uint8)) > 0
    probs = np.where(blob, [[[0.05]], [[0.15]], [[0.8]]], [[[0.1]], [[0.85]], [[0.05]]])
    probs = probs.astype(np.float32)
    return rgb, class_map(probs, (2, 0.5)), probs, square


def _iou(a, b):
    return (a & b).sum() / (a | b).sum()


def test_the_colour_outline_cuts_a_fat_blob_back_to_the_object():
    rgb, classes, probs, square = _blob_scene(halo=3)
    assert _iou(classes == 2, square) < 0.65
    out = colour_outline(classes, probs, rgb, 2, input_width=96)   # band 4 px
    assert _iou(out == 2, square) > 0.95
    # what the cut took off gets the most probable other class; the rest is untouched
    off = (classes == 2) & (out != 2)
    assert off.sum() > 200 and (out[off] == 1).all()
    assert (out[classes != 2] == classes[classes != 2]).all()
    # no anomaly: the map as it was
    road = np.ones_like(classes)
    np.testing.assert_array_equal(colour_outline(road, probs, rgb, 2, 96), road)


def test_the_outline_band_scales_with_the_frame_over_the_network_input():
    # the cut may take off any pixel of a blob but add only a band around it: a blob
    # 6 px inside the object grows back to it with the band of a frame twice the
    # network's width (8 px), not with 4
    rgb, classes, probs, square = _blob_scene(halo=-6)
    same = colour_outline(classes, probs, rgb, 2, input_width=96) == 2
    twice = colour_outline(classes, probs, rgb, 2, input_width=48) == 2
    assert _iou(twice, square) > 0.95 > _iou(same, square)
    assert not (same & ~square).any()
