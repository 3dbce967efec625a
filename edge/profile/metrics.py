"""Read the mIoU of each setup from the metrics files ``edge-eval`` writes (BRIEF §9).

A metrics file is JSON ``{"setup": "E", "dataset": ..., "classes": {...},
"mfscore", "miou", "map"}`` with values in percent. ``edge-profile --miou``
takes files and folders; a folder is searched recursively for ``*.json`` and
the files in it that are not metrics files (no ``setup`` or ``miou`` key,
e.g. the resolved config saved beside them) are skipped. Files named
explicitly must be metrics files. Setups are matched by the ``setup`` key,
case-insensitively.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from edge.errors import InputError

__all__ = ["MetricsEntry", "miou_by_setup", "read_metrics"]


@dataclasses.dataclass(frozen=True)
class MetricsEntry:
    """What the profiler uses of one metrics file.

    Attributes:
        setup: the file's ``setup`` key.
        miou: mean IoU over drivable area and road anomaly, percent.
        path: the file it came from.
        dataset: the file's ``dataset`` value (any JSON), or None.
        mfscore, map: the file's other means (percent), when present.
    """

    setup: str
    miou: float
    path: str
    dataset: Any = None
    mfscore: float | None = None
    map: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _load(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"--miou {path}: cannot read it ({exc.strerror}); pass metrics "
                         f"files written by edge-eval") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"--miou {path}: not valid JSON (line {exc.lineno}); pass metrics "
                         f"files written by edge-eval") from None


def _is_metrics(data: Any) -> bool:
    return isinstance(data, dict) and "setup" in data and "miou" in data


def _entry(path: Path, data: Any) -> MetricsEntry:
    if not isinstance(data, dict):
        raise InputError(f"--miou {path}: expected a JSON object, got {type(data).__name__}; "
                         f"pass metrics files written by edge-eval")
    for key in ("setup", "miou"):
        if key not in data:
            raise InputError(f"--miou {path}: no {key!r} key; a metrics file of edge-eval "
                             f"has 'setup' and 'miou' (BRIEF §9)")
    miou = data["miou"]
    if isinstance(miou, bool) or not isinstance(miou, (int, float)) or not 0 <= miou <= 100:
        raise InputError(f"--miou {path}: 'miou' must be a percentage in [0, 100], "
                         f"got {miou!r}")

    def opt(key: str) -> float | None:
        v = data.get(key)
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None

    return MetricsEntry(setup=str(data["setup"]), miou=float(miou), path=str(path),
                        dataset=data.get("dataset"), mfscore=opt("mfscore"), map=opt("map"))


def read_metrics(paths: Iterable[str | os.PathLike[str]]) -> dict[str, MetricsEntry]:
    """Read metrics files and folders of them.

    Args:
        paths: files (must be metrics files) and folders (searched recursively
            for ``*.json``; non-metrics JSON is skipped).

    Returns:
        setup key (as written in the file) -> :class:`MetricsEntry`.

    Raises:
        InputError: a path does not exist, a file is unreadable or not a
            metrics file, a folder holds no metrics file, or two files give
            the same setup.
    """
    found: dict[str, MetricsEntry] = {}
    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            entries = []
            for f in sorted(path.rglob("*.json")):
                data = _load(f)
                if _is_metrics(data):
                    entries.append(_entry(f, data))
            if not entries:
                raise InputError(f"--miou {path}: no metrics file (JSON with 'setup' and "
                                 f"'miou') in this folder; run edge-eval or name the files")
        elif path.is_file():
            entries = [_entry(path, _load(path))]
        else:
            raise InputError(f"--miou {path}: no such file or folder; pass metrics files "
                             f"written by edge-eval or a folder of them")
        for e in entries:
            key = e.setup.lower()
            if key in found:
                raise InputError(f"--miou: setup {e.setup!r} appears in both "
                                 f"{found[key].path} and {e.path}; keep one metrics file per "
                                 f"setup")
            found[key] = e
    return {e.setup: e for e in found.values()}


def miou_by_setup(setups: Sequence[str], entries: dict[str, MetricsEntry]
                  ) -> dict[str, MetricsEntry]:
    """Match metrics entries to the profiled setups (case-insensitive).

    Raises:
        InputError: some setup has no metrics file (one line naming them).
    """
    lowered = {k.lower(): v for k, v in entries.items()}
    missing = [s for s in setups if s.lower() not in lowered]
    if missing:
        have = ", ".join(sorted(entries)) or "none"
        raise InputError(f"--miou: no metrics file for setup(s) {', '.join(missing)} "
                         f"(the files give {have}); run edge-eval for them or drop them "
                         f"from --setups")
    return {s: lowered[s.lower()] for s in setups}
