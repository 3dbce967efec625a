"""The recorded-dataset layout: GMRP folders plus the camera, written by ``edge-run --record``
and ``edge-label``, read back by :class:`edge.data.readers.GMRPDataset`.

Layout under the root (same stems in every folder):

- ``rgb/<name>.png``: left image (8-bit, written BGR as PNGs are);
- ``depth_u16/<name>.png``: depth, millimetres, 0 invalid (an RGB-D
  camera's depth; for a stereo camera the pipeline's matched disparity
  converted with ``Z = fx B / d``);
- ``right/<name>.png``: the rectified right image (stereo cameras only);
- ``label/<name>.png``: 0 background, 1 drivable area, 2 road anomaly,
  255 ignore (``edge-label``);
- ``confidence/<name>.png``: 8-bit, 255 = sure, 0 = no claim (``edge-label``);
- ``weak/<name>.png``: the geometry's class 0/1/2 where ``label/`` is 255 but
  the geometry still has one (beyond the sure range, near a threshold), 255
  elsewhere (``edge-label``; learnt at ``edge-train --set weak_weight=``);
- ``camera.json``: ``{"format": "dfm-edge-recording", "intrinsics": {fx, fy,
  cx, cy, baseline}, "sensor": "stereo" | "rgbd", "crop": [y0, y1, x0, x1] or
  null}``: the intrinsics of the frames as written and the crop a reader
  should apply (the side columns of an RGB-D camera without depth).

Every file is written atomically (:func:`edge.io.write_image_atomic`); a failed
write (a full disk) raises OSError and leaves no partial file.

Tested by ``tests/data/test_recording.py``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from edge.errors import InputError
from edge.io import write_image_atomic, write_json_atomic

__all__ = ["CAMERA_FILE", "depth_millimetres", "read_camera", "write_camera", "write_sample"]

CAMERA_FILE = "camera.json"


def depth_millimetres(depth: np.ndarray) -> np.ndarray:
    """(H, W) float32 metres (0 invalid) -> uint16 millimetres (0 invalid, > 65.535 m invalid)."""
    mm = np.rint(np.asarray(depth, np.float64) * 1000.0)
    return np.where((mm > 0) & (mm <= 65535), mm, 0).astype(np.uint16)


def write_sample(root: str | os.PathLike[str], name: str, rgb: np.ndarray, *,
                 depth: np.ndarray | None = None, right: np.ndarray | None = None,
                 label: np.ndarray | None = None,
                 confidence: np.ndarray | None = None,
                 weak: np.ndarray | None = None) -> int:
    """Write one frame's files; returns the bytes written.

    Args:
        root: dataset folder (sub-folders created).
        name: file stem.
        rgb: (H, W, 3) uint8 RGB left image.
        depth: (H, W) float32 metres, 0 invalid, or None.
        right: (H, W, 3) uint8 RGB right image, or None.
        label: (H, W) uint8 0/1/2/255, or None.
        confidence: (H, W) uint8, or None.
        weak: (H, W) uint8 0/1/2/255 weak labels, or None.

    Raises:
        OSError: a file cannot be written (nothing partial is left).
    """
    base = Path(root)
    images = [("rgb", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))]
    if depth is not None:
        images.append(("depth_u16", depth_millimetres(depth)))
    if right is not None:
        images.append(("right", cv2.cvtColor(right, cv2.COLOR_RGB2BGR)))
    images += [(sub, np.ascontiguousarray(img, np.uint8))
               for sub, img in (("label", label), ("confidence", confidence), ("weak", weak))
               if img is not None]
    total = 0
    for sub, img in images:
        total += write_image_atomic(base / sub / f"{name}.png", img)
    return total


def write_camera(root: str | os.PathLike[str], intrinsics: Any, sensor: str,
                 crop: tuple[int, int, int, int] | None = None) -> Path:
    """Write ``camera.json`` (the frames' intrinsics, the sensor, the reader's crop)."""
    return write_json_atomic(Path(root) / CAMERA_FILE, {
        "format": "dfm-edge-recording", "version": 1,
        "intrinsics": {"fx": intrinsics.fx, "fy": intrinsics.fy, "cx": intrinsics.cx,
                       "cy": intrinsics.cy, "baseline": intrinsics.baseline},
        "sensor": sensor, "crop": list(crop) if crop is not None else None,
        "units": {"depth_u16": "mm", "baseline": "m", "intrinsics": "px",
                  "label": "0 background, 1 drivable, 2 anomaly, 255 ignore"},
    })


def read_camera(root: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The ``camera.json`` of a recorded dataset, or None when there is none.

    Raises:
        InputError: the file exists but is not a recording's camera file.
    """
    path = Path(root) / CAMERA_FILE
    if not path.is_file():
        return None
    try:
        cam = json.loads(path.read_text(encoding="utf-8"))
        intr = cam["intrinsics"]
        for key in ("fx", "fy", "cx", "cy", "baseline"):
            float(intr[key])
        crop = cam.get("crop")
        if crop is not None and len(crop) != 4:
            raise ValueError(f"crop {crop!r} is not [y0, y1, x0, x1]")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{path} is not a dfm-edge camera file ({exc}); write it again "
                         f"with edge-run --record or edge-label") from None
    return cam
