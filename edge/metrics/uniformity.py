"""Road uniformity of a second modality: the paper's coefficient of variation (numpy only).

``c_v = sigma / |mu|`` of the modality over the drivable pixels with a valid
disparity (paper, Sec. on the input modalities: normals 0.008, elevation
0.009, T-Disp 0.005 on GMRP; lower = more uniform road). Computed per frame
and averaged over frames (the paper does not say how it pools; per frame
keeps scene-to-scene changes of the road's mean out of sigma).

A 3-channel modality gets a per-channel c_v and a *vector* c_v,
``sqrt(sum_c sigma_c^2) / |mu|`` with ``mu`` the mean vector: for unit
normals on a flat road it is the spread of the normals around the mean
normal (the single number the paper reports); for HHA, whose channels
have different units, read the per-channel values.

T-Disp's road values sit near the DT's delta, so its c_v is about
sigma / delta: compare modalities only at one fixed delta (BRIEF §5).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["CVStats", "UniformityAccumulator", "format_uniformity_table", "modality_cv"]


@dataclasses.dataclass(frozen=True)
class CVStats:
    """c_v of one modality over one frame's road.

    Attributes:
        per_channel: (c,) sigma_c / |mu_c| (inf where mu_c = 0, NaN without pixels).
        vector: sqrt(sum sigma_c^2) / |mu| (equals per_channel[0] for c = 1).
        pixels: number of pixels used.
    """

    per_channel: tuple[float, ...]
    vector: float
    pixels: int


def modality_cv(data: np.ndarray, mask: np.ndarray) -> CVStats:
    """c_v of a modality over a mask (population std, float64).

    Args:
        data: (c, H, W) or (H, W) modality values.
        mask: (H, W) bool, the road pixels to use; pixels where any channel
            is non-finite are left out.

    Raises:
        ValueError: shapes do not match or the mask is not bool.
    """
    x = np.asarray(data)
    m = np.asarray(mask)
    if x.ndim == 2:
        x = x[None]
    if m.dtype != np.bool_ or x.ndim != 3 or x.shape[1:] != m.shape:
        raise ValueError(f"data {np.shape(data)} must be (c, H, W) or (H, W) with a bool "
                         f"(H, W) mask, got mask {m.shape} {m.dtype}")
    vals = x[:, m].astype(np.float64)
    vals = vals[:, np.all(np.isfinite(vals), axis=0)]
    n = int(vals.shape[1])
    if n == 0:
        return CVStats(tuple(math.nan for _ in range(x.shape[0])), math.nan, 0)
    mu = vals.mean(axis=1)
    sd = vals.std(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        per = np.where(mu != 0, sd / np.abs(mu), np.inf)
    norm = float(np.linalg.norm(mu))
    vector = float(np.sqrt(np.sum(sd ** 2)) / norm) if norm > 0 else math.inf
    return CVStats(tuple(float(v) for v in per), vector, n)


class UniformityAccumulator:
    """Per-frame c_v of several modalities, averaged over a set.

    ``add(name, stats)`` once per modality and frame; :meth:`result` gives,
    per modality, the mean (and median) over frames of the vector c_v and
    the per-channel means. Frames whose road has no valid pixel are skipped.
    """

    def __init__(self) -> None:
        self._vector: dict[str, list[float]] = {}
        self._channels: dict[str, list[tuple[float, ...]]] = {}

    def add(self, name: str, stats: CVStats) -> None:
        if stats.pixels == 0 or not math.isfinite(stats.vector):
            return
        self._vector.setdefault(name, []).append(stats.vector)
        self._channels.setdefault(name, []).append(stats.per_channel)

    def result(self) -> dict[str, dict[str, object]]:
        """name -> ``{"cv": mean vector c_v, "cv_median", "cv_per_channel", "frames"}``."""
        out: dict[str, dict[str, object]] = {}
        for name, values in self._vector.items():
            chans = np.asarray(self._channels[name], np.float64)
            finite = np.where(np.isfinite(chans), chans, np.nan)
            out[name] = {"cv": float(np.mean(values)), "cv_median": float(np.median(values)),
                         "cv_per_channel": [float(v) for v in np.nanmean(finite, axis=0)],
                         "frames": len(values)}
        return out


def format_uniformity_table(report: Mapping[str, Mapping[str, object]], *,
                            delta: float | None = None,
                            paper: Mapping[str, float] | None = None,
                            order: Sequence[str] = ()) -> str:
    """Markdown table of :meth:`UniformityAccumulator.result` (optionally with the paper's)."""
    paper = paper or {}
    names = [n for n in order if n in report] + [n for n in report if n not in order]
    head = "| modality | c_v (mean) | c_v (median) | per channel | frames |"
    sep = "|---|---|---|---|---|"
    if paper:
        head = head[:-1] + " paper |"
        sep += "---|"
    lines = ["Road c_v over drivable pixels" + (f" (delta = {delta:g} px)" if delta else ""),
             head, sep]
    for name in names:
        r = report[name]
        chans = ", ".join(f"{v:.4f}" for v in r["cv_per_channel"])  # type: ignore[union-attr]
        row = (f"| {name} | {r['cv']:.4f} | {r['cv_median']:.4f} | {chans} | {r['frames']} |")
        if paper:
            row = row + (f" {paper[name]:.3f} |" if name in paper else " - |")
        lines.append(row)
    return "\n".join(lines)
