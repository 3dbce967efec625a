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

Memory (:class:`SessionMemory`, default :data:`DEFAULT_MEMORY`), measured with
``tools/bench_memory.py`` on DFM-RTFNet (E, RTFNet-50, 320 x 480; 793 MiB of
FP32 weights, 262 MiB INT8), ORT 1.32, 2 threads, peak RSS of load + 3
forwards in a fresh process: the FP32 peak is the load, and no session
option moves it (embedded weights 1843-1860 MiB with the arena, the memory
pattern, pre-packing or a ``kSameAsRequested`` environment arena on or
off); weights memory-mapped from the page-aligned external-data file
(:mod:`export.external_data`) bring it to 1134 MiB. For INT8 (external
data) the memory pattern costs 36 MiB: 363 MiB with it, 327 MiB without,
at the same CPU time per forward (541 vs 547 ms, 15 round-robin forwards);
no arena as well gives 321 MiB for 5 % more CPU time (577 ms), so the arena
stays. Pre-packing off (INT8 393 MiB) makes INT8 about 4x slower; graph
optimisation below ``all`` drops the NCHWc / QDQ fusions (INT8 686 MiB).

A model may carry ORT session config entries its graph needs, as JSON in the
metadata key :data:`MODEL_SESSION_CONFIG` (only the keys of
:data:`MODEL_SESSION_KEYS`; any other is a user error naming the key). The
INT8 job writes ``{"session.qdqisint8allowed": "1"}`` when it quantised a
MatMul operand as int8 (rule 4 of :mod:`calibration.rewrites`): without it
ORT's x86 graph optimiser converts every int8 activation back to uint8 (its
``QDQS8ToU8Transformer``) and the MatMul runs on the slow uint8 x uint8
kernel again.

An INT8 model whose ``quantization`` metadata records 8-bit weights
(``reduce_range`` false) logs one warning when it runs on ORT's CPU kernels
of an x86 CPU without VNNI, where its uint8 x int8 products can saturate
(:func:`edge.profile.environment.int8_pairs_saturate`): calibrated on a VNNI
machine and deployed on an older one, it would lose accuracy silently.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from edge.errors import BackendError, ConfigError, InputError
from edge.runtime.model_file import read_model_header
from edge.runtime.providers import PREFERRED_PROVIDERS, ResolvedProviders, resolve_providers

if TYPE_CHECKING:  # pragma: no cover
    import onnxruntime

__all__ = ["DEFAULT_MEMORY", "MODEL_SESSION_CONFIG", "MODEL_SESSION_KEYS",
           "PREFERRED_PROVIDERS", "SessionMemory", "available_providers", "create_session",
           "select_providers"]

log = logging.getLogger(__name__)

_OPT_LEVELS = ("disable", "basic", "extended", "all")
#: Metadata key of the ORT session config entries a model asks for (a JSON object).
MODEL_SESSION_CONFIG = "ort_session_config"
#: The session config keys a model may set (module docstring).
MODEL_SESSION_KEYS = frozenset({"session.qdqisint8allowed"})


