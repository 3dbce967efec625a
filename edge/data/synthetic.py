"""Synthetic stereo road scenes with exact ground truth (numpy + OpenCV, no torch).

A pinhole stereo rig (rectified, baseline along the camera x axis) looks at
a planar ground (z = 0 in a right-handed world frame: x right, y along the
road, z up) carrying a straight road, GMRP-style road anomalies (boxes,
cylinders, curb stones, potholes) and a textured backdrop standing
``backdrop_distance`` ahead. Both cameras are ray-cast independently and
every surface is textured procedurally *in world coordinates* (a periodic
pink-noise atlas sampled through a distance-dependent mip pyramid), so the
two views agree and OpenCV's StereoSGBM matches them.

Ground truth per frame:

- ``disparity`` = ``fx * B / Z`` of the left camera (plus the configured
  Gaussian noise and invalid holes), ``depth`` = ``fx * B / disparity``;
- ``label``: 1 on the road surface, 2 on anomalies (objects, curb stones,
  pothole floors and walls), 0 elsewhere (off-road ground, backdrop);
- ``truth.roll`` and ``truth.coeffs``: with the ground plane ``n . P = h``
  in camera coordinates (``n`` the unit downward normal, ``h`` the camera
  height) the ground disparity is exactly the plane
  ``d = p0 + pu u + pv v`` with ``pu = B nx / h``,
  ``pv = B ny fx / (fy h)`` and ``p0 = B (nz fx - nx cx - ny (fx/fy) cy) / h``,
  hence BRIEF §5's model ``d = a0 + a1 (v cos(theta) - u sin(theta))`` with
  ``a1 = hypot(pu, pv)``, ``theta = atan2(-pu, pv)`` and ``a0 = p0``. The
  camera roll is applied about the optical axis after the pitch and signed
  so that it equals this theta.

Noise fields are drawn once per generator into a bank twice the frame size
and each frame uses a random window of it (fast; per pixel the noise is
still N(0, sigma^2), only frames of one sequence share the bank).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from edge._kernels import kernels
from edge.data.frame import CameraPose, Frame, FrameTruth
from edge.errors import ConfigError

__all__ = [
    "ANOMALY_KINDS",
    "SceneConfig",
    "render_scene",
    "render_sequence",
    "road_model",
    "write_dataset",
]

ANOMALY_KINDS = ("box", "cylinder", "curb", "pothole")

# surface ids in the rendered id map; objects follow from _FIRST_OBJECT on
_GROUND, _BACKDROP, _FIRST_OBJECT = 0, 1, 2
# texture atlas sections
_TEX_ROAD, _TEX_GRASS, _TEX_BACKDROP, _TEX_OBJECT = 0, 1, 2, 3
_TEX_SIZE = 512          # texels per section side (periodic)
_TEX_LEVELS = 6          # mip levels
_LIGHT = np.array([-0.35, -0.45, 0.82]) / np.linalg.norm([-0.35, -0.45, 0.82])


@dataclass(frozen=True)
class SceneConfig:
    """Parameters of the synthetic scenes (ranges are sampled uniformly per scene).

    Attributes:
        height: image rows.
        width: image columns.
        focal_scale: ``fx = fy = focal_scale * width`` pixels (0.75: 67 deg HFOV).
        baseline: stereo baseline, metres.
        camera_height: (min, max) optical-centre height above the ground, metres.
        pitch: (min, max) downward tilt of the optical axis, radians.
        max_roll: rolls are drawn from [-max_roll, max_roll], radians.
        max_yaw: headings are drawn from [-max_yaw, max_yaw], radians.
        road_width: (min, max) road width, metres.
        backdrop_distance: distance of the backdrop wall ahead of the camera,
            metres; kept under GMRP's 10 m depth cap so GMRP-layout readers
            keep it.
        anomalies: (min, max) number of anomalies per scene.
        anomaly_distance: (min, max) distance ahead of the camera at which
            single scenes place anomalies, metres (sequences lay them out
            along the road instead); the max must stay below
            ``backdrop_distance``.
        anomaly_kinds: kinds to draw from (subset of ``ANOMALY_KINDS``).
        max_anomaly_fraction: an anomaly is only placed while the union of
            the placed anomalies' silhouettes stays under this fraction of
            the frame (so label 2 covers at most this fraction).
        disparity_noise: std of the Gaussian noise added to the disparity, pixels.
        invalid_fraction: fraction of pixels set invalid (0) in blob-shaped holes.
        image_noise: std of the Gaussian noise of the RGB images, grey levels.
        texel: texture resolution, metres per texel.
        fps: frame rate of sequences, Hz.
        speed: forward speed of sequences, metres per second.
    """

    height: int = 320
    width: int = 480
    focal_scale: float = 0.75
    baseline: float = 0.12
    camera_height: tuple[float, float] = (0.4, 1.2)
    pitch: tuple[float, float] = (0.06, 0.16)
    max_roll: float = math.radians(5.0)
    max_yaw: float = 0.1
    road_width: tuple[float, float] = (2.5, 5.0)
    backdrop_distance: float = 9.5
    anomalies: tuple[int, int] = (1, 5)
    anomaly_distance: tuple[float, float] = (1.2, 7.6)
    anomaly_kinds: tuple[str, ...] = ANOMALY_KINDS
    max_anomaly_fraction: float = 0.2
    disparity_noise: float = 0.5
    invalid_fraction: float = 0.2
    image_noise: float = 2.0
    texel: float = 0.01
    fps: float = 10.0
    speed: float = 1.0

    def __post_init__(self) -> None:
        if self.height < 8 or self.width < 8:
            raise ConfigError(
                f"SceneConfig height={self.height}, width={self.width}: both must be >= 8"
            )
        for name in ("focal_scale", "baseline", "backdrop_distance", "texel", "fps"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"SceneConfig {name}={getattr(self, name)!r} must be > 0")
        for name in ("camera_height", "pitch", "road_width", "anomalies", "anomaly_distance"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ConfigError(f"SceneConfig {name}=({lo}, {hi}): min exceeds max")
        if not (0.0 < self.anomaly_distance[0]
                and self.anomaly_distance[1] < self.backdrop_distance):
            raise ConfigError(f"SceneConfig anomaly_distance={self.anomaly_distance}: must lie "
                              f"in (0, backdrop_distance={self.backdrop_distance}) metres")
        if not 0.05 <= self.camera_height[0]:
            raise ConfigError(f"SceneConfig camera_height={self.camera_height}: must be >= 0.05 m")
        if not 0.0 <= self.invalid_fraction < 1.0:
            raise ConfigError(
                f"SceneConfig invalid_fraction={self.invalid_fraction}: use a value in [0, 1)"
            )
        bad = [k for k in self.anomaly_kinds if k not in ANOMALY_KINDS]
        if bad:
            raise ConfigError(
                f"SceneConfig anomaly_kinds {bad} unknown; choose from {list(ANOMALY_KINDS)}"
            )
        if self.anomalies[1] > 0 and not self.anomaly_kinds:
            raise ConfigError("SceneConfig anomaly_kinds is empty but anomalies > 0")
        if self.disparity_noise < 0 or self.image_noise < 0:
            raise ConfigError("SceneConfig disparity_noise and image_noise must be >= 0")

    @property
    def intrinsics(self) -> Any:
        """``kernels.Intrinsics`` of the left camera (principal point at the image centre)."""
        f = self.focal_scale * self.width
        return kernels.Intrinsics(f, f, (self.width - 1) / 2.0, (self.height - 1) / 2.0,
                                  self.baseline)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict (tuples as lists) that :meth:`from_dict` reads back."""
        return {k: list(v) if isinstance(v, tuple) else v
                for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> SceneConfig:
        """Build a config from a (partial) dict; unknown keys raise ConfigError."""
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - set(fields))
        if unknown:
            raise ConfigError(
                f"unknown SceneConfig key(s) {unknown}; valid keys: {sorted(fields)}"
            )
        kwargs: dict[str, Any] = {}
        for key, value in values.items():
            default = getattr(cls, key)
            if isinstance(default, tuple):
                if not isinstance(value, (list, tuple)) or len(value) != len(default) and \
                        key != "anomaly_kinds":
                    raise ConfigError(f"SceneConfig {key}={value!r} must be a list like "
                                      f"{list(default)}")
                value = tuple(value)
            elif isinstance(default, bool) or isinstance(value, bool):
                raise ConfigError(f"SceneConfig {key}={value!r}: expected a number")
            elif isinstance(default, int):
                if not isinstance(value, int):
                    raise ConfigError(f"SceneConfig {key}={value!r} must be an integer")
            elif isinstance(default, float):
                if not isinstance(value, (int, float)):
                    raise ConfigError(f"SceneConfig {key}={value!r} must be a number")
                value = float(value)
            kwargs[key] = value
        return cls(**kwargs)


