"""The ONNX Runtime :class:`~edge.runtime.protocol.Runner`: validated ``infer(feed) -> outputs``.

Input names, shapes and dtypes come from the session, never hard-coded; a
feed that does not match gets a one-line :class:`InputError`. Each call's
wall time (monotonic clock) is appended to ``timings_ms``, which the profiler
and the pipeline consume.

Tested by ``tests/runtime/test_session.py`` and ``tests/models/test_torch_runner.py``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from edge.metadata import ModelMetadata
from edge.runtime.protocol import TensorSpec, check_feed
from edge.runtime.session import create_session

__all__ = ["OrtRunner"]

_ORT_TYPES = {"tensor(float)": np.float32, "tensor(float16)": np.float16,
              "tensor(double)": np.float64, "tensor(int64)": np.int64,
              "tensor(int32)": np.int32, "tensor(uint8)": np.uint8, "tensor(int8)": np.int8,
              "tensor(bool)": np.bool_}


def _spec(node) -> TensorSpec:
    shape = tuple(d if isinstance(d, int) else (d or None) for d in node.shape)
    return TensorSpec(node.name, shape, np.dtype(_ORT_TYPES.get(node.type, np.float32)))


class OrtRunner:
    """Run a model file (or an existing session) with validated feeds.

    Args:
        model: ``.onnx`` path or an ``onnxruntime.InferenceSession``.
        providers, threads, spinning: passed to :func:`edge.runtime.create_session`.
        provider_options: keyword arguments of :func:`edge.runtime.providers.resolve_providers`
            (``fp16``, ``int8_table``, ``engine_cache``, ``timing_cache``, ``device_id``).
        resolved: providers already resolved (wins over ``providers`` and the options).

    Attributes:
        name: the model path (``"<session>"`` for a session passed in).
        inputs, outputs: :class:`TensorSpec` lists from the session.
        metadata: the model's :class:`ModelMetadata`, or None when the file
            has none (a graph not written by edge-export).
        timings_ms: wall time of every :meth:`infer` call.
        provider_settings: the resolved providers and options
            (``ResolvedProviders.to_dict()``) with the session's
            :class:`edge.runtime.session.SessionMemory` under ``memory``, or
            None for a session passed in that ``create_session`` did not make.
    """

    def __init__(self, model: str | os.PathLike[str] | Any, *,
                 providers: Sequence[str] | None = None, threads: int | None = None,
                 spinning: bool = True, provider_options: Mapping[str, Any] | None = None,
                 resolved: Any = None) -> None:
        if isinstance(model, (str, os.PathLike)):
            self.session = create_session(model, providers=providers, threads=threads,
                                          spinning=spinning, resolved=resolved,
                                          **dict(provider_options or {}))
            self.name = str(model)
        else:
            self.session = model
            self.name = "<session>"
        self.inputs = [_spec(i) for i in self.session.get_inputs()]
        self.outputs = [_spec(o) for o in self.session.get_outputs()]
        props = self.session.get_modelmeta().custom_metadata_map
        self.metadata = ModelMetadata.from_props(props, source=self.name) if props else None
        self.timings_ms: list[float] = []
        settings = getattr(self.session, "dfm_providers", None)
        self.provider_settings: dict[str, Any] | None = (
            settings.to_dict() if settings is not None else None)
        memory = getattr(self.session, "dfm_memory", None)
        if self.provider_settings is not None and memory is not None:
            self.provider_settings["memory"] = memory.to_dict()

    @property
    def providers(self) -> list[str]:
        return list(self.session.get_providers())

    def __enter__(self) -> OrtRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Drop the session (its memory is freed with the last reference)."""
        self.session = None

    def check_feed(self, feed: Mapping[str, np.ndarray]) -> None:
        """Raise InputError unless ``feed`` has exactly the model's inputs, shapes, dtypes."""
        check_feed(self.inputs, feed)

    def infer(self, feed: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Run once; returns output name -> array. Records the wall time."""
        self.check_feed(feed)
        t0 = time.perf_counter()
        values = self.session.run(None, dict(feed))
        self.timings_ms.append((time.perf_counter() - t0) * 1e3)
        return {spec.name: v for spec, v in zip(self.outputs, values)}
