"""Where the read-only shared inputs are: ``../shared`` beside the checkout (BRIEF), or
``$DFM_EDGE_SHARED``, or ``/work/shared``."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["gmrp_dir"]

_ROOT = Path(__file__).resolve().parents[2]


def gmrp_dir() -> Path:
    """The folder with the two real GMRP samples (``sampleN_rgb.png``, ...).

    Raises:
        FileNotFoundError: none of the candidate places holds them.
    """
    candidates = [_ROOT.parent / "shared", Path("/work/shared")]
    if os.environ.get("DFM_EDGE_SHARED"):
        candidates.insert(0, Path(os.environ["DFM_EDGE_SHARED"]))
    for base in candidates:
        folder = base / "data" / "gmrp"
        if (folder / "sample1_depth_u16.png").is_file():
            return folder
    raise FileNotFoundError(
        "the GMRP samples are not in ../shared/data/gmrp beside the checkout nor in "
        "/work/shared/data/gmrp; set DFM_EDGE_SHARED to the shared folder")
