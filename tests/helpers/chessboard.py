"""Synthetic chessboard stereo pairs seen by a known rig (the reference of the stereo tests).

A planar chessboard is placed at random poses in front of a stereo rig of
known intrinsics ``K1, D1, K2, D2`` and extrinsics ``R, T`` (OpenCV's
convention: a point ``X`` in left-camera coordinates is ``R X + T`` in the
right camera's; metres). Each image is ray-traced per pixel, sharing only
OpenCV's distortion model with the code under test: the pixel centre is undistorted to a
normalised ray (``cv2.undistortPoints`` iterated to convergence at the
pixel centres, interpolated to the supersampled grid), the ray is
intersected with the board plane (the inverse of the plane homography
``[r1 r2 t]``) and the board texture is sampled there. Images are rendered
at 3x supersampling and area-averaged down, so square edges are
anti-aliased and corner positions unbiased; grey-level noise is added.

Board coordinates: the first inner corner is the origin, x along the
``cols`` inner corners, y along the ``rows``, z = 0 on the board (metres),
the same object points ``calibration.stereo.BoardSpec`` uses.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import cv2
import numpy as np

__all__ = ["BOARD", "SyntheticRig", "angle_deg", "default_rig", "render_pair", "session_pairs",
           "write_pairs"]

_SUPERSAMPLE = 3
_TEXELS = 24          # texture pixels per square
_BLACK, _WHITE, _BACKGROUND = 35.0, 215.0, 120.0


@dataclasses.dataclass(frozen=True)
class SyntheticRig:
    """A stereo rig with exact parameters.

    Attributes:
        size: (width, height) of both cameras, pixels.
        K1, K2: (3, 3) float64 camera matrices, pixels.
        D1, D2: (5,) float64 distortion (k1, k2, p1, p2, k3).
        R: (3, 3) rotation left -> right camera.
        T: (3,) translation left -> right camera, metres (baseline = |T|).
    """

    size: tuple[int, int]
    K1: np.ndarray
    D1: np.ndarray
    K2: np.ndarray
    D2: np.ndarray
    R: np.ndarray
    T: np.ndarray

    @property
    def baseline(self) -> float:
        return float(np.linalg.norm(self.T))


def default_rig(width: int = 640, height: int = 480) -> SyntheticRig:
    """A 0.12 m rig, slightly verged and rolled, with mild barrel distortion.

    The camera matrices are those of a 640x480 camera scaled to ``width``
    (and ``height`` by the same factor).
    """
    s = width / 640.0
    scale = np.diag([s, s, 1.0])
    K1 = scale @ np.array([[520.0, 0.0, 322.5], [0.0, 518.0, 238.0], [0.0, 0.0, 1.0]])
    K2 = scale @ np.array([[515.0, 0.0, 317.0], [0.0, 514.0, 243.5], [0.0, 0.0, 1.0]])
    D1 = np.array([-0.06, 0.015, 0.0005, -0.0003, 0.0])
    D2 = np.array([-0.05, 0.012, -0.0004, 0.0002, 0.0])
    R, _ = cv2.Rodrigues(np.array([0.004, -0.012, 0.003]))
    T = np.array([-0.1199, 0.0012, 0.0020])
    T = T * (0.12 / np.linalg.norm(T))
    return SyntheticRig((width, height), K1, D1, K2, D2, R, T)


def _texture(cols: int, rows: int) -> np.ndarray:
    """(rows + 3) x (cols + 3) squares: the (cols + 1) x (rows + 1) board and a white margin."""
    squares_x, squares_y = cols + 3, rows + 3
    iy, ix = np.mgrid[0:squares_y * _TEXELS, 0:squares_x * _TEXELS] // _TEXELS
    board = (ix >= 1) & (ix <= cols + 1) & (iy >= 1) & (iy <= rows + 1)
    black = board & ((ix + iy) % 2 == 0)
    return np.where(black, _BLACK, _WHITE).astype(np.float32)


@dataclasses.dataclass
class _Camera:
    rays: np.ndarray          # (Hs, Ws, 3) normalised rays (x, y, 1) of the supersampled grid

    @classmethod
    def build(cls, K: np.ndarray, D: np.ndarray, size: tuple[int, int]) -> _Camera:
        """Rays of the supersampled pixel centres ``(i + 0.5) / s - 0.5``.

        The (smooth) undistortion is computed exactly at the full-resolution
        pixel centres and interpolated bilinearly to the supersampled grid
        (``cv2.resize`` uses that same centre convention); the interpolation
        error is far below 1e-3 px for mild distortion.
        """
        w, h = size
        s = _SUPERSAMPLE
        grid = np.stack(np.meshgrid(np.arange(w, dtype=np.float64),
                                    np.arange(h, dtype=np.float64)), -1).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
        norm = cv2.undistortPoints(grid, K, D, criteria=crit).reshape(h, w, 2)
        fine = cv2.resize(norm, (w * s, h * s), interpolation=cv2.INTER_LINEAR)
        rays = np.concatenate([fine, np.ones((h * s, w * s, 1))], -1)
        return cls(rays)


def _render(cam: _Camera, rot: np.ndarray, t: np.ndarray, cols: int, rows: int, square: float,
            texture: np.ndarray, rng: np.random.Generator, size: tuple[int, int]) -> np.ndarray:
    # board plane: X = rot @ [x, y, 0] + t; homography from board (x, y, 1) to rays
    H = np.column_stack([rot[:, 0], rot[:, 1], t])
    Hinv = np.linalg.inv(H)
    b = cam.rays @ Hinv.T
    with np.errstate(divide="ignore", invalid="ignore"):
        bx, by = b[..., 0] / b[..., 2], b[..., 1] / b[..., 2]
    # depth along the ray must be positive: the plane point is t_ray * ray with t_ray = 1/b_z
    behind = ~(b[..., 2] > 0)
    texel = _TEXELS / square
    tx = ((bx + 2.0 * square) * texel - 0.5).astype(np.float32)
    ty = ((by + 2.0 * square) * texel - 0.5).astype(np.float32)
    tx[behind] = -1e4
    ty[behind] = -1e4
    big = cv2.remap(texture, tx, ty, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                    borderValue=_BACKGROUND)
    img = cv2.resize(big, size, interpolation=cv2.INTER_AREA)
    img = img + rng.normal(0.0, 1.5, img.shape).astype(np.float32)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def _outline(cols: int, rows: int, square: float) -> np.ndarray:
    lo, hi_x, hi_y = -2.0 * square, (cols + 1.0) * square, (rows + 1.0) * square
    return np.array([[lo, lo, 0], [hi_x, lo, 0], [hi_x, hi_y, 0], [lo, hi_y, 0]], np.float64)


def _visible(pts3: np.ndarray, rvec: np.ndarray, t: np.ndarray, K: np.ndarray, D: np.ndarray,
             size: tuple[int, int], margin: float) -> bool:
    cam = (cv2.Rodrigues(rvec)[0] @ pts3.T).T + t
    if np.any(cam[:, 2] < 0.2):
        return False
    uv = cv2.projectPoints(pts3, rvec, t, K, D)[0].reshape(-1, 2)
    w, h = size
    return bool(np.all((uv[:, 0] > margin) & (uv[:, 0] < w - 1 - margin)
                       & (uv[:, 1] > margin) & (uv[:, 1] < h - 1 - margin)))


def render_pair(rig: SyntheticRig, rng: np.random.Generator, *, cols: int = 9, rows: int = 6,
                square: float = 0.03) -> tuple[np.ndarray, np.ndarray]:
    """One (left, right) pair of (H, W, 3) uint8 images of the board at a random pose.

    The pose is redrawn until the board and its white margin are fully inside
    both images (10 px margin).
    """
    texture = _texture(cols, rows)
    cams = _cameras(rig)
    outline = _outline(cols, rows, square)
    centre = np.array([(cols - 1) * square / 2, (rows - 1) * square / 2, 0.0])
    for _ in range(1000):
        angles = rng.uniform([-0.6, -0.6, -0.35], [0.6, 0.6, 0.35])
        rot_b = cv2.Rodrigues(angles)[0]
        pos = rng.uniform([-0.12, -0.1, 0.45], [0.24, 0.1, 0.95])
        t_l = pos - rot_b @ centre
        rvec_l = cv2.Rodrigues(rot_b)[0]
        rot_r = rig.R @ rot_b
        t_r = rig.R @ t_l + rig.T
        rvec_r = cv2.Rodrigues(rot_r)[0]
        if _visible(outline, rvec_l, t_l, rig.K1, rig.D1, rig.size, 10) and \
                _visible(outline, rvec_r, t_r, rig.K2, rig.D2, rig.size, 10):
            left = _render(cams[0], rot_b, t_l, cols, rows, square, texture, rng, rig.size)
            right = _render(cams[1], rot_r, t_r, cols, rows, square, texture, rng, rig.size)
            return (np.repeat(left[..., None], 3, -1), np.repeat(right[..., None], 3, -1))
    raise RuntimeError("no board pose fits both views; use a smaller board or larger images")


_CAMERA_CACHE: dict[int, tuple[_Camera, _Camera]] = {}


def _cameras(rig: SyntheticRig) -> tuple[_Camera, _Camera]:
    key = id(rig)
    if key not in _CAMERA_CACHE:
        _CAMERA_CACHE.clear()
        _CAMERA_CACHE[key] = (_Camera.build(rig.K1, rig.D1, rig.size),
                              _Camera.build(rig.K2, rig.D2, rig.size))
    return _CAMERA_CACHE[key]


def write_pairs(out_dir: str | Path, rig: SyntheticRig, count: int, *, seed: int = 0,
                cols: int = 9, rows: int = 6, square: float = 0.03,
                layout: str = "folders") -> list[str]:
    """Render ``count`` pairs into ``out_dir`` and return their names.

    Args:
        layout: ``"folders"`` (``left/NAME.png`` + ``right/NAME.png``) or
            ``"suffix"`` (``NAME_left.png`` + ``NAME_right.png``).
    """
    out = Path(out_dir)
    rng = np.random.default_rng(seed)
    names = []
    for i in range(count):
        name = f"pair_{i:03d}"
        left, right = render_pair(rig, rng, cols=cols, rows=rows, square=square)
        if layout == "folders":
            paths = (out / "left" / f"{name}.png", out / "right" / f"{name}.png")
        else:
            paths = (out / f"{name}_left.png", out / f"{name}_right.png")
        for path, img in zip(paths, (left, right)):
            path.parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(path), img)
        names.append(name)
    return names


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Rotation angle between two rotation matrices, degrees."""
    c = (np.trace(a.T @ b) - 1.0) / 2.0
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


#: Board of :func:`session_pairs`: 9x6 inner corners, 40 mm squares.
BOARD = (9, 6, 0.04)
_SESSION: dict[str, Path] = {}


def session_pairs(tmp_path_factory) -> Path:
    """12 pairs of :func:`default_rig` (``left/`` + ``right/``), rendered once per session.

    Shared by the library and CLI tests (a fixture imported into two modules
    would be built twice).
    """
    if "pairs" not in _SESSION:
        out = tmp_path_factory.mktemp("chessboard")
        cols, rows, square = BOARD
        write_pairs(out, default_rig(), 12, seed=1, cols=cols, rows=rows, square=square)
        _SESSION["pairs"] = out
    return _SESSION["pairs"]
