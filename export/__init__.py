"""torch -> ONNX export of the model zoo (imports ``edge.models``; never imported by
``edge.runtime`` or the ``edge-run`` path).

Public API: :func:`export_onnx`, :func:`check_tensorrt`, :data:`FORMS`.
"""

from __future__ import annotations

from export.forms import DYNAMIC_CHOICES, FORMS, FormSpec
from export.onnx_export import ExportResult, export_onnx, report_path_for
from export.tensorrt_check import TrtCheckReport, check_tensorrt

__all__ = [
    "DYNAMIC_CHOICES",
    "FORMS",
    "ExportResult",
    "FormSpec",
    "TrtCheckReport",
    "check_tensorrt",
    "export_onnx",
    "report_path_for",
]
