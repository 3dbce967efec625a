"""The rig file (BRIEF §9): one reader, one writer and one dataclass for a camera rig.

``rig.yaml`` is written by ``edge-calibrate`` and read by ``edge-run --rig``.
Two kinds exist:

- **stereo**: ``image_size: [width, height]`` (pixels, of one eye),
  ``left: {K: 3x3, D: [..]}``, ``right: {K, D}``, ``R: 3x3`` and
  ``T: [x, y, z]`` (metres; right camera relative to the left, as OpenCV's
  ``stereoCalibrate`` returns them; baseline = |T|), and
  ``rectification: {R1, R2, P1, P2, Q}`` (``stereoRectify``'s output). The
  undistort-rectify maps are rebuilt with ``cv2.initUndistortRectifyMap``
  on load, never stored.
- **RGB-D**: ``image_size``, ``depth: {K: 3x3, scale}`` (the depth unit in
  metres per count, e.g. 0.001 for millimetre PNGs) and ``baseline``
  (metres, used to convert depth to disparity ``d = fx B / Z``).

Both may carry ``roll`` (the fixed rig roll theta of BRIEF §5, radians) and
``road: {a0, a1}`` (the road model ``d = a0 + a1 (v cos(theta) - u
sin(theta))``: a0 pixels, a1 pixels per pixel). Keys this module does not
know are kept verbatim in :attr:`Rig.extra` and written back by
:func:`save_rig`, so a newer calibration tool's additions survive a round
trip. Every error is a one-line :class:`edge.errors.ConfigError` naming the
key (:class:`edge.errors.InputError` for a missing or unreadable file).

Torch-free: numpy, OpenCV and PyYAML only.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from edge.errors import ConfigError, InputError
from edge.io import write_text_atomic

__all__ = [
    "CameraCalibration",
    "DepthCalibration",
    "RectifyMaps",
    "Rectification",
    "Rig",
    "RoadModel",
    "load_rig",
    "rig_from_dict",
    "save_rig",
]

#: A baseline above this (metres) almost certainly means T was written in millimetres.
MAX_BASELINE_M = 2.0
# distortion vector lengths OpenCV accepts
_D_LENGTHS = (0, 4, 5, 8, 12, 14)
_STEREO_KEYS = ("image_size", "left", "right", "R", "T", "rectification")
_KNOWN_KEYS = frozenset(_STEREO_KEYS + ("depth", "baseline", "roll", "road"))


# ----------------------------------------------------------------------------- parsing helpers


def _matrix(value: Any, shape: tuple[int, ...], key: str, source: str) -> np.ndarray:
    """A finite float64 array of ``shape`` (flat lists of the right length are reshaped)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"{source}: {key} must be numbers of shape {shape}, got "
                          f"{value!r:.60}") from None
    size = int(np.prod(shape))
    if arr.shape != shape:
        if arr.size == size:
            arr = arr.reshape(shape)
        else:
            want = "x".join(map(str, shape))
            raise ConfigError(f"{source}: {key} must be {want} ({size} numbers), got shape "
                              f"{arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{source}: {key} has a non-finite value; recalibrate the rig")
    return arr


