"""Network inputs from camera data: the one function training, evaluation and the
runtime share (BRIEF §9). numpy + OpenCV + the numba kernels; no torch.

The second modality is computed at the source resolution (after any crop),
resized to the network input **without rescaling its values** (a disparity
of 20 px stays 20 px: the resize is a resampling, not a change of camera),
then normalised with the model metadata's mean/std. Resampling is nearest
neighbour for the second modality and the labels (invalid zeros and class
ids never blend with their neighbours) and area averaging for RGB.

Tested by ``tests/test_preprocess.py`` (and through training and the
pipeline: ``tests/training/test_dataset.py``, ``tests/pipeline/test_api.py``).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import cv2
import numpy as np

from edge._kernels import kernels
from edge.data.frame import Frame
from edge.geometry.disparity import frame_disparity
from edge.metadata import ModelMetadata, model_feed

__all__ = [
    "InputBundle",
    "frame_inputs",
    "normalise_rgb",
    "normalise_second",
    "resize_image",
    "resize_label",
    "resize_modality",
    "second_modality",
    "synthetic_feed",
]


def resize_image(rgb: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H, W, 3) uint8 -> (height, width, 3) uint8 (area when shrinking, linear otherwise)."""
    if rgb.shape[:2] == (height, width):
        return rgb
    shrink = height < rgb.shape[0] or width < rgb.shape[1]
    return cv2.resize(rgb, (width, height),
                      interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


def resize_modality(second: np.ndarray, height: int, width: int) -> np.ndarray:
    """(c, H, W) float32 -> (c, height, width), nearest neighbour, values unchanged."""
    if second.shape[1:] == (height, width):
        return second
    return np.stack([cv2.resize(ch, (width, height), interpolation=cv2.INTER_NEAREST)
                     for ch in second]).astype(np.float32, copy=False)


def resize_label(label: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H, W) uint8 class ids -> (height, width), nearest neighbour."""
    if label.shape == (height, width):
        return label
    return cv2.resize(label, (width, height), interpolation=cv2.INTER_NEAREST)


def normalise_rgb(rgb: np.ndarray, mean: tuple[float, ...], std: tuple[float, ...]
                  ) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (3, H, W) float32, ``(rgb / 255 - mean) / std``.

    One multiply-add per channel plane (``rgb * 1 / (255 std) - mean / std``, the
    planes split by OpenCV), within 1e-6 of the three-pass form: 0.3 ms against
    3.5 ms at 320 x 480 (one thread).
    """
    scale = 1.0 / (255.0 * np.asarray(std, np.float64))
    shift = -np.asarray(mean, np.float64) / np.asarray(std, np.float64)
    out = np.empty((3, *rgb.shape[:2]), np.float32)
    for c, plane in enumerate(cv2.split(np.ascontiguousarray(rgb))):
        np.multiply(plane, np.float32(scale[c]), out=out[c])
        out[c] += np.float32(shift[c])
    return out


def normalise_second(second: np.ndarray, mean: tuple[float, ...], std: tuple[float, ...]
                     ) -> np.ndarray:
    """(c, H, W) float32 -> ``(x - mean) / std`` per channel, float32."""
    m = np.asarray(mean, np.float32).reshape(-1, 1, 1)
    s = np.asarray(std, np.float32).reshape(-1, 1, 1)
    return ((second - m) / s).astype(np.float32, copy=False)


def second_modality(name: str, disparity: np.ndarray, intrinsics: Any, *,
                    roll: float | None = None, road: tuple[float, float] | None = None,
                    options: Any = None) -> Any:
    """The named second modality at the source resolution (``kernels.compute_modality``).

    ``road`` is a calibrated road model (a0 pixels, a1 pixels per pixel; a
    rig file's ``road``) the DT falls back on when its own fit is degraded.

    Returns the kernels' ``ModalityResult``: ``.data`` (c, H, W) float32 and
    ``.dt`` (the disparity transformation it used: roll, road mask, status).
    """
    return kernels.compute_modality(name, disparity, intrinsics, roll=roll, options=options,
                                    road=road)


@dataclasses.dataclass
class InputBundle:
    """Network inputs of one frame, and what the geometry found on the way.

    Attributes:
        feed: ``{RGB: (1, 3, h, w), SECOND: (1, c, h, w)}`` float32
            (:func:`edge.metadata.model_feed`).
        modality: the kernels' ``ModalityResult`` at the source resolution.
        label: (h, w) uint8 labels at the network size, or None.
    """

    feed: dict[str, np.ndarray]
    modality: Any
    label: np.ndarray | None


def frame_inputs(frame: Frame, meta: ModelMetadata, *, height: int | None = None,
                 width: int | None = None, roll: float | None = None,
                 road: tuple[float, float] | None = None, options: Any = None) -> InputBundle:
    """The model feed of a frame: RGB and second modality, resized and normalised.

    Args:
        frame: source frame (its disparity or depth provides the geometry,
            :func:`edge.geometry.disparity.frame_disparity` with no matcher).
        meta: the model's metadata (modality, normalisation, input size).
        height, width: network input size (default: the metadata's).
        roll: fixed-rig roll (radians) for the disparity transformation.
        road: calibrated road model (a0 pixels, a1 pixels per pixel) the
            disparity transformation falls back on when its fit is degraded.
        options: ``kernels.DTOptions`` for the disparity transformation.

    Raises:
        InputError: the frame has neither disparity nor depth (a stereo frame
            needs matching first).
    """
    h = height or meta.input_height
    w = width or meta.input_width
    result = second_modality(meta.second_modality, frame_disparity(frame), frame.intrinsics,
                             roll=roll, road=road, options=options)
    second = resize_modality(result.data, h, w)
    feed = model_feed(
        normalise_rgb(resize_image(frame.rgb, h, w), meta.rgb_mean, meta.rgb_std)[None],
        normalise_second(second, meta.second_mean, meta.second_std)[None])
    label = resize_label(frame.label, h, w) if frame.label is not None else None
    return InputBundle(feed, result, label)


def synthetic_feed(meta: ModelMetadata, *, height: int, width: int, seed: int = 0
                   ) -> dict[str, np.ndarray]:
    """The feed of a rendered synthetic road scene at (height, width) (verification input)."""
    from edge.data.synthetic import SceneConfig, render_scene

    frame = render_scene(SceneConfig(height=height, width=width), seed=seed, right=False)
    return frame_inputs(frame, meta, height=height, width=width).feed
