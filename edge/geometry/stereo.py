"""Dense disparity from rectified stereo pairs: OpenCV StereoSGBM or StereoBM, configured
for the resolution. The one stereo matcher of the project (readers, pipeline, calibration).

The matcher object is built once per image size and reused frame after
frame (a robot's stream keeps one size). Defaults scale with the image:

- ``num_disparities`` (the search range) = ``width / 8`` rounded up to a
  multiple of 16 (OpenCV's requirement): 48 at 320 px, 64 at 480 px, 128 at
  the cropped 920 px GMRP frames. A point at the minimum range of a typical
  robot camera (focal ~ 0.75 width) then stays inside the search range.
  It is not a speed lever: the rendered rig's lowest camera (0.4 m, pitched
  0.16 rad down, 320 x 480) sees the road at its bottom rows at 65-69 px of
  disparity, so 64 already misses 9-16 rows there and 48 would miss 63-71
  of the 320 (the plane's disparity ``(B / h)(fy sin(pitch) + (v - cy)
  cos(pitch))`` is 64.6 px at the last row).
- ``block_size``: SGBM 5 up to 640 px wide, 7 above; BM 9 up to 480 px, 15
  above (BM needs larger windows for a stable match).
- SGBM smoothness penalties from the block size, OpenCV's recommendation
  for a single (grey) channel: ``P1 = 8 bs^2``, ``P2 = 32 bs^2``.

``pad_left`` (default on) pads both images on the left by the search range
(border replicated) before matching and crops the result: OpenCV otherwise
leaves the left ``num_disparities`` columns without disparity, a band where
the road is otherwise lost. Pixels whose true match lies left of the right
image cannot be matched correctly; on the synthetic scenes (320x240) about
90-96 % of the band gets a disparity, of which about 3 % are more than 2 px
off (against 0.1-0.3 % elsewhere).

``downscale`` (default 1) matches at 1/downscale of the resolution: both
grey images are shrunk with area averaging, matched, and the disparity is
multiplied by the horizontal size ratio and brought back to the input size
(bilinear between matches, nearest next to a no-match, which stays 0; see
``_upsample``), so it is in pixels *of the input resolution*, like a
full-resolution match (its quantum becomes downscale / 16 px). The
resolution-scaled defaults above are taken at the matched width, so the
default search range covers the same input-resolution disparities. Measured
on the rendered 320x480 pairs (``python tools/bench_pipeline.py
--matching-accuracy``): half resolution costs about a quarter of the CPU
time; the > 3 px bad-pixel rate rises from 0.1 to 0.3 % and the geometry-only
mode's anomaly IoU drops (52 -> 43 %; a larger ``geometry.stereo_sigma`` does
not win it back: the small anomalies are lost), so the default stays 1. At 4
the anomalies are gone (anomaly IoU 1 %, > 1 px 8.5 %): for sources much larger
than the model's input only.

``row_downscale`` (default 1) matches on every k-th row only (each matched
row the area average of k input rows), the columns at ``downscale``: on
rectified images a row is an epipolar line, so the disparity keeps its
full horizontal resolution and 1/16 px quantum, and only the rows are
interpolated back (``_upsample``). Measured on the rendered 320x480 pairs
(``--matching-accuracy --compare "default;row_downscale=2;downscale=2"``):
CPU 25.0 -> 18.1 ms per pair (min; SGBM's per-row passes halve, its setup
and the left padding do not), > 3 px 0.12 -> 0.13 %, geometry-mode anomaly
IoU 65.2 -> 63.3 % (``downscale=2``: 6.9 ms, 0.33 %, 59.5 %).

``sgbm_mode`` picks OpenCV's SGBM variant: ``3way`` (default; 3 directions,
parallel), ``sgbm`` (5 directions in one pass, single-threaded), ``hh4``
(4 directions, parallel), ``hh`` (full 8-direction, memory-heavy).

Output: (H, W) float32 pixels of the input resolution (OpenCV's 1/16 px
fixed point divided out); 0 where the matcher found no unique, left-right
consistent match.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import cv2
import numpy as np

from edge.errors import ConfigError, InputError

__all__ = ["SGBM_MODES", "STEREO_METHODS", "StereoConfig", "StereoMatcher", "match_stereo"]

STEREO_METHODS = ("sgbm", "bm")
#: ``StereoConfig.sgbm_mode`` -> OpenCV's ``StereoSGBM`` mode constant name.
SGBM_MODES = {"3way": "STEREO_SGBM_MODE_SGBM_3WAY", "sgbm": "STEREO_SGBM_MODE_SGBM",
              "hh4": "STEREO_SGBM_MODE_HH4", "hh": "STEREO_SGBM_MODE_HH"}
#: Largest ``StereoConfig.downscale``.
MAX_DOWNSCALE = 4


@dataclasses.dataclass(frozen=True)
class StereoConfig:
    """Stereo matching parameters (``--set stereo.<field>=value``); None = scaled default.

    Attributes:
        method: ``"sgbm"`` (semi-global, 3-way; better) or ``"bm"`` (block
            matching; faster, sparser).
        num_disparities: search range, pixels (multiple of 16); None = width / 8.
        block_size: odd matching window side, pixels; None = by width and method.
        p1, p2: SGBM smoothness penalties; None = 8 bs^2 and 32 bs^2.
        uniqueness_ratio: margin (percent) by which the best match must win.
        speckle_window: speckle filter window (pixels; 0 disables).
        speckle_range: speckle filter disparity range (OpenCV multiplies it by 16).
        disp12_max_diff: left-right consistency tolerance, pixels (-1 disables).
        pad_left: pad the images on the left by the search range so the left
            band gets disparities (see the module docstring).
        sgbm_mode: OpenCV's SGBM variant, one of :data:`SGBM_MODES` (SGBM only).
        downscale: match at 1 / downscale of the input resolution (1 to
            :data:`MAX_DOWNSCALE`); the disparity is returned at the input
            resolution in its pixels. ``num_disparities`` and ``block_size``
            are then in pixels of the matched (smaller) images.
        row_downscale: match on 1 / row_downscale of the rows as well (1 to
            :data:`MAX_DOWNSCALE`; each matched row the average of that many
            input rows), the columns at ``downscale``: the disparity keeps the
            full horizontal resolution (see the module docstring).
    """

    method: str = "sgbm"
    num_disparities: int | None = None
    block_size: int | None = None
    p1: int | None = None
    p2: int | None = None
    uniqueness_ratio: int = 10
    speckle_window: int = 100
    speckle_range: int = 2
    disp12_max_diff: int = 1
    pad_left: bool = True
    sgbm_mode: str = "3way"
    downscale: int = 1
    row_downscale: int = 1

    def __post_init__(self) -> None:
        if self.method not in STEREO_METHODS:
            raise ConfigError(f"stereo.method={self.method!r} is not one of "
                              f"{', '.join(STEREO_METHODS)}")
        if self.sgbm_mode not in SGBM_MODES:
            raise ConfigError(f"stereo.sgbm_mode={self.sgbm_mode!r} is not one of "
                              f"{', '.join(SGBM_MODES)}")
        if not 1 <= self.downscale <= MAX_DOWNSCALE:
            raise ConfigError(f"stereo.downscale={self.downscale} must be 1 (full resolution) "
                              f"to {MAX_DOWNSCALE}, e.g. 2 for half resolution")
        if not 1 <= self.row_downscale <= MAX_DOWNSCALE:
            raise ConfigError(f"stereo.row_downscale={self.row_downscale} must be 1 (every "
                              f"row) to {MAX_DOWNSCALE}, e.g. 2 to match every other row")
        if self.num_disparities is not None and (
                self.num_disparities < 16 or self.num_disparities % 16):
            good = max(16, int(math.ceil(self.num_disparities / 16)) * 16)
            raise ConfigError(f"stereo.num_disparities={self.num_disparities} must be a "
                              f"positive multiple of 16; use {good}")
        if self.block_size is not None:
            low = 5 if self.method == "bm" else 1
            if self.block_size < low or self.block_size % 2 == 0:
                raise ConfigError(f"stereo.block_size={self.block_size} must be odd and >= "
                                  f"{low} for {self.method}, e.g. {max(low, 5)}")
        if self.p1 is not None and self.p2 is not None and self.p2 <= self.p1:
            raise ConfigError(f"stereo.p2={self.p2} must exceed stereo.p1={self.p1}")

    def resolved(self, width: int) -> dict[str, Any]:
        """The parameters used for input images ``width`` pixels wide (Nones filled in).

        The scaled defaults are taken at the matched width, ``width / downscale``.
        """
        width = max(1, width // self.downscale)
        num = self.num_disparities or max(16, int(math.ceil(width / 8 / 16)) * 16)
        if self.block_size is not None:
            bs = self.block_size
        elif self.method == "sgbm":
            bs = 5 if width <= 640 else 7
        else:
            bs = 9 if width <= 480 else 15
        out = dataclasses.asdict(self)
        out.update(num_disparities=num, block_size=bs)
        if self.method == "sgbm":
            out.update(p1=self.p1 or 8 * bs * bs, p2=self.p2 or 32 * bs * bs)
        return out


class StereoMatcher:
    """Left-view disparity of rectified pairs, one matcher kept per image size.

    Args:
        config: :class:`StereoConfig` (defaults when None).
    """

    def __init__(self, config: StereoConfig | None = None) -> None:
        self.config = config or StereoConfig()
        self._size: tuple[int, int] | None = None
        self._matcher: Any = None
        self.params: dict[str, Any] = {}

    def _build(self, width: int, height: int) -> None:
        p = self.config.resolved(width)
        if p["method"] == "sgbm":
            m = cv2.StereoSGBM_create(
                minDisparity=0, numDisparities=p["num_disparities"],
                blockSize=p["block_size"], P1=p["p1"], P2=p["p2"],
                disp12MaxDiff=p["disp12_max_diff"], uniquenessRatio=p["uniqueness_ratio"],
                speckleWindowSize=p["speckle_window"], speckleRange=p["speckle_range"],
                mode=getattr(cv2, SGBM_MODES[p["sgbm_mode"]]))
        else:
            m = cv2.StereoBM_create(numDisparities=p["num_disparities"],
                                    blockSize=p["block_size"])
            m.setUniquenessRatio(p["uniqueness_ratio"])
            m.setSpeckleWindowSize(p["speckle_window"])
            m.setSpeckleRange(p["speckle_range"])
            m.setDisp12MaxDiff(p["disp12_max_diff"])
        self._matcher, self._size, self.params = m, (width, height), p

    def compute(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """Disparity of a rectified pair.

        Args:
            left: (H, W, 3) uint8 RGB (or (H, W) uint8 grey) left image.
            right: the right image, same shape and dtype.

        Returns:
            (H, W) float32 disparity, pixels; 0 = no match.

        Raises:
            InputError: malformed or mismatched images.
        """
        for name, img in (("left", left), ("right", right)):
            if not (isinstance(img, np.ndarray) and img.dtype == np.uint8
                    and (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3))
                    and img.size > 0):
                raise InputError(f"{name} image must be (H, W, 3) uint8 RGB, got "
                                 f"{getattr(img, 'shape', None)} {getattr(img, 'dtype', None)}")
        if left.shape != right.shape:
            raise InputError(f"stereo images differ in size: left {left.shape[:2]}, right "
                             f"{right.shape[:2]}; rectify both to the same size")
        h, w = left.shape[:2]
        if self._size != (w, h):
            self._build(w, h)
        gl, gr = (self._grey(img) for img in (left, right))
        pad = self.params["num_disparities"] if self.config.pad_left else 0
        if pad:
            gl = cv2.copyMakeBorder(gl, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
            gr = cv2.copyMakeBorder(gr, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
        raw = self._matcher.compute(gl, gr)
        if pad:
            raw = raw[:, pad:]
        # OpenCV's 1/16 px fixed point, times the horizontal size ratio when matched smaller
        scale = np.float32(w / raw.shape[1] / 16.0)
        disp = raw.astype(np.float32) * scale
        np.maximum(disp, 0.0, out=disp)            # no match (-1 or below) -> 0
        if raw.shape != (h, w):
            disp = _upsample(disp, w, h)
        return disp

    def _grey(self, img: np.ndarray) -> np.ndarray:
        """(H, W) uint8 grey image at the matched resolution (area-averaged when smaller)."""
        grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.ndim == 3 else img
        f, r = self.config.downscale, self.config.downscale * self.config.row_downscale
        if r == 1:
            return grey
        h, w = grey.shape
        return cv2.resize(grey, (max(1, w // f), max(1, h // r)), interpolation=cv2.INTER_AREA)


def _upsample(disp: np.ndarray, width: int, height: int) -> np.ndarray:
    """(h, w) float32 disparity -> (height, width) float32, the same units.

    Bilinear where every low-resolution sample it blends is a match, nearest
    neighbour elsewhere, so a no-match (0) is never blended into a valid
    neighbour (which would fabricate small disparities) and stays 0. Measured
    against nearest neighbour everywhere on the rendered pairs: the same
    bad-pixel rates, geometry-mode anomaly IoU 43 % against 37 %.
    """
    size = (width, height)
    near = cv2.resize(disp, size, interpolation=cv2.INTER_NEAREST)
    smooth = cv2.resize(disp, size, interpolation=cv2.INTER_LINEAR)
    cover = cv2.resize((disp > 0).astype(np.float32), size, interpolation=cv2.INTER_LINEAR)
    return np.where(cover > 0.999, smooth, near)


def match_stereo(left: np.ndarray, right: np.ndarray, *, max_disparity: int | None = None,
                 block_size: int | None = None) -> np.ndarray:
    """One-off disparity of a rectified pair with SGBM (a :class:`StereoMatcher` per call).

    Args:
        left, right: (H, W, 3) uint8 RGB images of the same size.
        max_disparity: search range in pixels, rounded up to a multiple of 16
            (default: the width-scaled default of :class:`StereoConfig`).
        block_size: odd matching block size (default: by width).

    Returns:
        (H, W) float32 disparity, pixels; 0 where no match was found.

    Raises:
        InputError: malformed or mismatched images.
        ConfigError: bad ``block_size``.
    """
    num = None if max_disparity is None else max(16, int(math.ceil(max_disparity / 16)) * 16)
    return StereoMatcher(StereoConfig(num_disparities=num, block_size=block_size)).compute(
        left, right)