def _vector(value: Any, key: str, source: str) -> np.ndarray:
    """A finite float64 vector of any length (nested 1xN lists are flattened)."""
    try:
        arr = np.asarray(value if value is not None else [], dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise ConfigError(f"{source}: {key} must be a list of numbers, got {value!r:.60}") from None
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{source}: {key} has a non-finite value; recalibrate the rig")
    return arr


def _number(value: Any, key: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{source}: {key} must be a finite number, got {value!r}")
    return float(value)


def _section(data: Mapping[str, Any], key: str, source: str, kind: str) -> Mapping[str, Any]:
    if key not in data:
        raise ConfigError(f"{source}: missing key {key!r}; a {kind} rig needs "
                          + _needs(kind))
    value = data[key]
    if not isinstance(value, Mapping):
        raise ConfigError(f"{source}: {key} must be a mapping, got {type(value).__name__}")
    return value


def _needs(kind: str) -> str:
    if kind == "stereo":
        return ("image_size, left {K, D}, right {K, D}, R, T and rectification "
                "{R1, R2, P1, P2, Q} (BRIEF §9)")
    return "image_size, depth {K, scale} and baseline (BRIEF §9)"


def _require(data: Mapping[str, Any], key: str, prefix: str, source: str, kind: str) -> Any:
    if key not in data:
        raise ConfigError(f"{source}: missing key {prefix + key!r}; a {kind} rig needs "
                          + _needs(kind))
    return data[key]


def _plain(value: Any) -> Any:
    """numpy arrays and scalars -> lists and floats (YAML-safe)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


# ----------------------------------------------------------------------------- the dataclasses


@dataclasses.dataclass(frozen=True, eq=False)
class CameraCalibration:
    """Intrinsics of one camera before rectification.

    Attributes:
        K: (3, 3) float64 camera matrix, pixels.
        D: (n,) float64 distortion coefficients in OpenCV's order (n in 0, 4,
            5, 8, 12, 14).
    """

    K: np.ndarray
    D: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        return {"K": _plain(self.K), "D": _plain(self.D)}


@dataclasses.dataclass(frozen=True, eq=False)
class Rectification:
    """``cv2.stereoRectify``'s output.

    Attributes:
        R1, R2: (3, 3) rectifying rotations of the left and right camera.
        P1, P2: (3, 4) projection matrices in the rectified frame, pixels;
            ``P2[0, 3] = -fx * baseline`` for a horizontal rig.
        Q: (4, 4) disparity-to-depth mapping.
    """

    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        return {k: _plain(getattr(self, k)) for k in ("R1", "R2", "P1", "P2", "Q")}


@dataclasses.dataclass(frozen=True, eq=False)
class DepthCalibration:
    """An RGB-D camera's depth stream (registered to the colour image).

    Attributes:
        K: (3, 3) float64 camera matrix of the (colour-aligned) depth image, pixels.
        scale: metres per depth count (0.001 for millimetres).
    """

    K: np.ndarray
    scale: float

    def to_dict(self) -> dict[str, Any]:
        return {"K": _plain(self.K), "scale": float(self.scale)}


@dataclasses.dataclass(frozen=True)
class RoadModel:
    """Calibrated road model ``d = a0 + a1 (v cos(theta) - u sin(theta))``.

    Attributes:
        a0: pixels.
        a1: pixels of disparity per pixel.
    """

    a0: float
    a1: float


@dataclasses.dataclass(frozen=True, eq=False)
class RectifyMaps:
    """``cv2.remap`` maps of both eyes (``CV_16SC2`` fixed-point pairs).

    Attributes:
        left, right: (map1, map2) of each eye, for images of ``size``.
        size: (width, height), pixels.
    """

    left: tuple[np.ndarray, np.ndarray]
    right: tuple[np.ndarray, np.ndarray]
    size: tuple[int, int]

    def apply(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Undistort and rectify a pair of (H, W, 3) uint8 images (bilinear)."""
        return (cv2.remap(left, *self.left, cv2.INTER_LINEAR),
                cv2.remap(right, *self.right, cv2.INTER_LINEAR))


@dataclasses.dataclass(frozen=True, eq=False)
class Rig:
    """A calibrated stereo or RGB-D camera rig (the content of ``rig.yaml``).

    Attributes:
        image_size: (width, height) of one camera's images, pixels.
        left, right: per-camera intrinsics (stereo rigs).
        R: (3, 3) rotation of the right camera relative to the left (stereo).
        T: (3,) translation of the right camera relative to the left, metres.
        rectification: ``stereoRectify``'s R1, R2, P1, P2, Q (stereo).
        depth: the depth stream's calibration (RGB-D rigs).
        baseline: metres. Stereo: |T| (derived when not given); RGB-D: the
            baseline used for ``d = fx B / Z``.
        roll: fixed rig roll theta, radians, or None (fitted per frame).
        road: calibrated road model, or None.
        extra: keys this reader does not know, kept verbatim.
    """

    image_size: tuple[int, int]
    left: CameraCalibration | None = None
    right: CameraCalibration | None = None
    R: np.ndarray | None = None
    T: np.ndarray | None = None
    rectification: Rectification | None = None
    depth: DepthCalibration | None = None
    baseline: float | None = None
    roll: float | None = None
    road: RoadModel | None = None
    extra: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.depth is None:
            missing = [k for k in ("left", "right", "R", "T", "rectification")
                       if getattr(self, k) is None]
            if missing:
                raise ConfigError(f"Rig: a stereo rig needs left, right, R, T and "
                                  f"rectification; missing {', '.join(missing)} (or give "
                                  f"depth= for an RGB-D rig)")
            if self.baseline is None:
                object.__setattr__(self, "baseline", float(np.linalg.norm(self.T)))
        elif self.baseline is None:
            raise ConfigError("Rig: an RGB-D rig needs baseline= (metres) for the depth to "
                              "disparity conversion")

    @property
    def kind(self) -> str:
        """``"rgbd"`` when the rig describes a depth stream, else ``"stereo"``."""
        return "rgbd" if self.depth is not None else "stereo"

    @property
    def width(self) -> int:
        return int(self.image_size[0])

    @property
    def height(self) -> int:
        return int(self.image_size[1])

    def intrinsics(self) -> Any:
        """``kernels.Intrinsics`` of the images the pipeline works on.

        Stereo: the rectified left camera (``P1``) and baseline |T|; RGB-D:
        the depth camera matrix and the rig's baseline.
        """
        from edge._kernels import kernels

        if self.depth is not None:
            K = self.depth.K
        else:
            K = self.rectification.P1
        return kernels.Intrinsics(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]),
                                  float(K[1, 2]), float(self.baseline))

    def rectify_maps(self) -> RectifyMaps:
        """Rebuild both eyes' undistort-rectify maps (``cv2.initUndistortRectifyMap``).

        Raises:
            ConfigError: the rig is an RGB-D rig (nothing to rectify).
        """
        if self.kind != "stereo":
            raise ConfigError("an RGB-D rig has no stereo rectification; use a stereo rig "
                              "file with a stereo source")
        r = self.rectification
        size = (self.width, self.height)
        maps = []
        for cam, rect, proj in ((self.left, r.R1, r.P1), (self.right, r.R2, r.P2)):
            maps.append(cv2.initUndistortRectifyMap(cam.K, cam.D, rect, proj, size,
                                                    cv2.CV_16SC2))
        return RectifyMaps(left=tuple(maps[0]), right=tuple(maps[1]), size=size)

    def check_image_size(self, width: int, height: int, what: str) -> None:
        """Raise InputError unless ``what``'s (width, height) is the rig's image size."""
        if (int(width), int(height)) != (self.width, self.height):
            raise InputError(f"{what} gives {width}x{height} images but the rig was "
                             f"calibrated at {self.width}x{self.height}; set the camera to "
                             f"that resolution or recalibrate with edge-calibrate")

    def to_dict(self) -> dict[str, Any]:
        """The YAML mapping of BRIEF §9 (plain lists and floats)."""
        out: dict[str, Any] = {"image_size": [self.width, self.height]}
        if self.kind == "stereo":
            out["left"] = self.left.to_dict()
            out["right"] = self.right.to_dict()
            out["R"] = _plain(self.R)
            out["T"] = _plain(self.T)
            out["rectification"] = self.rectification.to_dict()
        else:
            out["depth"] = self.depth.to_dict()
            out["baseline"] = float(self.baseline)
        if self.roll is not None:
            out["roll"] = float(self.roll)
        if self.road is not None:
            out["road"] = {"a0": float(self.road.a0), "a1": float(self.road.a1)}
        out.update(_plain(dict(self.extra)))
        return out


