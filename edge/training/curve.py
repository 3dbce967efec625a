"""The training curve: loss and validation IoU per epoch, as a PNG (written atomically)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from edge.io import atomic_path

__all__ = ["curve_rows", "plot_training_curve"]

_COLOURS = {"miou": "black", "drivable": "#00a846", "anomaly": "#e61e1e"}


def curve_rows(history: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per epoch record of ``log.jsonl``: epoch, train_loss, best, and, for the
    validated epochs, val mIoU and each class's IoU (percent); None where not validated."""
    rows = []
    for record in history:
        val = record.get("val") or {}
        classes = val.get("classes") or {}
        rows.append({"epoch": int(record["epoch"]), "train_loss": record.get("train_loss"),
                     "miou": val.get("miou"),
                     **{f"iou_{name}": (c or {}).get("iou") for name, c in classes.items()},
                     "best": bool(record.get("best"))})
    return rows


def plot_training_curve(history: Sequence[dict[str, Any]], path: str | os.PathLike[str], *,
                        title: str = "") -> Path | None:
    """Training loss (left axis) and validation mIoU / per-class IoU (right axis) per epoch.

    Args:
        history: the epoch records of ``log.jsonl`` (``TrainResult.history``).
        path: the PNG to write.

    Returns:
        The path, or None when matplotlib is not installed (``pip install
        dfm-edge[plot]``) or there is no epoch to draw.
    """
    rows = curve_rows(history)
    if not rows:
        return None
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.ticker import MaxNLocator
    except ImportError:
        return None
    fig = Figure(figsize=(6.0, 4.0), dpi=120)
    FigureCanvasAgg(fig)
    loss_ax = fig.add_subplot(1, 1, 1)
    epochs = [r["epoch"] for r in rows]
    loss_ax.plot(epochs, [r["train_loss"] for r in rows], color="tab:blue", lw=1.6,
                 label="train loss")
    loss_ax.set_xlabel("epoch")
    loss_ax.set_ylabel("train loss", color="tab:blue")
    loss_ax.grid(alpha=0.3)
    iou_ax = loss_ax.twinx()
    keys = ["miou"] + sorted({k for r in rows for k in r if k.startswith("iou_")})
    for key in keys:
        points = [(r["epoch"], r[key]) for r in rows if r.get(key) is not None]
        if points:
            name = key.removeprefix("iou_")
            iou_ax.plot(*zip(*points), marker="o", ms=3, lw=1.2, color=_COLOURS.get(name),
                        ls="-" if key == "miou" else "--",
                        label="val mIoU" if key == "miou" else f"val IoU {name}")
    best = [(r["epoch"], r["miou"]) for r in rows if r["best"] and r["miou"] is not None]
    if best:
        iou_ax.scatter([best[-1][0]], [best[-1][1]], s=60, facecolors="none",
                       edgecolors="black", zorder=4, label="best checkpoint")
    iou_ax.set_ylabel("validation IoU (%)")
    iou_ax.set_ylim(0, 100)
    handles = loss_ax.get_legend_handles_labels()
    more = iou_ax.get_legend_handles_labels()
    fig.legend(handles[0] + more[0], handles[1] + more[1], loc="lower center", ncol=3,
               fontsize=7, frameon=False)
    loss_ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    if title:
        loss_ax.set_title(title, fontsize=9)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return Path(path)