def road_model(pose: CameraPose, intrinsics: Any) -> tuple[float, tuple[float, float]]:
    """Exact (theta, (a0, a1)) of the ground-plane disparity for a camera pose.

    Args:
        pose: camera pose (height > 0 above the ground z = 0).
        intrinsics: ``kernels.Intrinsics`` of the left camera.

    Returns:
        theta in radians and (a0 pixels, a1 pixels per pixel) such that the
        ground disparity is ``a0 + a1 (v cos(theta) - u sin(theta))``.
    """
    rot = pose.rotation()
    n = -(rot.T @ np.array([0.0, 0.0, 1.0]))           # downward normal, camera frame
    k = intrinsics.baseline / pose.height
    fx, fy, cx, cy = intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy
    pu = k * n[0]
    pv = k * n[1] * fx / fy
    p0 = k * (n[2] * fx - n[0] * cx - n[1] * (fx / fy) * cy)
    return math.atan2(-pu, pv), (float(p0), float(math.hypot(pu, pv)))


# ----------------------------------------------------------------------------- geometry


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class _Object:
    """A scene primitive: box / curb (oriented box), cylinder, pothole (sunken box).

    ``center`` is the footprint centre on the ground, ``size`` the full
    extents along the local x, y, z axes (for a cylinder: diameter,
    diameter, height; for a pothole z is the depth below the ground).
    """

    kind: str
    center: tuple[float, float]
    size: tuple[float, float, float]
    yaw: float
    albedo: tuple[float, float, float]
    tex_offset: tuple[float, float]

    def corners(self) -> np.ndarray:
        """(8, 3) world corners of the bounding box."""
        sx, sy, sz = self.size
        z0, z1 = (-sz, 0.0) if self.kind == "pothole" else (0.0, sz)
        local = np.array([[x, y, z] for x in (-sx / 2, sx / 2) for y in (-sy / 2, sy / 2)
                          for z in (z0, z1)])
        rot = _rot_z(self.yaw)
        return local @ rot.T + np.array([self.center[0], self.center[1], 0.0])

    def intersect(self, origin: np.ndarray, ray: tuple[np.ndarray, ...]
                  ) -> tuple[np.ndarray, np.ndarray]:
        """Ray parameter of the first hit (inf = miss) and the hit face code.

        Face codes: 0/1/2 = face normal along local x/y/z (box, pothole
        walls/floor); 3 = cylinder side, 4 = cylinder top.
        """
        rx, ry, rz = ray
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        ox, oy = origin[0] - self.center[0], origin[1] - self.center[1]
        lox, loy = c * ox + s * oy, -s * ox + c * oy              # rotate by -yaw
        lrx, lry = c * rx + s * ry, -s * rx + c * ry
        sx, sy, sz = self.size
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            if self.kind == "cylinder":
                return self._cylinder(origin[2], lox, loy, lrx, lry, rz, sx / 2, sz)
            if self.kind == "pothole":
                return self._pothole(origin[2], lox, loy, lrx, lry, rz, sx / 2, sy / 2, sz)
            return self._box(origin[2], lox, loy, lrx, lry, rz, sx / 2, sy / 2, sz)

    @staticmethod
    def _box(oz: float, lox: float, loy: float, lrx: np.ndarray, lry: np.ndarray,
             rz: np.ndarray, hx: float, hy: float, sz: float) -> tuple[np.ndarray, np.ndarray]:
        tx1, tx2 = (-hx - lox) / lrx, (hx - lox) / lrx
        ty1, ty2 = (-hy - loy) / lry, (hy - loy) / lry
        tz1, tz2 = (0.0 - oz) / rz, (sz - oz) / rz
        nx, ny, nz = np.minimum(tx1, tx2), np.minimum(ty1, ty2), np.minimum(tz1, tz2)
        tnear = np.maximum(np.maximum(nx, ny), nz)
        tfar = np.minimum(np.minimum(np.maximum(tx1, tx2), np.maximum(ty1, ty2)),
                          np.maximum(tz1, tz2))
        hit = (tnear <= tfar) & (tnear > 1e-6)
        face = np.where(tnear == nx, 0, np.where(tnear == ny, 1, 2)).astype(np.int8)
        return np.where(hit, tnear, np.inf), face

    @staticmethod
    def _cylinder(oz: float, lox: float, loy: float, lrx: np.ndarray, lry: np.ndarray,
                  rz: np.ndarray, radius: float, height: float
                  ) -> tuple[np.ndarray, np.ndarray]:
        a = lrx * lrx + lry * lry
        b = lox * lrx + loy * lry
        disc = b * b - a * (lox * lox + loy * loy - radius * radius)
        t_side = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
        z_side = oz + t_side * rz
        side = (disc >= 0) & (t_side > 1e-6) & (z_side >= 0.0) & (z_side <= height)
        t_top = (height - oz) / rz
        tx, ty = lox + t_top * lrx, loy + t_top * lry
        top = (t_top > 1e-6) & (tx * tx + ty * ty <= radius * radius)
        t_side = np.where(side, t_side, np.inf)
        t_top = np.where(top, t_top, np.inf)
        face = np.where(t_top < t_side, 4, 3).astype(np.int8)
        return np.minimum(t_side, t_top), face

    @staticmethod
    def _pothole(oz: float, lox: float, loy: float, lrx: np.ndarray, lry: np.ndarray,
                 rz: np.ndarray, hx: float, hy: float, depth: float
                 ) -> tuple[np.ndarray, np.ndarray]:
        t_ground = -oz / rz
        gx, gy = lox + t_ground * lrx, loy + t_ground * lry
        inside = (t_ground > 0) & (np.abs(gx) <= hx) & (np.abs(gy) <= hy)
        t_floor = (-depth - oz) / rz
        t_wx = (np.where(lrx > 0, hx, -hx) - lox) / lrx
        t_wy = (np.where(lry > 0, hy, -hy) - loy) / lry
        t_wx = np.where(np.isfinite(t_wx), t_wx, np.inf)
        t_wy = np.where(np.isfinite(t_wy), t_wy, np.inf)
        t = np.minimum(np.minimum(t_floor, t_wx), t_wy)
        face = np.where(t == t_floor, 2, np.where(t == t_wx, 0, 1)).astype(np.int8)
        return np.where(inside, t, np.inf), face

    def surface(self, px: np.ndarray, py: np.ndarray, pz: np.ndarray, face: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Lambert shade and texture coordinates (metres) at world hit points."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        ox, oy = px - self.center[0], py - self.center[1]
        lx, ly = c * ox + s * oy, -s * ox + c * oy
        if self.kind == "cylinder":
            radius = self.size[0] / 2
            ang = np.arctan2(ly, lx)
            nlx, nly = np.cos(ang), np.sin(ang)
            top = face == 4
            nlx, nly = np.where(top, 0.0, nlx), np.where(top, 0.0, nly)
            nlz = np.where(top, 1.0, 0.0)
            ts = np.where(top, lx, ang * radius)
            tt = np.where(top, ly, pz)
        else:
            sign = -1.0 if self.kind == "pothole" else 1.0     # pothole walls face inwards
            hx, hy = self.size[0] / 2, self.size[1] / 2
            nlx = np.where(face == 0, sign * np.sign(lx) * (np.abs(lx) >= hx * 0.999), 0.0)
            nly = np.where(face == 1, sign * np.sign(ly) * (np.abs(ly) >= hy * 0.999), 0.0)
            nlz = np.where(face == 2, 1.0, 0.0)
            ts = np.where(face == 0, ly, lx)
            tt = np.where(face == 2, ly, pz)
        nwx, nwy = c * nlx - s * nly, s * nlx + c * nly
        shade = _shade(nwx, nwy, nlz)
        return shade, ts + self.tex_offset[0], tt + self.tex_offset[1]


def _shade(nx: Any, ny: Any, nz: Any) -> Any:
    lam = np.maximum(nx * _LIGHT[0] + ny * _LIGHT[1] + nz * _LIGHT[2], 0.0)
    return 0.45 + 0.55 * lam


# ----------------------------------------------------------------------------- textures


@functools.lru_cache(maxsize=1)
def _texture_atlas() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The texture mip atlas: float32 intensity, all levels of all sections.

    Each section is periodic pink noise (random phases, power-law spectrum)
    of its own character. Level ``l`` of every section (``S >> l`` texels,
    area-averaged) is padded by one wrapped texel on every side, so bilinear
    sampling across the period seam is exact; sections sit side by side and
    levels are stacked vertically. Fixed seed: the texture is part of the
    generator; scenes vary by offsets and tints.

    Returns:
        atlas (rows, cols) float32, and per level its first row and the
        padded section stride (int arrays of length ``_TEX_LEVELS``).
    """
    rng = np.random.default_rng(20240531)
    n = _TEX_SIZE
    fy = np.fft.fftfreq(n)[:, None]
    fx = np.fft.rfftfreq(n)[None, :]
    radius = np.sqrt(fx * fx + fy * fy)
    radius[0, 0] = 1.0
    sections = []
    for beta, contrast in ((0.9, 0.20), (1.3, 0.22), (1.6, 0.28), (1.1, 0.20)):
        spectrum = radius ** (-beta) * np.exp(2j * np.pi * rng.random(radius.shape))
        spectrum[0, 0] = 0.0
        tex = np.fft.irfft2(spectrum, s=(n, n))
        tex = 0.55 + contrast * (tex - tex.mean()) / tex.std()
        sections.append(np.clip(tex, 0.05, 1.0).astype(np.float32))
    rows, row0, stride = [], [], []
    first = 0
    for level in range(_TEX_LEVELS):
        size = n >> level
        padded = [np.pad(sec if level == 0 else cv2.resize(sec, (size, size),
                                                           interpolation=cv2.INTER_AREA),
                         1, mode="wrap") for sec in sections]
        block = np.concatenate(padded, axis=1)
        rows.append(block)
        row0.append(first)
        stride.append(size + 2)
        first += block.shape[0]
    width = rows[0].shape[1]
    atlas = np.zeros((first, width), np.float32)
    for r0, block in zip(row0, rows):
        atlas[r0:r0 + block.shape[0], :block.shape[1]] = block
    return atlas, np.array(row0, np.float32), np.array(stride, np.float32)


def _sample_texture(section: np.ndarray, s: np.ndarray, t: np.ndarray,
                    footprint: np.ndarray) -> np.ndarray:
    """Mip-blended bilinear texture intensity.

    Args:
        section: (H, W) int atlas section per pixel.
        s, t: (H, W) float32 texture coordinates, texels of level 0.
        footprint: (H, W) float32 pixel footprint, texels; the level is
            ``log2(footprint)`` and the two nearest levels are blended.

    Returns:
        (H, W) float32 intensity.
    """
    atlas, row0, stride = _texture_atlas()
    size = np.float32(_TEX_SIZE)
    s0 = s - np.floor(s * (1 / size)) * size          # level-0 coordinates in [0, S)
    t0 = t - np.floor(t * (1 / size)) * size
    level = np.clip(np.log2(footprint), np.float32(0.0), np.float32(_TEX_LEVELS - 1))
    l0 = level.astype(np.int8)
    frac = level - l0
    levels = np.arange(_TEX_LEVELS)
    scale_lut = np.exp2(-levels).astype(np.float32)
    yoff_lut = row0 + np.float32(1.0)
    xoff_lut = (stride[:, None] * np.arange(4, dtype=np.float32)[None, :] + 1).ravel()
    out = None
    for lev, weight in ((l0, np.float32(1.0) - frac),
                        (np.minimum(l0, _TEX_LEVELS - 2) + 1, frac)):
        scale = scale_lut[lev]
        mx = xoff_lut[lev * 4 + section] + s0 * scale
        my = yoff_lut[lev] + t0 * scale
        val = cv2.remap(atlas, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        out = weight * val if out is None else out + weight * val
    return out


# ----------------------------------------------------------------------------- rendering


@dataclass(frozen=True)
class _World:
    road_center: float
    road_width: float
    objects: tuple[_Object, ...]
    albedo_road: tuple[float, float, float]
    albedo_grass: tuple[float, float, float]
    albedo_backdrop: tuple[float, float, float]
    tex_offset: tuple[float, float]


class _Renderer:
    """Ray-casts views of a world for one image size and intrinsics (float32)."""

    def __init__(self, config: SceneConfig) -> None:
        self.config = config
        self.intr = config.intrinsics
        h, w = config.height, config.width
        self.u = ((np.arange(w) - self.intr.cx) / self.intr.fx).astype(np.float32)[None, :]
        self.v = ((np.arange(h) - self.intr.cy) / self.intr.fy).astype(np.float32)[:, None]
        self.ray_norm = np.sqrt(self.u ** 2 + self.v ** 2 + np.float32(1.0))

    def _bbox(self, obj: _Object, origin: np.ndarray, rot: np.ndarray
              ) -> tuple[int, int, int, int] | None:
        cam = (obj.corners() - origin) @ rot                 # world -> camera
        if np.any(cam[:, 2] < 0.05):
            return None
        u = self.intr.fx * cam[:, 0] / cam[:, 2] + self.intr.cx
        v = self.intr.fy * cam[:, 1] / cam[:, 2] + self.intr.cy
        x0, x1 = max(int(np.floor(u.min())), 0), min(int(np.ceil(u.max())) + 1, self.config.width)
        y0, y1 = max(int(np.floor(v.min())), 0), min(int(np.ceil(v.max())) + 1,
                                                     self.config.height)
        if x0 >= x1 or y0 >= y1:
            return None
        return x0, y0, x1, y1

    def rays(self, pose: CameraPose, offset_x: float = 0.0
             ) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Camera centre, camera-to-world rotation and world ray components (H, W) float32.

        Rays are not normalised: the ray parameter of a hit is its depth Z.
        """
        rot = pose.rotation()
        origin = np.array([pose.x, pose.y, pose.height]) + rot[:, 0] * offset_x
        r32 = rot.astype(np.float32)
        rx = (r32[0, 0] * self.u + r32[0, 2]) + r32[0, 1] * self.v
        ry = (r32[1, 0] * self.u + r32[1, 2]) + r32[1, 1] * self.v
        rz = (r32[2, 0] * self.u + r32[2, 2]) + r32[2, 1] * self.v
        return origin, rot, (rx, ry, rz)

    def render(self, world: _World, pose: CameraPose, offset_x: float = 0.0
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Render one camera.

        Args:
            world: the scene.
            pose: left-camera pose.
            offset_x: camera displacement along its own x axis, metres
                (the baseline for the right camera).

        Returns:
            depth (H, W) float32 metres along the optical axis, label (H, W)
            uint8, colour (H, W, 3) float32 in [0, 1].
        """
        f32 = np.float32
        origin, rot, (rx, ry, rz) = self.rays(pose, offset_x)
        back_y = pose.y + self.config.backdrop_distance
        with np.errstate(divide="ignore", invalid="ignore"):
            t_ground = np.where(rz < 0, f32(-origin[2]) / rz, f32(np.inf))
            t_back = np.where(ry > 0, f32(back_y - origin[1]) / ry, f32(np.inf))
        ground0 = t_ground <= t_back
        t = np.where(ground0, t_ground, t_back)
        sid = np.where(ground0, _GROUND, _BACKDROP).astype(np.int16)
        face = np.zeros(t.shape, np.int8)
        hits = []
        for i, obj in enumerate(world.objects):
            box = self._bbox(obj, origin, rot)
            if box is None:
                continue
            x0, y0, x1, y1 = box
            win = (slice(y0, y1), slice(x0, x1))
            t_obj, f_obj = obj.intersect(origin, (rx[win], ry[win], rz[win]))
            if obj.kind == "pothole":       # replaces the ground where the ground is seen
                closer = np.isfinite(t_obj) & (sid[win] == _GROUND)
            else:
                closer = t_obj < t[win]
            if not closer.any():
                continue
            t[win] = np.where(closer, t_obj, t[win])
            sid[win] = np.where(closer, _FIRST_OBJECT + i, sid[win])
            face[win] = np.where(closer, f_obj, face[win])
            hits.append((i, win))
        t = np.minimum(t, f32(1e6))
        px = f32(origin[0]) + t * rx
        py = f32(origin[1]) + t * ry
        pz = f32(origin[2]) + t * rz
        back = sid == _BACKDROP
        on_road = np.abs(px - f32(world.road_center)) <= f32(world.road_width / 2)
        # paint: 0 road, 1 off-road ground, 2 backdrop, 3 + k the k-th visible object
        paint = np.where(back, np.int16(2), (~on_road).astype(np.int16))
        inv_texel = f32(1.0 / self.config.texel)
        ts = (px + f32(world.tex_offset[0])) * inv_texel
        tt = (np.where(back, pz, py) + f32(world.tex_offset[1])) * inv_texel
        shade = np.where(back, f32(_shade(0.0, -1.0, 0.0)), f32(_shade(0.0, 0.0, 1.0)))
        cos_inc = np.where(back, np.abs(ry), np.abs(rz)) / self.ray_norm
        palette = [world.albedo_road, world.albedo_grass, world.albedo_backdrop]
        sections = [_TEX_ROAD, _TEX_GRASS, _TEX_BACKDROP]
        for i, win in hits:
            obj = world.objects[i]
            mask = sid[win] == _FIRST_OBJECT + i
            sh, s_obj, t_obj = obj.surface(px[win][mask], py[win][mask], pz[win][mask],
                                           face[win][mask])
            ts[win][mask] = s_obj * inv_texel
            tt[win][mask] = t_obj * inv_texel
            shade[win][mask] = sh
            cos_inc[win][mask] = 0.7
            paint[win][mask] = len(palette)
            palette.append(obj.albedo)
            sections.append(_TEX_OBJECT if obj.kind != "pothole" else _TEX_ROAD)
        label = np.array([1, 0, 0] + [2] * (len(palette) - 3), np.uint8)[paint]
        section = np.array(sections, np.int8)[paint]
        footprint = t * self.ray_norm * (inv_texel / f32(self.intr.fx)) / np.maximum(
            cos_inc, f32(0.05))
        tex = _sample_texture(section, ts, tt, footprint)
        tex *= shade
        colour = np.asarray(palette, np.float32)[paint]
        colour *= tex[..., None]
        return t, label, colour


class _Generator:
    """Draws worlds and poses from a seed and renders frames."""

    def __init__(self, config: SceneConfig, seed: int) -> None:
        self.config = config
        self.seed = int(seed)
        self.renderer = _Renderer(config)
        rng = np.random.default_rng([self.seed, 7])
        h, w = config.height, config.width
        self.disp_noise = rng.standard_normal((2 * h, 2 * w), dtype=np.float32)
        # image noise pre-scaled, with the +0.5 of rounding folded in
        self.img_noise = rng.standard_normal((2 * h, 2 * w, 3), dtype=np.float32)
        self.img_noise *= np.float32(config.image_noise)
        self.img_noise += np.float32(0.5)
        self.hole_field = rng.random((h // 8 + 4, w // 8 + 4), dtype=np.float32)

    # -- random draws
    def draw_world_base(self, rng: np.random.Generator) -> dict[str, Any]:
        cfg = self.config
        grey = rng.uniform(0.45, 0.75)
        return {
            "road_center": 0.0,
            "road_width": float(rng.uniform(*cfg.road_width)),
            "albedo_road": (grey, grey * rng.uniform(0.97, 1.03), grey * rng.uniform(0.95, 1.05)),
            "albedo_grass": tuple(float(x) for x in rng.uniform([0.25, 0.45, 0.15],
                                                                [0.45, 0.65, 0.3])),
            "albedo_backdrop": tuple(float(x) for x in rng.uniform(0.4, 0.9, 3)),
            "tex_offset": tuple(float(x) for x in rng.uniform(0, 100, 2)),
        }

    def draw_object(self, rng: np.random.Generator, kind: str, x: float, y: float) -> _Object:
        if kind == "box":
            size = (rng.uniform(0.12, 0.6), rng.uniform(0.12, 0.6), rng.uniform(0.08, 0.5))
        elif kind == "cylinder":
            dia = rng.uniform(0.1, 0.4)
            size = (dia, dia, rng.uniform(0.15, 0.7))
        elif kind == "curb":
            size = (rng.uniform(0.5, 1.6), rng.uniform(0.12, 0.25), rng.uniform(0.08, 0.18))
        else:
            size = (rng.uniform(0.3, 1.0), rng.uniform(0.3, 1.0), rng.uniform(0.05, 0.15))
        albedo = tuple(float(c) for c in rng.uniform(0.15, 0.95, 3))
        if kind == "pothole":
            albedo = (0.35, 0.33, 0.3)
        return _Object(kind, (x, y), tuple(float(s) for s in size), float(rng.uniform(-1.5, 1.5)),
                       albedo, tuple(float(o) for o in rng.uniform(0, 50, 2)))

    def _objects_in(self, rng: np.random.Generator, base: dict[str, Any], count: int,
                    y_range: tuple[float, float]) -> list[_Object]:
        out = []
        kinds = self.config.anomaly_kinds
        half = base["road_width"] / 2
        for _ in range(count):
            kind = kinds[int(rng.integers(len(kinds)))]
            x = float(rng.uniform(-0.8 * half, 0.8 * half) + base["road_center"])
            y = float(rng.uniform(*y_range))
            out.append(self.draw_object(rng, kind, x, y))
        return out

    def draw_pose(self, rng: np.random.Generator, road_width: float) -> CameraPose:
        cfg = self.config
        return CameraPose(
            x=float(rng.uniform(-0.25, 0.25) * road_width),
            y=0.0,
            height=float(rng.uniform(*cfg.camera_height)),
            yaw=float(rng.uniform(-cfg.max_yaw, cfg.max_yaw)),
            pitch=float(rng.uniform(*cfg.pitch)),
            roll=float(rng.uniform(-cfg.max_roll, cfg.max_roll)),
        )

    def limit_coverage(self, objects: Sequence[_Object], pose: CameraPose) -> list[_Object]:
        """Keep objects (in order) while the union of their silhouettes stays under the cap."""
        cfg = self.config
        origin, rot, (rx, ry, rz) = self.renderer.rays(pose)
        budget = cfg.max_anomaly_fraction * cfg.height * cfg.width
        covered = np.zeros((cfg.height, cfg.width), bool)
        kept = []
        for obj in objects:
            box = self.renderer._bbox(obj, origin, rot)
            if box is None:
                continue
            x0, y0, x1, y1 = box
            win = (slice(y0, y1), slice(x0, x1))
            t_obj, _ = obj.intersect(origin, (rx[win], ry[win], rz[win]))
            trial = covered[win] | np.isfinite(t_obj)
            if np.count_nonzero(covered) - np.count_nonzero(covered[win]) \
                    + np.count_nonzero(trial) <= budget:
                covered[win] = trial
                kept.append(obj)
        return kept

    # -- rendering
    def frame(self, world: _World, pose: CameraPose, name: str, rng: np.random.Generator,
              right: bool, timestamp: float | None) -> Frame:
        cfg = self.config
        h, w = cfg.height, cfg.width
        intr = self.renderer.intr
        depth, label, colour = self.renderer.render(world, pose)
        oy, ox = int(rng.integers(h)), int(rng.integers(w))
        disp = intr.focal_baseline / depth
        disp = disp + cfg.disparity_noise * self.disp_noise[oy:oy + h, ox:ox + w]
        holes = self._holes(rng)
        disp = np.where(holes | (disp <= 0), 0.0, disp).astype(np.float32)
        with np.errstate(divide="ignore"):
            depth_out = np.where(disp > 0, intr.focal_baseline / disp, 0.0).astype(np.float32)
        rgb = self._to_uint8(colour, rng)
        right_rgb = None
        if right:
            _, _, colour_r = self.renderer.render(world, pose, offset_x=cfg.baseline)
            right_rgb = self._to_uint8(colour_r, rng)
        roll, coeffs = road_model(pose, intr)
        return Frame(name=name, rgb=rgb, intrinsics=intr, right=right_rgb, depth=depth_out,
                     disparity=disp, label=label, timestamp=timestamp,
                     truth=FrameTruth(roll=roll, coeffs=coeffs, pose=pose))

    def _holes(self, rng: np.random.Generator) -> np.ndarray:
        cfg = self.config
        if cfg.invalid_fraction <= 0:
            return np.zeros((cfg.height, cfg.width), bool)
        oy, ox = int(rng.integers(4)), int(rng.integers(4))
        small = self.hole_field[oy:oy + cfg.height // 8 + 1, ox:ox + cfg.width // 8 + 1]
        if rng.random() < 0.5:
            small = small[::-1]
        field = cv2.resize(np.ascontiguousarray(small), (cfg.width, cfg.height),
                           interpolation=cv2.INTER_LINEAR)
        k = int(round(cfg.invalid_fraction * field.size))
        if k == 0:
            return np.zeros(field.shape, bool)
        thresh = np.partition(field.ravel(), k - 1)[k - 1]
        return field <= thresh

    def _to_uint8(self, colour: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        h, w = colour.shape[:2]
        colour *= np.float32(255.0)
        if self.config.image_noise > 0:
            oy, ox = int(rng.integers(h)), int(rng.integers(w))
            colour += self.img_noise[oy:oy + h, ox:ox + w]
        else:
            colour += np.float32(0.5)
        np.clip(colour, 0, 255, out=colour)
        return colour.astype(np.uint8)


def render_scene(config: SceneConfig | None = None, seed: int = 0, *, right: bool = True,
                 name: str | None = None) -> Frame:
    """Render one random scene.

    Args:
        config: scene parameters (defaults: ``SceneConfig()``).
        seed: the scene's seed; the same (config, seed) gives the same frame.
        right: also render the right image (``frame.right``).
        name: frame name (default ``synth_<seed>``).

    Returns:
        A :class:`Frame` with rgb, right, depth (metres), disparity (pixels,
        noisy, 0 in holes), label (0/1/2), intrinsics and ``truth``.
    """
    cfg = config or SceneConfig()
    gen = _Generator(cfg, seed)
    rng = np.random.default_rng([int(seed), 1])
    base = gen.draw_world_base(rng)
    pose = gen.draw_pose(rng, base["road_width"])
    count = int(rng.integers(cfg.anomalies[0], cfg.anomalies[1] + 1))
    objects = gen._objects_in(rng, base, count, cfg.anomaly_distance)
    objects = gen.limit_coverage(objects, pose)
    world = _World(objects=tuple(objects), **base)
    return gen.frame(world, pose, name or f"synth_{int(seed):06d}", rng, right, None)


def render_sequence(config: SceneConfig | None = None, seed: int = 0,
                    n_frames: int | None = None, *, right: bool = True) -> Iterator[Frame]:
    """Yield frames of a camera driving along an endless straight road.

    The camera moves forward at ``config.speed`` and sways sideways; its
    height, pitch and roll oscillate smoothly within the config's ranges.
    Anomalies are laid out in 6 m road segments drawn from (seed, segment),
    so the world is consistent from frame to frame; the backdrop travels
    with the camera (a distant scene). The coverage cap of single scenes
    is not enforced in sequences.

    Args:
        config: scene parameters (defaults: ``SceneConfig()``).
        seed: sequence seed.
        n_frames: number of frames; None = endless.
        right: also render right images.

    Yields:
        :class:`Frame` ``seq_<seed>_<index>`` with ``timestamp = index / fps``.
    """
    cfg = config or SceneConfig()
    gen = _Generator(cfg, seed)
    rng = np.random.default_rng([int(seed), 2])
    base = gen.draw_world_base(rng)
    h_lo, h_hi = cfg.camera_height
    p_lo, p_hi = cfg.pitch
    phases = rng.uniform(0, 2 * np.pi, 5)
    segment = 6.0
    segments: dict[int, list[_Object]] = {}
    index = 0
    while n_frames is None or index < n_frames:
        time_s = index / cfg.fps
        pose = CameraPose(
            x=0.15 * base["road_width"] * math.sin(0.3 * time_s + phases[0]),
            y=cfg.speed * time_s,
            height=h_lo + (h_hi - h_lo) * (0.5 + 0.5 * math.sin(0.2 * time_s + phases[1])),
            yaw=cfg.max_yaw * 0.5 * math.sin(0.25 * time_s + phases[2]),
            pitch=p_lo + (p_hi - p_lo) * (0.5 + 0.5 * math.sin(0.4 * time_s + phases[3])),
            roll=cfg.max_roll * math.sin(0.5 * time_s + phases[4]),
        )
        first = int(math.floor((pose.y + 0.5) / segment))
        last = int(math.floor((pose.y + cfg.backdrop_distance) / segment))
        for key in [k for k in segments if k < first]:
            del segments[key]
        objects: list[_Object] = []
        for k in range(first, last + 1):
            if k not in segments:
                seg_rng = np.random.default_rng([int(seed), 3, k])
                count = int(seg_rng.integers(cfg.anomalies[0], cfg.anomalies[1] + 1))
                segments[k] = gen._objects_in(seg_rng, base, count,
                                              (k * segment, (k + 1) * segment))
            objects.extend(o for o in segments[k]
                           if pose.y + 0.8 < o.center[1] < pose.y + cfg.backdrop_distance - 0.5)
        world = _World(objects=tuple(objects), **base)
        yield gen.frame(world, pose, f"seq_{int(seed):04d}_{index:06d}", rng, right, time_s)
        index += 1


def write_dataset(out_dir: str | Path, config: SceneConfig | None = None, count: int = 10,
                  seed: int = 0, *, sequence: bool = False, progress: bool = False) -> Path:
    """Render ``count`` frames and write them in the GMRP layout plus stereo and truth.

    Layout: ``rgb/<name>.png`` (left), ``right/<name>.png``,
    ``depth_u16/<name>.png`` (millimetres, 0 invalid; depths beyond
    65.535 m, i.e. disparities that noise pushed near 0, are written
    invalid), ``label/<name>.png``
    (0/1/2) and ``truth.json`` (generator config, seed, intrinsics and per
    frame roll, coeffs, pose, timestamp). Every file is written atomically;
    ``truth.json`` last, so a folder with it is complete.

    Args:
        out_dir: output folder (created).
        config: scene parameters.
        count: number of frames (>= 1).
        seed: scenes use seeds ``seed .. seed + count - 1``; a sequence uses ``seed``.
        sequence: one moving-camera sequence instead of independent scenes.
        progress: show a tqdm bar on stderr.

    Returns:
        The path of ``truth.json``.

    Raises:
        ConfigError: count < 1.
    """
    from edge.io import atomic_path, write_json_atomic

    cfg = config or SceneConfig()
    if count < 1:
        raise ConfigError(f"count={count} must be >= 1")
    out = Path(out_dir)
    frames = (render_sequence(cfg, seed, count) if sequence
              else (render_scene(cfg, seed + i) for i in range(count)))
    if progress:
        from tqdm import tqdm

        frames = tqdm(frames, total=count, desc="edge-synth", unit="frame")
    entries = []
    for frame in frames:
        depth_mm = np.rint(frame.depth.astype(np.float64) * 1000.0)
        depth_mm = np.where(depth_mm <= 65535, depth_mm, 0).astype(np.uint16)
        for sub, img in (("rgb", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR)),
                         ("right", cv2.cvtColor(frame.right, cv2.COLOR_RGB2BGR)),
                         ("depth_u16", depth_mm), ("label", frame.label)):
            with atomic_path(out / sub / f"{frame.name}.png") as tmp:
                if not cv2.imwrite(str(tmp), img):
                    raise OSError(f"cv2.imwrite failed for {out / sub / frame.name}.png")
        truth = frame.truth
        entries.append({"name": frame.name, "roll": truth.roll, "coeffs": list(truth.coeffs),
                        "pose": dataclasses.asdict(truth.pose), "timestamp": frame.timestamp})
    intr = cfg.intrinsics
    return write_json_atomic(out / "truth.json", {
        "format": "dfm-edge-synthetic",
        "version": 1,
        "generator": cfg.to_dict(),
        "seed": int(seed),
        "sequence": bool(sequence),
        "intrinsics": {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy,
                       "baseline": intr.baseline},
        "units": {"roll": "rad", "coeffs": ["px", "px/px"], "pose": "m, rad",
                  "depth_u16": "mm", "label": "0 background, 1 drivable, 2 anomaly"},
        "frames": entries,
    })
