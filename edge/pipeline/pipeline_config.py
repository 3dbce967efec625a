"""The pipeline's settings: :class:`PipelineConfig` and the camera model of an uncalibrated source.

Tested by ``tests/pipeline/test_api.py`` and ``tests/cli/test_run.py``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from edge._kernels import kernels
from edge.errors import ConfigError
from edge.geometry.disparity import DISPARITY_SOURCES
from edge.geometry.segment import GeometryConfig
from edge.geometry.stereo import StereoConfig
from edge.metadata import parse_decision, parse_outline

__all__ = [
    "DISPARITY_SOURCES",
    "GEOMETRY_CLASS_NAMES",
    "METRIC_MODALITIES",
    "PipelineConfig",
    "default_intrinsics",
]

#: Modalities that need metric intrinsics (focal length, principal point, baseline).
METRIC_MODALITIES = frozenset({"normal", "elevation", "hha"})
#: Class names of the geometry-only mode (GMRP's classes).
GEOMETRY_CLASS_NAMES = ("background", "drivable", "anomaly")


def default_intrinsics(width: int, height: int, baseline: float = 0.12) -> Any:
    """Placeholder intrinsics of an uncalibrated camera: fx = fy = 0.75 width, centred.

    Good enough for the T-Disp and disparity modalities and the geometry-only
    mode (which never use metric scale); metric modalities need a rig file.
    """
    return kernels.Intrinsics(0.75 * width, 0.75 * width, (width - 1) / 2.0,
                              (height - 1) / 2.0, baseline)


@dataclasses.dataclass(frozen=True)
class PipelineConfig:
    """Resolved pipeline settings (saved beside the outputs as ``run.yaml``).

    Attributes:
        stereo: stereo matcher settings.
        geometry: geometry-only mode settings.
        dt: overrides of ``kernels.DTOptions`` fields (``{"delta": 30.0}``).
        disparity: one of :data:`DISPARITY_SOURCES`.
        roll: fixed rig roll, radians (overrides the rig's); None = the rig's
            roll, or fitted per frame without one.
        providers: ONNX Runtime execution providers (None: TensorRT > CUDA > CPU).
        provider_options: keyword arguments of ``edge.runtime.resolve_providers``
            (``fp16``, ``int8_table``, ``engine_cache``, ``timing_cache``,
            ``device_id``; edge-run's ``--fp16``, ``--engine-cache`` ...).
        threads: ONNX Runtime intra-op threads (None: its default).
        geometry_threads: threads of the geometry stage when the threaded
            runner overlaps it with inference: numba's (per thread) and
            OpenCV's (the stereo matcher's pool; process-wide, restored when
            the run ends). None = numba 1 while the model runs on the CPU (its
            threads already fill every core; measured +2-3 % pipeline FPS on 2
            cores) and OpenCV's default: one OpenCV thread spends 17 ms of CPU
            per 320x480 SGBM frame against 17-27 ms on two, but the pipeline's
            FPS measured the same (``tools/bench_pipeline.py --compare
            "default;geometry_threads=1"``). Geometry mode and GPU providers:
            the libraries' defaults. The DT and modality kernels are serial
            (``kernels/modalities_cpu.py``: a parallel region stalled on a
            shared 2-core machine), so numba's count reaches only numba code
            that runs in parallel.
        geometry_nice: the geometry thread's Linux nice value (0-19; higher
            yields more of the cores to inference) when the threaded runner
            overlaps it with inference (:mod:`edge.pipeline.priority`); 0 =
            as inference.
        probabilities: keep the (K, H, W) class probabilities in results.
        decision: how a model's pixels get their class
            (:func:`edge.metadata.decision_point`): ``model`` (the model's
            operating point, argmax without one), ``argmax``, or an anomaly
            probability threshold (``--set decision=0.8``).
        outline: how a model's anomaly outlines are drawn
            (:func:`edge.metadata.decision_outline`): ``model`` (cut by colour,
            :func:`edge.postprocess.colour_outline`, where the model has an
            ``outline_prob``, at that threshold), ``colour`` (always), ``none``.
    """

    stereo: StereoConfig = dataclasses.field(default_factory=StereoConfig)
    geometry: GeometryConfig = dataclasses.field(default_factory=GeometryConfig)
    dt: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    disparity: str = "auto"
    roll: float | None = None
    providers: tuple[str, ...] | None = None
    provider_options: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    threads: int | None = None
    geometry_threads: int | None = None
    geometry_nice: int = 0
    probabilities: bool = True
    decision: str = "model"
    outline: str = "model"

    def __post_init__(self) -> None:
        parse_decision(self.decision)
        parse_outline(self.outline)
        if self.disparity not in DISPARITY_SOURCES:
            raise ConfigError(f"disparity={self.disparity!r} is not one of "
                              f"{', '.join(DISPARITY_SOURCES)}")
        if self.roll is not None and not (math.isfinite(self.roll)
                                          and abs(self.roll) <= math.pi / 4):
            raise ConfigError(f"roll={self.roll} must be a finite angle under 45 deg, in "
                              f"radians (e.g. 0.02)")
        for name in ("threads", "geometry_threads"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise ConfigError(f"{name}={value} must be >= 1")
        if not 0 <= self.geometry_nice <= 19:
            raise ConfigError(f"geometry_nice={self.geometry_nice} must be a nice value "
                              f"from 0 (as inference) to 19 (yield the most)")
