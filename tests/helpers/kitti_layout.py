"""Write synthetic frames as a KITTI road dataset (image_2, gt_image_2, calib, depth_u16)."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from edge.data.synthetic import SceneConfig, render_scene
from tests.helpers.metrics_reference import kitti_calib_text


def write_kitti_from_synthetic(root: Path, count: int, seed: int, *, height: int,
                               width: int) -> Path:
    """``root/training/...`` with ``um_00000k`` frames rendered with no roll or yaw.

    GT: road (label 1) magenta, other classes red, no void; disparity as
    ``depth_u16`` (mm) beside ``image_2``; ``Tr_cam_to_road`` from the
    camera's height and pitch (road frame: x right, y down, z ahead).
    """
    split = root / "training"
    for sub in ("image_2", "gt_image_2", "calib", "depth_u16"):
        (split / sub).mkdir(parents=True, exist_ok=True)
    cfg = SceneConfig(height=height, width=width, max_roll=0.0, max_yaw=0.0)
    for k in range(count):
        frame = render_scene(cfg, seed + k, right=False)
        name = f"um_{k:06d}"
        cv2.imwrite(str(split / "image_2" / f"{name}.png"),
                    cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
        gt = np.zeros(frame.label.shape + (3,), np.uint8)
        gt[..., 2] = 255                                   # red: not road
        gt[frame.label == 1, 0] = 255                      # + blue = magenta: road
        cv2.imwrite(str(split / "gt_image_2" / f"um_road_{k:06d}.png"), gt)
        depth_mm = np.clip(np.rint(frame.depth * 1000.0), 0, 65535).astype(np.uint16)
        cv2.imwrite(str(split / "depth_u16" / f"{name}.png"), depth_mm)
        intr, pose = frame.intrinsics, frame.truth.pose
        p2 = np.array([[intr.fx, 0.0, intr.cx, 0.0], [0.0, intr.fy, intr.cy, 0.0],
                       [0.0, 0.0, 1.0, 0.0]])
        c, s = math.cos(pose.pitch), math.sin(pose.pitch)
        rot = np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])  # camera -> road axes
        road = np.hstack([rot, [[0.0], [-pose.height], [0.0]]])
        text = kitti_calib_text(p2, road)
        # P3 carries the synthetic rig's baseline (the readers take it from P2 - P3)
        p3 = p2.copy()
        p3[0, 3] = -intr.fx * intr.baseline
        lines = [ln if not ln.startswith("P3:") else
                 "P3: " + " ".join(f"{v:.12e}" for v in p3.ravel()) for ln in text.splitlines()]
        (split / "calib" / f"{name}.txt").write_text("\n".join(lines) + "\n")
    return root
