"""ONNX Runtime side of the toolkit (no torch, no export): the runner contract, sessions,
the ONNX Runtime runner.

Public API: :class:`Runner` (the protocol every model runner implements) and
:class:`TensorSpec`, :func:`create_session`, :class:`OrtRunner`,
:func:`read_model_header`, :func:`resolve_providers` / :class:`ResolvedProviders`
(provider options, recorded), :func:`build_engine` (a TensorRT engine ahead of time).
"""

from __future__ import annotations

from edge.runtime.model_file import ModelHeader, read_model_header
from edge.runtime.ort_runner import OrtRunner
from edge.runtime.protocol import Runner, TensorSpec, check_feed
from edge.runtime.providers import ResolvedProviders, build_engine, resolve_providers
from edge.runtime.session import (
    DEFAULT_MEMORY,
    PREFERRED_PROVIDERS,
    SessionMemory,
    available_providers,
    create_session,
    select_providers,
)

__all__ = [
    "DEFAULT_MEMORY",
    "PREFERRED_PROVIDERS",
    "ModelHeader",
    "OrtRunner",
    "ResolvedProviders",
    "Runner",
    "SessionMemory",
    "TensorSpec",
    "available_providers",
    "build_engine",
    "check_feed",
    "create_session",
    "read_model_header",
    "resolve_providers",
    "select_providers",
]
