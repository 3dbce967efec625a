"""The GMRP reader (folders or the flat ``sampleN_*.png`` naming of the brief's samples)
and the synthetic layout written by ``edge-synth`` (numpy + OpenCV, no torch).

Layouts, units and the default crop: see :mod:`edge.data.readers`.

Tested by ``tests/data/test_readers.py``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from edge._kernels import kernels
from edge.data.frame import CameraPose, Crop, Frame, FrameTruth
from edge.data.readers.base import (
    FrameDataset,
    _check_root,
    _read_label,
    _read_rgb,
    _read_u16,
    _stems,
)
from edge.data.recording import read_camera
from edge.errors import InputError

__all__ = ["GMRP_BASELINE", "GMRP_CROP", "GMRP_FOCAL", "GMRPDataset", "SyntheticDataset"]

GMRP_FOCAL = 1367.665            # pixels
GMRP_BASELINE = 0.0550871        # metres
GMRP_CROP = (0, 690, 180, 1100)  # rows y0:y1, columns x0:x1


# ----------------------------------------------------------------------------- GMRP


class GMRPDataset(FrameDataset):
    """GMRP RGB-D frames (folder or flat ``sampleN_*`` naming), cropped by default.

    Args:
        root: dataset folder.
        crop: (y0, y1, x0, x1) kept rows and columns, or None for the full
            frame. Default: rows 0:690, columns 180:1100.
        focal: focal length, pixels (fx = fy).
        baseline: metres.
        max_depth_mm: depths above this are invalid.
        principal_point: (cx, cy) of the uncropped image, pixels; default
            the image centre ((W - 1) / 2, (H - 1) / 2).
    """

    layout = "gmrp"

    def __init__(self, root: str | os.PathLike[str], *,
                 crop: tuple[int, int, int, int] | None = GMRP_CROP,
                 focal: float = GMRP_FOCAL, baseline: float = GMRP_BASELINE,
                 max_depth_mm: int = 10000,
                 principal_point: tuple[float, float] | None = None) -> None:
        base = _check_root(root)
        self.camera: Any = None
        self.sensor: str | None = None
        cam = read_camera(base)
        if cam is not None:              # a recorded dataset (edge-run --record, edge-label)
            c = cam["intrinsics"]
            self.camera = kernels.Intrinsics(float(c["fx"]), float(c["fy"]), float(c["cx"]),
                                             float(c["cy"]), float(c["baseline"]))
            self.sensor = cam.get("sensor")
            if crop is GMRP_CROP:
                crop = tuple(cam["crop"]) if cam.get("crop") else None
            max_depth_mm = 65535          # written depths are valid up to the PNG's range
        self.crop = tuple(int(c) for c in crop) if crop is not None else None
        if self.crop is not None and not (len(self.crop) == 4 and 0 <= self.crop[0] < self.crop[1]
                                          and 0 <= self.crop[2] < self.crop[3]):
            raise InputError(f"crop={crop!r} must be (y0, y1, x0, x1) with y0 < y1 and x0 < x1")
        self.focal, self.baseline, self.max_depth_mm = float(focal), float(baseline), max_depth_mm
        self.principal_point = principal_point
        self._files: dict[str, dict[str, Path]] = {}
        rgb, depth = _stems(base / "rgb"), _stems(base / "depth_u16")
        if rgb or depth:
            labels = _stems(base / "label")
            for stem in sorted(set(rgb) & set(depth)):
                self._files[stem] = {"rgb": rgb[stem], "depth": depth[stem]}
                if stem in labels:
                    self._files[stem]["label"] = labels[stem]
        else:
            pattern = re.compile(r"^(?P<stem>.+)_(?P<kind>rgb|depth_u16|label)$")
            found: dict[str, dict[str, Path]] = {}
            for stem, path in _stems(base).items():
                m = pattern.match(stem)
                if m:
                    kind = {"rgb": "rgb", "depth_u16": "depth", "label": "label"}[m["kind"]]
                    found.setdefault(m["stem"], {})[kind] = path
            self._files = {k: v for k, v in sorted(found.items()) if "rgb" in v and "depth" in v}
        self._right = _stems(base / "right")
        self._weak = _stems(base / "weak")
        super().__init__(base, list(self._files))

    def _expected(self) -> str:
        return ("expected rgb/ and depth_u16/ with matching file names, or "
                "<name>_rgb.png with <name>_depth_u16.png")

    def intrinsics_for(self, height: int, width: int) -> Any:
        """Intrinsics of a (height, width) frame after this reader's crop (a recorded
        dataset's ``camera.json`` gives those of the uncropped frame)."""
        cx, cy = self.principal_point or ((width - 1) / 2.0, (height - 1) / 2.0)
        intr = self.camera or kernels.Intrinsics(self.focal, self.focal, cx, cy, self.baseline)
        if self.crop is not None:
            intr = intr.cropped(self.crop[2], self.crop[0])
        return intr

    def _apply_crop(self, arr: np.ndarray, path: Path) -> np.ndarray:
        if self.crop is None:
            return arr
        y0, y1, x0, x1 = self.crop
        if y1 > arr.shape[0] or x1 > arr.shape[1]:
            raise InputError(f"crop rows {y0}:{y1}, cols {x0}:{x1} exceeds {path} "
                             f"({arr.shape[0]}x{arr.shape[1]}); pass a smaller crop or crop=None")
        return np.ascontiguousarray(arr[y0:y1, x0:x1])

    def _depth_metres(self, raw: np.ndarray) -> np.ndarray:
        ok = (raw > 0) & (raw <= self.max_depth_mm)
        return np.where(ok, raw.astype(np.float32) * np.float32(1e-3), np.float32(0.0))

    def _load(self, name: str) -> Frame:
        files = self._files[name]
        rgb = _read_rgb(files["rgb"])
        raw = _read_u16(files["depth"])
        if raw.shape != rgb.shape[:2]:
            raise InputError(f"{files['depth']} is {raw.shape}, its RGB image is "
                             f"{rgb.shape[:2]}; both must have the same size")
        intr = self.intrinsics_for(*rgb.shape[:2])
        depth = self._apply_crop(self._depth_metres(raw), files["depth"])
        label = self._apply_crop(_read_label(files["label"]), files["label"]) \
            if "label" in files else None
        crop = Crop(*self.crop, *rgb.shape[:2]) if self.crop is not None else None
        right = weak = None
        if name in self._right:
            right = self._apply_crop(_read_rgb(self._right[name]), self._right[name])
        if name in self._weak:
            weak = self._apply_crop(_read_label(self._weak[name]), self._weak[name])
        return Frame(name=name, rgb=self._apply_crop(rgb, files["rgb"]), intrinsics=intr,
                     depth=depth, disparity=kernels.depth_to_disparity(depth, intr),
                     label=label, crop=crop, right=right, weak=weak)


