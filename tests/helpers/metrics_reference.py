"""Independent references for the metrics tests: per-sample rankings, plain loops."""

from __future__ import annotations

import numpy as np


def ranked_voc_ap(scores: np.ndarray, positive: np.ndarray) -> float:
    """Exact all-point VOC AP from a ranking of distinct scores.

    Written as the mean, over the positives, of the interpolated precision at
    each positive's rank (the largest precision at any rank at or below it),
    not as an area sum, so it shares no code path with edge.metrics.
    """
    order = np.argsort(-np.asarray(scores, np.float64), kind="stable")
    pos = np.asarray(positive, bool)[order]
    n_pos = int(pos.sum())
    precisions = []
    hits = 0
    for rank, is_pos in enumerate(pos, start=1):
        hits += int(is_pos)
        precisions.append(hits / rank)
    total = 0.0
    for rank, is_pos in enumerate(pos):
        if is_pos:
            total += max(precisions[rank:])
    return total / n_pos


def threshold_counts(levels: np.ndarray, positive: np.ndarray, valid: np.ndarray,
                     n_levels: int) -> tuple[list[int], list[int], int]:
    """TP and FP at every threshold k (predict where level >= k), by a plain loop."""
    lv = np.asarray(levels)[valid]
    ps = np.asarray(positive)[valid]
    tp = [int(np.sum((lv >= k) & ps)) for k in range(n_levels)]
    fp = [int(np.sum((lv >= k) & ~ps)) for k in range(n_levels)]
    return tp, fp, int(ps.sum())


def devkit_scores(tp: list[int], fp: list[int], n_pos: int) -> tuple[float, float]:
    """MaxF and 11-point AP the KITTI-devkit way (1e-10 guards, drop P = R = 0)."""
    tp_a = np.asarray(tp, np.float64)
    fp_a = np.asarray(fp, np.float64)
    recall = tp_a / n_pos
    precision = tp_a / (tp_a + fp_a + 1e-10)
    keep = ~((recall == 0) & (precision == 0))
    recall, precision = recall[keep], precision[keep]
    f = 2 * precision * recall / (precision + recall + 1e-10)
    ap = 0.0
    grid = np.arange(0, 1.1, 0.1)
    for t in grid:
        sel = recall >= t
        ap += precision[sel].max() if sel.any() else 0.0
    return float(f.max()), ap / len(grid)


def kitti_calib_text(P2: np.ndarray, Tr_cam_to_road: np.ndarray,
                     R0_rect: np.ndarray | None = None) -> str:
    """The text of a KITTI road calib file with the given matrices (others plausible)."""
    def row(m: np.ndarray) -> str:
        return " ".join(f"{v:.12e}" for v in np.asarray(m, np.float64).ravel())

    p0 = P2.copy()
    p0[:, 3] = 0.0
    p3 = P2.copy()
    p3[0, 3] -= 0.54 * P2[0, 0]
    r0 = np.eye(3) if R0_rect is None else R0_rect
    velo = np.hstack([np.eye(3)[[1, 2, 0]] * [[-1], [-1], [1]], np.zeros((3, 1))])
    return "\n".join([f"P0: {row(p0)}", f"P1: {row(p0)}", f"P2: {row(P2)}", f"P3: {row(p3)}",
                      f"R0_rect: {row(r0)}", f"Tr_velo_to_cam: {row(velo)}",
                      f"Tr_cam_to_road: {row(Tr_cam_to_road)}", ""])
