"""The ONNX Runtime session factory every command uses.

``create_session(path)`` reads the model header (torch- and onnx-free),
registers the project's native library when the graph uses the ``dfm``
domain (only a library already built: start-up never compiles, never waits on
a package archive; a missing one is a one-line user error, exit 2, naming
``edge-kernels build-op``),
picks execution providers in the order TensorRT > CUDA > CPU among those
onnxruntime reports (or the caller's list) with their options
(``edge/runtime/providers.py``; on CUDA / TensorRT the CUDA build of the library,
made ahead with ``edge-kernels build-op --cuda``), and sets thread counts. Errors
are one line: a missing or corrupt model file and unknown providers are user
errors (exit 2), as is a library not built (the message carries the command
that builds it); a library the session cannot run is a backend error (exit 1).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

from edge.errors import BackendError, ConfigError, InputError
from edge.runtime.model_file import read_model_header
from edge.runtime.providers import PREFERRED_PROVIDERS, ResolvedProviders, resolve_providers

if TYPE_CHECKING:  # pragma: no cover
    import onnxruntime

__all__ = ["PREFERRED_PROVIDERS", "available_providers", "create_session", "select_providers"]

def _ort():
    try:
        import onnxruntime
    except ImportError:
        raise BackendError("onnxruntime is not installed; install dfm-edge[cpu] or "
                           "dfm-edge[gpu] (pip install onnxruntime)") from None
    return onnxruntime


def available_providers() -> list[str]:
    """Execution providers this onnxruntime build offers."""
    return list(_ort().get_available_providers())


def select_providers(providers: Sequence[str] | None = None) -> list[str]:
    """Resolve the provider list: the caller's (short names allowed) or the preferred order.

    Raises:
        InputError: a requested provider is not available in this onnxruntime.
    """
    return list(resolve_providers(providers).providers)


def create_session(model_path: str | os.PathLike[str], *,
                   providers: Sequence[str] | None = None,
                   threads: int | None = None,
                   spinning: bool = True,
                   fp16: bool = False,
                   int8_table: str | os.PathLike[str] | None = None,
                   engine_cache: str | os.PathLike[str] | None = None,
                   timing_cache: str | os.PathLike[str] | None = None,
                   device_id: int = 0,
                   resolved: ResolvedProviders | None = None,
                   build: bool = False,
                   profile_prefix: str | None = None) -> onnxruntime.InferenceSession:
    """An ONNX Runtime session for a model file.

    The providers and their options are resolved once
    (:func:`edge.runtime.providers.resolve_providers`) and kept on the session as
    ``session.dfm_providers`` (a :class:`ResolvedProviders`) for the reports.

    Args:
        model_path: ``.onnx`` file (external data beside it is found by ORT).
        providers: execution providers in priority order (``"cuda"``,
            ``"CPUExecutionProvider"`` ...); default TensorRT > CUDA > CPU
            among those available.
        threads: intra-op threads (default: onnxruntime's choice).
        spinning: let idle intra-op threads busy-wait for work (ORT's default,
            fastest when inference owns the cores). Turn it off when other
            threads share the cores (the pipeline's capture and geometry
            stages): spinning workers then steal their time.
        fp16, int8_table, engine_cache, timing_cache, device_id: TensorRT /
            CUDA provider options (see :mod:`edge.runtime.providers`).
        resolved: providers already resolved (then ``providers`` and the
            option arguments are ignored).
        build: build the CPU library when none is built (``edge-export``'s
            verification on a development machine); the run path never does.
        profile_prefix: turn on ORT's per-node profiler, its trace written to
            ``<prefix>_<date>.json`` by ``session.end_profiling()``
            (:mod:`edge.profile.node_profile`).

    Raises:
        InputError: missing/corrupt model, unavailable provider.
        ConfigError: the model needs the native ``dfm`` library and none is
            built (the message names ``edge-kernels build-op``).
    """
    ort = _ort()
    header = read_model_header(model_path)
    options = ort.SessionOptions()
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.log_severity_level = 3
    if threads:
        if threads < 1:
            raise InputError(f"threads must be >= 1, got {threads}")
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
    if profile_prefix:
        options.enable_profiling = True
        options.profile_file_prefix = profile_prefix
    if not spinning:
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    if resolved is None:
        resolved = resolve_providers(providers, fp16=fp16, int8_table=int8_table,
                                     engine_cache=engine_cache, timing_cache=timing_cache,
                                     device_id=device_id)
    if header.uses_dfm_domain:
        options.register_custom_ops_library(str(_dfm_library(header.path, resolved, build)))
    try:
        session = ort.InferenceSession(str(header.path), options,
                                       **resolved.session_arguments())
        session.dfm_providers = resolved
        return session
    except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own exception types
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        if "dfm" in first or "DynamicChannelwiseConv" in first:
            cuda = " --cuda" if resolved.library == "cuda" else ""
            raise BackendError(f"cannot run {header.path}: {first}; rebuild the native "
                               f"library with 'edge-kernels build-op{cuda} --force'") from None
        raise InputError(f"cannot load model {header.path}: {first}; re-export it with "
                         f"edge-export") from None


def _dfm_library(model: os.PathLike[str], resolved: ResolvedProviders,
                 build: bool = False) -> os.PathLike[str]:
    """The native dfm library for these providers: the CUDA build on CUDA / TensorRT
    (never built here); the CPU build, built first only with ``build``."""
    from edge._kernels import kernels
    from kernels.native import NativeBuildError

    try:
        if resolved.library == "cuda":
            from kernels.cuda_build import cuda_op_library

            return cuda_op_library()
        return kernels.custom_op_library(build=build)
    except NativeBuildError as exc:
        if build:
            raise BackendError(f"{model} uses the dfm custom op: {exc}") from None
        raise ConfigError(f"{model} uses the dfm custom op: {exc} once (or export the "
                          f"standard form)") from None
