"""The frame record every reader, generator and pipeline stage exchanges.

Array conventions (BRIEF §9): images are left-camera, RGB order, uint8;
depth is metres and disparity pixels, both float32 with 0 = invalid; labels
are GMRP classes 0 background, 1 drivable area, 2 road anomaly, 255 void.
All arrays of one frame share the same (H, W).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from edge.errors import InputError

if TYPE_CHECKING:  # pragma: no cover - typing only
    from kernels.camera import Intrinsics

__all__ = ["CameraPose", "Crop", "Frame", "FrameTruth"]


@dataclass(frozen=True)
class CameraPose:
    """Pose of the left camera of a synthetic rig in the world frame.

    The world frame is right-handed: x to the right of the road, y along the
    road (forward), z up; the ground plane is z = 0.

    Attributes:
        x: lateral position, metres.
        y: position along the road, metres.
        height: height of the optical centre above the ground, metres.
        yaw: heading about the world z axis, radians (0 = looking along +y).
        pitch: downward tilt of the optical axis, radians (> 0 looks down).
        roll: rotation about the optical axis, radians; chosen so that it
            equals the image-space roll angle theta of the DT road model.
    """

    x: float
    y: float
    height: float
    yaw: float
    pitch: float
    roll: float

    def rotation(self) -> np.ndarray:
        """(3, 3) camera-to-world rotation; its columns are the camera axes
        (x right, y down, z forward) in world coordinates.

        Order: yaw about the world z axis, then pitch about the camera x
        axis (> 0 looks down), then roll about the optical axis.
        """
        level = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        yaw = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        pitch = np.array([[1.0, 0.0, 0.0], [0.0, cp, sp], [0.0, -sp, cp]])
        cr, sr = math.cos(self.roll), math.sin(self.roll)
        roll = np.array([[cr, sr, 0.0], [-sr, cr, 0.0], [0.0, 0.0, 1.0]])
        return yaw @ level @ pitch @ roll


@dataclass(frozen=True)
class FrameTruth:
    """Exact ground truth of a synthetic frame.

    Attributes:
        roll: theta of BRIEF §5, radians.
        coeffs: (a0, a1) of the road model ``d = a0 + a1 (v cos(theta) - u sin(theta))``;
            a0 in pixels, a1 in pixels per pixel. Exact for the planar road.
        pose: the camera pose that produced the frame.
    """

    roll: float
    coeffs: tuple[float, float]
    pose: CameraPose


@dataclass(frozen=True)
class Crop:
    """Where a frame lies in the image its source read (a reader's side crop).

    Attributes:
        y0, y1, x0, x1: kept rows ``y0:y1`` and columns ``x0:x1``, pixels.
        height, width: size of the image as read (the uncropped frame), pixels.
    """

    y0: int
    y1: int
    x0: int
    x1: int
    height: int
    width: int

    def to_dict(self) -> dict[str, int]:
        return {"rows": [self.y0, self.y1], "cols": [self.x0, self.x1],
                "size": [self.width, self.height]}


@dataclass
class Frame:
    """One camera frame with whatever geometry its source provides.

    Attributes:
        name: stem used for output files (``um_000000``, ``sample1``).
        rgb: (H, W, 3) uint8, RGB order, left image.
        intrinsics: ``kernels.Intrinsics`` of the (cropped) left image.
        right: (H, W, 3) uint8 RGB right image of a rectified pair, or None.
        depth: (H, W) float32 metres, 0 = invalid, or None.
        disparity: (H, W) float32 pixels, 0 = invalid, or None.
        label: (H, W) uint8 0/1/2, 255 = void, or None.
        timestamp: seconds (source clock), or None.
        truth: exact ground truth (synthetic frames only), or None.
        crop: where the frame lies in the image as read (a reader's side
            crop; the intrinsics are the cropped ones), or None (not cropped).
        weak: (H, W) uint8 weak labels 0/1/2, 255 = none (``edge-label``'s
            ``weak/``: the geometry's class where ``label`` abstains), or None.
    """

    name: str
    rgb: np.ndarray
    intrinsics: Intrinsics
    right: np.ndarray | None = None
    depth: np.ndarray | None = None
    disparity: np.ndarray | None = None
    label: np.ndarray | None = None
    timestamp: float | None = None
    truth: FrameTruth | None = None
    crop: Crop | None = None
    weak: np.ndarray | None = None

    def __post_init__(self) -> None:
        rgb = self.rgb
        if not (isinstance(rgb, np.ndarray) and rgb.ndim == 3 and rgb.shape[2] == 3
                and rgb.dtype == np.uint8):
            raise InputError(
                f"frame {self.name!r}: rgb must be (H, W, 3) uint8, got "
                f"{getattr(rgb, 'shape', None)} {getattr(rgb, 'dtype', type(rgb).__name__)}"
            )
        hw = rgb.shape[:2]
        checks = (("right", np.uint8, 3), ("depth", np.float32, 2),
                  ("disparity", np.float32, 2), ("label", np.uint8, 2),
                  ("weak", np.uint8, 2))
        for field, dtype, ndim in checks:
            arr = getattr(self, field)
            if arr is None:
                continue
            if arr.dtype != dtype or arr.ndim != ndim or arr.shape[:2] != hw:
                want = f"{hw + (3,) if ndim == 3 else hw} {np.dtype(dtype).name}"
                raise InputError(
                    f"frame {self.name!r}: {field} must be {want} like rgb, got "
                    f"{arr.shape} {arr.dtype}"
                )

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the frame."""
        return int(self.rgb.shape[0]), int(self.rgb.shape[1])
