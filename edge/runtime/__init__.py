"""ONNX Runtime side of the toolkit (no torch, no export): sessions and runners.

Public API: :func:`create_session`, :class:`OrtRunner`, :func:`read_model_header`.
"""

from __future__ import annotations

from edge.runtime.model_file import ModelHeader, read_model_header
from edge.runtime.runner import OrtRunner, TensorSpec
from edge.runtime.session import (
    PREFERRED_PROVIDERS,
    available_providers,
    create_session,
    select_providers,
)

__all__ = [
    "PREFERRED_PROVIDERS",
    "ModelHeader",
    "OrtRunner",
    "TensorSpec",
    "available_providers",
    "create_session",
    "read_model_header",
    "select_providers",
]
