"""The paper's runtime / mIoU / eta table (Tab. I, GTX 1080 Ti) as data.

The numbers live in ``paper_tab1.yaml`` beside this module, with their source;
this module only reads and types them. Wherever a report shows these mIoU
values next to runtimes measured here, it labels them "reference mIoU": they
were measured by the paper's authors on GMRP with trained weights, not by
this toolkit.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import yaml

__all__ = ["REFERENCE_FILE", "ReferenceRow", "ReferenceTable", "paper_reference"]

#: Where the table is kept (package data).
REFERENCE_FILE = Path(__file__).with_name("paper_tab1.yaml")


@dataclasses.dataclass(frozen=True)
class ReferenceRow:
    """One row of the paper's Tab. I.

    Attributes:
        setup: ``A``..``G``.
        backbone: ``RTFNet50`` or ``RTFNet101``.
        fusion: the paper's name of the fusion strategy.
        miou: mIoU on GMRP, percent.
        runtime_ms: runtime on one GTX 1080 Ti at 320x480, milliseconds.
        eta: eta as printed in the paper, %/ms (None for the baseline A).
    """

    setup: str
    backbone: str
    fusion: str
    miou: float
    runtime_ms: float
    eta: float | None


@dataclasses.dataclass(frozen=True)
class ReferenceTable:
    """The whole table with its provenance."""

    source: str
    hardware: str
    input_size: tuple[int, int]
    second_modality: str
    baseline: str
    rows: dict[str, ReferenceRow]

    def get(self, setup: str) -> ReferenceRow | None:
        """The row of ``setup`` (case-insensitive), or None for setups the paper lacks."""
        for name, row in self.rows.items():
            if name.lower() == setup.lower():
                return row
        return None


@functools.lru_cache(maxsize=1)
def paper_reference() -> ReferenceTable:
    """Read the paper's Tab. I from :data:`REFERENCE_FILE`."""
    data = yaml.safe_load(REFERENCE_FILE.read_text(encoding="utf-8"))
    rows = {name: ReferenceRow(setup=name, backbone=str(r["backbone"]), fusion=str(r["fusion"]),
                               miou=float(r["miou"]), runtime_ms=float(r["runtime_ms"]),
                               eta=None if r["eta"] is None else float(r["eta"]))
            for name, r in data["rows"].items()}
    h, w = data["input_size"]
    return ReferenceTable(source=str(data["source"]), hardware=str(data["hardware"]),
                          input_size=(int(h), int(w)),
                          second_modality=str(data["second_modality"]),
                          baseline=str(data["baseline"]), rows=rows)