# ----------------------------------------------------------------------------- synthetic


class SyntheticDataset(GMRPDataset):
    """A dataset written by ``edge-synth``: GMRP folders, ``right/`` and ``truth.json``."""

    layout = "synthetic"

    def __init__(self, root: str | os.PathLike[str]) -> None:
        base = _check_root(root)
        truth_path = base / "truth.json"
        try:
            self.truth = json.loads(truth_path.read_text(encoding="utf-8"))
            intr = self.truth["intrinsics"]
            self.intrinsics = kernels.Intrinsics(intr["fx"], intr["fy"], intr["cx"], intr["cy"],
                                                 intr["baseline"])
            self._frames = {f["name"]: f for f in self.truth["frames"]}
        except OSError as exc:
            raise InputError(f"cannot read {truth_path} ({exc.strerror}); regenerate the "
                             "dataset with edge-synth") from None
        except (ValueError, KeyError, TypeError) as exc:
            raise InputError(f"{truth_path} is not an edge-synth truth file ({exc}); "
                             "regenerate the dataset with edge-synth") from None
        super().__init__(base, crop=None, focal=self.intrinsics.fx,
                         baseline=self.intrinsics.baseline, max_depth_mm=65535)

    def _expected(self) -> str:
        return "expected rgb/, depth_u16/, label/, right/ and truth.json written by edge-synth"

    def intrinsics_for(self, height: int, width: int) -> Any:
        return self.intrinsics

    def _load(self, name: str) -> Frame:
        frame = super()._load(name)
        entry = self._frames.get(name)
        extra: dict[str, Any] = {}
        if entry is not None:
            extra["truth"] = FrameTruth(roll=float(entry["roll"]),
                                        coeffs=(float(entry["coeffs"][0]),
                                                float(entry["coeffs"][1])),
                                        pose=CameraPose(**entry["pose"]))
            extra["timestamp"] = entry.get("timestamp")
        return dataclasses.replace(frame, **extra)      # re-validates the shapes