# ----------------------------------------------------------------------------- read / write


def _camera(data: Mapping[str, Any], key: str, source: str) -> CameraCalibration:
    sec = _section(data, key, source, "stereo")
    K = _matrix(_require(sec, "K", f"{key}.", source, "stereo"), (3, 3), f"{key}.K", source)
    D = _vector(_require(sec, "D", f"{key}.", source, "stereo"), f"{key}.D", source)
    if D.size not in _D_LENGTHS:
        raise ConfigError(f"{source}: {key}.D has {D.size} coefficients; OpenCV takes 4, 5, "
                          f"8, 12 or 14")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ConfigError(f"{source}: {key}.K has focal lengths {K[0, 0]}, {K[1, 1]}; both "
                          f"must be > 0 pixels")
    return CameraCalibration(K=K, D=D)


def rig_from_dict(data: Any, *, source: str = "rig") -> Rig:
    """Validate a rig mapping (the parsed YAML) and build a :class:`Rig`.

    Args:
        data: mapping with the keys of BRIEF §9.
        source: name used in messages (the file path).

    Raises:
        ConfigError: a missing key, a wrong shape, a non-finite or
            implausible value (a baseline over 2 m suggests millimetres).
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: a rig file is a YAML mapping (image_size, left, right, "
                          f"...), got {type(data).__name__}")
    kind = "rgbd" if "depth" in data else "stereo"
    size = _require(data, "image_size", "", source, kind)
    if (not isinstance(size, (list, tuple)) or len(size) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size)):
        raise ConfigError(f"{source}: image_size must be [width, height] in pixels, got "
                          f"{size!r}")
    image_size = (int(size[0]), int(size[1]))
    roll = None
    if data.get("roll") is not None:
        roll = _number(data["roll"], "roll", source)
        if abs(roll) > math.pi / 4:
            raise ConfigError(f"{source}: roll={roll} rad is over 45 deg; roll is in radians "
                              f"(BRIEF §9), e.g. 0.02 for 1.1 deg")
    road = None
    if data.get("road") is not None:
        sec = data["road"]
        if not isinstance(sec, Mapping):
            raise ConfigError(f"{source}: road must be a mapping {{a0, a1}}, got {sec!r}")
        road = RoadModel(a0=_number(_require(sec, "a0", "road.", source, kind), "road.a0",
                                    source),
                         a1=_number(_require(sec, "a1", "road.", source, kind), "road.a1",
                                    source))
    extra = {k: v for k, v in data.items() if k not in _KNOWN_KEYS}

    if kind == "rgbd":
        sec = _section(data, "depth", source, kind)
        K = _matrix(_require(sec, "K", "depth.", source, kind), (3, 3), "depth.K", source)
        scale = _number(_require(sec, "scale", "depth.", source, kind), "depth.scale", source)
        if scale <= 0:
            raise ConfigError(f"{source}: depth.scale={scale} must be > 0 metres per count "
                              f"(0.001 for millimetres)")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ConfigError(f"{source}: depth.K has focal lengths {K[0, 0]}, {K[1, 1]}; "
                              f"both must be > 0 pixels")
        baseline = _number(_require(data, "baseline", "", source, kind), "baseline", source)
        _check_baseline(baseline, "baseline", source)
        return Rig(image_size=image_size, depth=DepthCalibration(K=K, scale=scale),
                   baseline=baseline, roll=roll, road=road, extra=extra)

    for key in _STEREO_KEYS:
        _require(data, key, "", source, kind)
    left = _camera(data, "left", source)
    right = _camera(data, "right", source)
    R = _matrix(data["R"], (3, 3), "R", source)
    T = _matrix(data["T"], (3,), "T", source)
    sec = _section(data, "rectification", source, kind)
    shapes = {"R1": (3, 3), "R2": (3, 3), "P1": (3, 4), "P2": (3, 4), "Q": (4, 4)}
    rect = Rectification(**{
        k: _matrix(_require(sec, k, "rectification.", source, kind), shape,
                   f"rectification.{k}", source)
        for k, shape in shapes.items()})
    if abs(rect.P2[1, 3]) > abs(rect.P2[0, 3]):
        raise ConfigError(f"{source}: rectification.P2 describes a vertical stereo rig; only "
                          f"horizontal (side-by-side) rigs are supported")
    if rect.P1[0, 0] <= 0 or rect.P1[1, 1] <= 0:
        raise ConfigError(f"{source}: rectification.P1 has focal lengths {rect.P1[0, 0]}, "
                          f"{rect.P1[1, 1]}; both must be > 0 pixels")
    baseline = float(np.linalg.norm(T))
    _check_baseline(baseline, "|T|", source)
    if data.get("baseline") is not None:
        given = _number(data["baseline"], "baseline", source)
        if abs(given - baseline) > 1e-3 * max(baseline, 1e-9) + 1e-6:
            raise ConfigError(f"{source}: baseline={given} m disagrees with |T|={baseline:.6g} "
                              f"m; remove baseline (stereo rigs derive it from T)")
    return Rig(image_size=image_size, left=left, right=right, R=R, T=T, rectification=rect,
               baseline=baseline, roll=roll, road=road, extra=extra)


def _check_baseline(value: float, key: str, source: str) -> None:
    if not value > 0:
        raise ConfigError(f"{source}: {key}={value} must be > 0 metres")
    if value > MAX_BASELINE_M:
        raise ConfigError(f"{source}: {key}={value:g} m is implausible for a robot camera; "
                          f"the rig file is in metres (BRIEF §9), divide millimetres by 1000")


def load_rig(path: str | os.PathLike[str]) -> Rig:
    """Read and validate a rig file.

    Raises:
        InputError: the file is missing or unreadable.
        ConfigError: it is not YAML or not a valid rig (the message names the key).
    """
    p = Path(path).expanduser()
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"rig file {p} does not exist; write one with edge-calibrate or "
                         f"drop --rig to use the source's defaults") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read rig file {p} ({exc}); check its permissions") from None
    if text.lstrip().startswith("%YAML:1.0"):
        raise ConfigError(f"{p} is an OpenCV FileStorage file; rig files are plain YAML with "
                          f"nested lists (BRIEF §9), as written by edge-calibrate")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" at line {where.line + 1}" if where is not None else ""
        raise ConfigError(f"{p} is not valid YAML{at}; fix the syntax or rewrite it with "
                          f"edge-calibrate") from None
    return rig_from_dict(data, source=str(p))


def save_rig(rig: Rig, path: str | os.PathLike[str]) -> Path:
    """Write ``rig`` to ``path`` as YAML, atomically; returns the path.

    The rig is validated first (as :func:`load_rig` would), and the file
    reads back to the same values (float64 round trip is exact: PyYAML
    writes ``repr`` of each float).

    Raises:
        ConfigError: the rig would not load back (bad shape or value).
    """
    rig_from_dict(rig.to_dict(), source="rig to save")
    text = ("# dfm-edge rig file (BRIEF §9): metres and radians\n"
            + yaml.safe_dump(rig.to_dict(), sort_keys=False, default_flow_style=None))
    return write_text_atomic(path, text)
