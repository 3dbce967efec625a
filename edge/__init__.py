"""dfm-edge: drivable-area and road-anomaly detection (DFM-RTFNet) on robot boards.

Subpackages: ``edge.models`` (torch), ``edge.runtime`` (ONNX Runtime, no
torch), ``edge.data`` (readers and synthetic scenes, no torch), ``edge.cli``
(thin console scripts). Importing ``edge`` imports none of them.
"""

from __future__ import annotations

__version__ = "0.1.0"
__all__ = ["__version__"]