@dataclasses.dataclass(frozen=True)
class SessionMemory:
    """How an ONNX Runtime session holds its host memory (what ``create_session`` sets).

    Attributes:
        cpu_arena: ``enable_cpu_mem_arena``: the session's CPU allocator is a
            caching arena (ORT's default, growing in power-of-two steps).
        mem_pattern: ``enable_mem_pattern``: after the first run the session
            plans all activations into one block per run (ORT's default; off
            here: the block comes on top of what the first run left in the arena).
        prepacking: kernels keep pre-packed copies of their weights (MLAS
            GEMM layouts); off = ``session.disable_prepacking``.
        env_arena: use one process-wide CPU arena registered in the ORT
            environment (``session.use_env_allocators``) that extends by
            the requested size only (``kSameAsRequested``) instead of the
            session's own; shared by every session of the process.
        optimization: graph optimisation level: ``all`` (ORT_ENABLE_ALL,
            with the NCHWc layout transformer), ``extended``, ``basic``, ``disable``.
    """

    cpu_arena: bool = True
    mem_pattern: bool = False
    prepacking: bool = True
    env_arena: bool = False
    optimization: str = "all"

    def __post_init__(self) -> None:
        if self.optimization not in _OPT_LEVELS:
            raise ValueError(f"optimization {self.optimization!r} is not one of {_OPT_LEVELS}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


#: what every session gets unless the caller passes ``memory``: ORT's defaults but no
#: memory pattern (measured with ``tools/bench_memory.py``, see the module docstring)
DEFAULT_MEMORY = SessionMemory()

_ENV_ARENA_REGISTERED = False


def _register_env_arena(ort: Any) -> None:
    """Register the process-wide CPU arena (``kSameAsRequested``) once per process."""
    global _ENV_ARENA_REGISTERED
    if _ENV_ARENA_REGISTERED:
        return
    info = ort.OrtMemoryInfo("Cpu", ort.OrtAllocatorType.ORT_ARENA_ALLOCATOR, 0,
                             ort.OrtMemType.DEFAULT)
    # OrtArenaCfg(max_mem = 0: no limit, arena_extend_strategy = 1: kSameAsRequested,
    # initial_chunk_size_bytes = -1, max_dead_bytes_per_chunk = -1: ORT's defaults)
    ort.create_and_register_allocator(info, ort.OrtArenaCfg(0, 1, -1, -1))
    _ENV_ARENA_REGISTERED = True


def _memory_options(ort: Any, options: Any, memory: SessionMemory) -> None:
    """Apply ``memory`` to an ``onnxruntime.SessionOptions``."""
    levels = {"disable": ort.GraphOptimizationLevel.ORT_DISABLE_ALL,
              "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
              "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
              "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL}
    options.graph_optimization_level = levels[memory.optimization]
    options.enable_cpu_mem_arena = memory.cpu_arena
    options.enable_mem_pattern = memory.mem_pattern
    if not memory.prepacking:
        options.add_session_config_entry("session.disable_prepacking", "1")
    if memory.env_arena:
        _register_env_arena(ort)
        options.add_session_config_entry("session.use_env_allocators", "1")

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


def _thread_options(options: Any, threads: int | None, spinning: bool,
                    profile_prefix: str | None) -> None:
    """Intra-op threads, spinning and ORT's profiler on ``options`` (create_session's args)."""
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


def _warn_saturation(header: Any, resolved: ResolvedProviders) -> None:
    """Log a warning where an INT8 model with 8-bit weights runs on CPU kernels that can
    saturate (x86 without VNNI: :func:`edge.profile.environment.int8_pairs_saturate`)."""
    from edge.profile.environment import int8_pairs_saturate

    try:
        info = json.loads(header.metadata.get("quantization") or "{}")
    except ValueError:
        return
    if (isinstance(info, dict) and info.get("reduce_range") is False
            and info.get("target") == "cpu" and resolved.providers[0] == "CPUExecutionProvider"
            and int8_pairs_saturate()):
        log.warning("%s has 8-bit INT8 weights, and this CPU has no VNNI: ONNX Runtime's "
                    "uint8 x int8 products can saturate here (the smoke model lost 1.1 mIoU "
                    "instead of 0.3); re-calibrate on this CPU (edge-calibrate int8 picks "
                    "--reduce-range here)", header.path.name)


def _model_config(options: Any, header: Any) -> None:
    """The model's own session config entries (:data:`MODEL_SESSION_CONFIG`) on ``options``."""
    text = header.metadata.get(MODEL_SESSION_CONFIG)
    if not text:
        return
    try:
        entries = json.loads(text)
    except ValueError:
        entries = None
    if not isinstance(entries, dict):
        raise InputError(f"model {header.path}: metadata {MODEL_SESSION_CONFIG!r} is not a JSON "
                         f"object; re-create the model with edge-calibrate / edge-export")
    for key, value in entries.items():
        if key not in MODEL_SESSION_KEYS:
            raise InputError(f"model {header.path} asks for ONNX Runtime session option "
                             f"{key!r}, which dfm-edge does not set; re-create the model "
                             f"with this version's edge-calibrate")
        options.add_session_config_entry(key, str(value))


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
                   memory: SessionMemory | None = None,
                   profile_prefix: str | None = None,
                   save_optimised: str | os.PathLike[str] | None = None
                   ) -> onnxruntime.InferenceSession:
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
        memory: the session's memory settings (default :data:`DEFAULT_MEMORY`).
        profile_prefix: turn on ORT's per-node profiler, its trace written to
            ``<prefix>_<date>.json`` by ``session.end_profiling()``
            (:mod:`edge.profile.node_profile`).
        save_optimised: write the graph ORT optimised for these providers to this
            ``.onnx`` file when the session is created (ORT's
            ``optimized_model_filepath``; :func:`edge.profile.node_profile.optimised_graph`).

    Raises:
        InputError: missing/corrupt model, unavailable provider.
        ConfigError: the model needs the native ``dfm`` library and none is
            built (the message names ``edge-kernels build-op``).
    """
    ort = _ort()
    header = read_model_header(model_path)
    options = ort.SessionOptions()
    memory = DEFAULT_MEMORY if memory is None else memory
    _memory_options(ort, options, memory)
    options.log_severity_level = 3
    _thread_options(options, threads, spinning, profile_prefix)
    _model_config(options, header)
    if save_optimised is not None:
        options.optimized_model_filepath = str(save_optimised)
    if resolved is None:
        resolved = resolve_providers(providers, fp16=fp16, int8_table=int8_table,
                                     engine_cache=engine_cache, timing_cache=timing_cache,
                                     device_id=device_id)
    _warn_saturation(header, resolved)
    if header.uses_dfm_domain:
        options.register_custom_ops_library(str(_dfm_library(header.path, resolved, build)))
    try:
        session = ort.InferenceSession(str(header.path), options,
                                       **resolved.session_arguments())
        session.dfm_providers = resolved
        session.dfm_memory = memory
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
