"""The camera-to-mask pipeline for one frame: ``Pipeline.process(left, right_or_depth)``.

Stages (each timed, monotonic clock, milliseconds):

- ``disparity``: :func:`edge.geometry.disparity.frame_disparity`: a disparity
  given by the source, depth -> disparity (``d = fx B / Z``) for RGB-D input,
  or StereoSGBM/BM on a rectified pair (:mod:`edge.geometry.stereo`);
- ``geometry``: the disparity transformation (with the rig's fixed roll and
  road model when given) and, in model mode, the second modality and the
  model feed, by the shared input function :func:`edge.preprocess.frame_inputs`;
- ``inference``: the class map: the model (any :class:`edge.runtime.Runner`,
  an ONNX file opens as :class:`edge.runtime.OrtRunner`), or the
  geometry-only segmentation (:func:`edge.geometry.segment.segment_geometry`);
- ``post``: softmax, bilinear upsampling to the source resolution and the
  class map (:mod:`edge.postprocess`); one-hot probabilities in geometry mode.

:meth:`Pipeline.geometry_stage` (disparity + geometry) and
:meth:`Pipeline.inference_stage` (inference + post) are the two stages the
threaded runner overlaps; their job is the same in both modes.
:meth:`Pipeline.process` runs both. Torch-free: numpy, OpenCV, numba and
onnxruntime only.

Tested by ``tests/pipeline/test_api.py`` and ``tests/geometry/test_segment.py``.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from typing import Any

import numpy as np

from edge._kernels import kernels
from edge.data.frame import Frame
from edge.errors import ConfigError, InputError
from edge.geometry.anomaly import Persistence
from edge.geometry.disparity import DISPARITY_SOURCES, frame_disparity
from edge.geometry.segment import noise_sensor, segment_geometry
from edge.geometry.stereo import StereoMatcher
from edge.metadata import ModelMetadata, decision_outline, logits_of
from edge.pipeline.model import pipeline_runner
from edge.pipeline.pipeline_config import (
    GEOMETRY_CLASS_NAMES,
    METRIC_MODALITIES,
    PipelineConfig,
    default_intrinsics,
)
from edge.pipeline.priority import yield_priority
from edge.pipeline.result import PipelineResult, Prepared
from edge.rig import Rig, load_rig
from edge.runtime.protocol import Runner
from edge.runtime.providers import CPU as ORT_CPU

__all__ = [
    "DISPARITY_SOURCES",
    "GEOMETRY_CLASS_NAMES",
    "METRIC_MODALITIES",
    "Pipeline",
    "PipelineConfig",
    "PipelineResult",
    "Prepared",
    "default_intrinsics",
]

log = logging.getLogger("edge.pipeline")

# the runners' names for inference on the host's cores (OrtRunner, TorchRunner)
CPU_PROVIDERS = (ORT_CPU, "torch-cpu")


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1e3


class Pipeline:
    """Stereo or RGB-D frames -> drivable area and road anomalies.

    Args:
        model: ``.onnx`` file written by edge-export (opened with ONNX
            Runtime), or any :class:`edge.runtime.Runner` (an ``OrtRunner``,
            a ``TorchRunner``, your own); None = geometry-only mode.
        rig: rig file path or :class:`edge.rig.Rig`; None = the source's (or
            :func:`default_intrinsics`) camera model, unrectified input.
        config: :class:`PipelineConfig` (defaults when None).
        intrinsics: ``kernels.Intrinsics`` of the input images; overrides the
            rig's (for datasets that carry their own).
        precompile: compile (or load from numba's cache) the geometry kernels
            now, so the first frame pays no JIT.
        numba_cache: numba cache directory (see ``kernels.configure_cache``).

    Attributes:
        runner: the model's :class:`edge.runtime.Runner`, or None (geometry mode).
        metadata: the model's :class:`edge.metadata.ModelMetadata`, or None.
        roll: the fixed roll (radians; the config's, else the rig's), or None.
        road: the rig's calibrated road model (a0 pixels, a1 pixels per pixel)
            the disparity transformation falls back on when its fit is
            degraded (both modes), or None.

    Raises:
        InputError: unreadable model, a model without dfm-edge metadata, a
            model whose inputs disagree with its metadata.
        ConfigError: bad rig file or settings.
    """

    def __init__(self, model: str | os.PathLike[str] | Runner | None = None,
                 rig: str | os.PathLike[str] | Rig | None = None, *,
                 config: PipelineConfig | None = None, intrinsics: Any = None,
                 precompile: bool = True,
                 numba_cache: str | os.PathLike[str] | None = None) -> None:
        self.config = config or PipelineConfig()
        if numba_cache is not None:
            try:
                kernels.configure_cache(numba_cache)
            except (RuntimeError, OSError) as exc:
                raise ConfigError(f"numba cache {numba_cache}: {exc}") from None
        self.rig: Rig | None = load_rig(rig) if isinstance(rig, (str, os.PathLike)) else rig
        self._intrinsics = intrinsics
        try:
            self.dt_options = kernels.DTOptions().replace(**dict(self.config.dt))
        except TypeError as exc:
            raise ConfigError(f"dt option: {exc}") from None
        self.roll = self.config.roll if self.config.roll is not None else (
            self.rig.roll if self.rig is not None else None)
        road = self.rig.road if self.rig is not None else None
        self.road: tuple[float, float] | None = (
            (float(road.a0), float(road.a1)) if road is not None else None)
        self.matcher = StereoMatcher(self.config.stereo)
        self.runner: Runner | None = None
        self.metadata: ModelMetadata | None = None
        self.model_path: str | None = None
        self.decision: tuple[int, float] | None = None
        self.outline = False
        if model is not None:
            self.runner = pipeline_runner(model, providers=self.config.providers,
                                          threads=self.config.threads,
                                          provider_options=self.config.provider_options)
            self.metadata, self.model_path = self.runner.metadata, str(self.runner.name)
            self.decision, self.outline = decision_outline(self.metadata, self.config.decision,
                                                           self.config.outline)
        geo = self.config.geometry
        # rule 5 of the geometry mode (sequences): frames reach inference_stage in order
        self.persistence = (Persistence(geo.persist_k, geo.persist_n)
                            if self.runner is None and geo.persist_k > 1 else None)
        self.precompile_s: float | None = None
        if precompile:
            # cuda=None: the CUDA kernels too where numba sees a GPU; this also probes the
            # device once, which the first frame would otherwise pay for (~0.5 s)
            report = kernels.precompile(cuda=None)
            self.precompile_s = float(report["seconds"])
            log.info("numba kernels ready in %.2f s (%s; cache: %s)", self.precompile_s,
                     "CPU and CUDA" if report["cuda"] else "CPU", report["cache_dir"])

    # ------------------------------------------------------------------ model
    @property
    def mode(self) -> str:
        """``"model"`` with a model, ``"geometry"`` without."""
        return "model" if self.runner is not None else "geometry"

    @property
    def class_names(self) -> tuple[str, ...]:
        return tuple(self.metadata.class_names) if self.metadata else GEOMETRY_CLASS_NAMES

    @property
    def modality(self) -> str:
        """The second modality computed per frame (``tdisp`` in geometry mode)."""
        return self.metadata.second_modality if self.metadata else "tdisp"

    def check_source(self, description: str, *, provides: frozenset[str] | set[str],
                     calibrated: bool) -> None:
        """Raise InputError when a source cannot feed this pipeline.

        Args:
            description: the source in words (``"camera 0"``), for messages.
            provides: what its frames carry: a subset of ``{"stereo",
                "depth", "disparity"}``.
            calibrated: whether its intrinsics are real (a rig or a dataset's).
        """
        if not provides:
            raise InputError(f"{description} provides neither a stereo pair nor depth; use a "
                             f"side-by-side stereo source, an RGB-D camera or a dataset with "
                             f"depth")
        if self.config.disparity == "stereo" and "stereo" not in provides:
            raise InputError(f"--disparity stereo needs a stereo pair, but {description} "
                             f"has no right images; use --disparity auto")
        if self.config.disparity == "depth" and not provides & {"depth", "disparity"}:
            raise InputError(f"--disparity depth needs depth, but {description} provides a "
                             f"stereo pair only; use --disparity auto")
        if self.modality in METRIC_MODALITIES and not (calibrated or self.rig is not None):
            channels = kernels.MODALITY_CHANNELS[self.modality]
            raise InputError(f"the model needs the {self.modality!r} modality ({channels} "
                             f"channel(s)), which needs calibrated intrinsics; {description} "
                             f"has none: pass --rig rig.yaml")

    @property
    def inference_on_cpu(self) -> bool:
        """Whether the model (if any) runs on the CPU (ONNX Runtime's CPU provider, torch-cpu)."""
        return self.runner is not None and self.runner.providers[0] in CPU_PROVIDERS

    def configure_geometry_thread(self) -> int | None:
        """Set the geometry stage's nice value and thread counts (numba, OpenCV).

        Called by the runner in its geometry thread. The nice value and
        numba's count are the calling thread's; OpenCV's count (the stereo
        matcher's pool) is process-wide, and :func:`edge.pipeline.loop.run`
        restores it when the run ends.

        Returns:
            numba's thread count set, or None when the libraries' defaults stay.
        """
        if self.config.geometry_nice:
            yield_priority(self.config.geometry_nice)
        n = self.config.geometry_threads
        if n is not None:
            import cv2

            cv2.setNumThreads(n)
        elif self.inference_on_cpu:
            n = 1                                     # numba only (see PipelineConfig)
        else:
            return None
        import numba

        n = min(n, numba.config.NUMBA_NUM_THREADS)
        numba.set_num_threads(n)
        return n

    # ------------------------------------------------------------------ frames
    def intrinsics_for(self, width: int, height: int) -> Any:
        """Intrinsics of (width, height) input: explicit > rig > :func:`default_intrinsics`."""
        if self._intrinsics is not None:
            return self._intrinsics
        if self.rig is not None:
            self.rig.check_image_size(width, height, "the input")
            return self.rig.intrinsics()
        return default_intrinsics(width, height)

    def make_frame(self, left_rgb: np.ndarray, right_or_depth: np.ndarray | None = None, *,
                   disparity: np.ndarray | None = None, timestamp: float | None = None,
                   name: str = "frame", intrinsics: Any = None) -> Frame:
        """Build a :class:`Frame` from arrays (see :meth:`process` for their layout)."""
        if not (isinstance(left_rgb, np.ndarray) and left_rgb.ndim == 3
                and left_rgb.shape[2] == 3 and left_rgb.dtype == np.uint8 and left_rgb.size):
            raise InputError(f"left image must be (H, W, 3) uint8 RGB, got "
                             f"{getattr(left_rgb, 'shape', None)} "
                             f"{getattr(left_rgb, 'dtype', type(left_rgb).__name__)}")
        h, w = left_rgb.shape[:2]
        intr = intrinsics if intrinsics is not None else self.intrinsics_for(w, h)
        right = depth = None
        if right_or_depth is not None:
            other = np.asarray(right_or_depth)
            if other.ndim == 3:
                right = other
            elif other.ndim == 2 and other.dtype == np.uint16:
                scale = self.rig.depth.scale if self.rig is not None and self.rig.depth else 1e-3
                depth = other.astype(np.float32) * np.float32(scale)
            elif other.ndim == 2 and other.dtype.kind == "f":
                depth = other.astype(np.float32, copy=False)
            else:
                raise InputError(f"right_or_depth must be a (H, W, 3) uint8 right image, "
                                 f"(H, W) float depth in metres or (H, W) uint16 depth counts; "
                                 f"got {other.shape} {other.dtype}")
        if disparity is not None:
            disparity = np.asarray(disparity, dtype=np.float32)
        return Frame(name=name, rgb=left_rgb, intrinsics=intr, right=right, depth=depth,
                     disparity=disparity, timestamp=timestamp)

    def geometry_stage(self, frame: Frame) -> Prepared:
        """The geometry stage of one frame: disparity, DT and (model mode) the model feed.

        The DT falls back on the rig's road model (:attr:`road`) when its own
        fit is degraded, in both modes.

        Raises:
            InputError: the frame has no usable geometry or malformed arrays.
        """
        t0 = time.perf_counter()
        disparity = frame_disparity(frame, self.config.disparity, self.matcher)
        t_disp = _ms(t0)
        t1 = time.perf_counter()
        feed = None
        try:
            if self.metadata is not None:
                from edge.preprocess import frame_inputs

                bundle = frame_inputs(dataclasses.replace(frame, disparity=disparity),
                                      self.metadata, roll=self.roll, road=self.road,
                                      options=self.dt_options)
                feed, dt = bundle.feed, bundle.modality.dt
            else:
                dt = kernels.transform_disparity(disparity, roll=self.roll,
                                                 options=self.dt_options, road=self.road)
        except (ValueError, TypeError) as exc:
            raise InputError(f"frame {frame.name!r}: {exc}") from None
        return Prepared(frame, disparity, dt, feed, {"disparity": t_disp, "geometry": _ms(t1)})

    def inference_stage(self, prepared: Prepared, *,
                        camera_reasons: list[str] | None = None) -> PipelineResult:
        """The inference stage of a prepared frame: the class map, in both modes.

        Model mode: the runner's logits, softmax, bilinear upsampling to the
        source resolution, argmax or the model's operating point
        (``PipelineConfig.decision``), the anomalies' outlines cut by colour
        where ``PipelineConfig.outline`` says so. Geometry mode:
        :func:`edge.geometry.segment.segment_geometry` on the frame's
        disparity and DT, one-hot probabilities.

        Args:
            prepared: the :meth:`geometry_stage` output.
            camera_reasons: why the camera makes this frame unreliable
                (``"camera read failures"``), added to the result's reasons.
        """
        from edge.postprocess import class_map, colour_outline, softmax, to_source_resolution

        frame, timings = prepared.frame, dict(prepared.timings_ms)
        t0 = time.perf_counter()
        probs: np.ndarray | None = None
        if self.runner is not None:
            logits = logits_of(self.runner.infer(prepared.feed), self.runner.name)
            timings["inference"] = _ms(t0)
            t1 = time.perf_counter()
            probs = to_source_resolution(softmax(logits[0], axis=0), *frame.shape)
            classes = class_map(probs, self.decision)
            if self.outline:
                classes = colour_outline(classes, probs, frame.rgb, self.metadata.anomaly_index,
                                         self.metadata.input_width)
        else:
            classes = segment_geometry(frame.rgb, prepared.disparity, prepared.dt,
                                       self.config.geometry, intrinsics=frame.intrinsics,
                                       sensor=noise_sensor(frame, self.config.disparity)).classes
            if self.persistence is not None:
                anomaly = self.persistence.update(classes == 2)
                # not confirmed yet: not an anomaly, and not claimed drivable either
                classes[(classes == 2) & ~anomaly] = 0
            timings["inference"] = _ms(t0)
            t1 = time.perf_counter()
            if self.config.probabilities:
                probs = (classes[None] == np.arange(len(self.class_names), dtype=np.uint8)
                         [:, None, None]).astype(np.float32)
        timings["post"] = _ms(t1)
        dt = prepared.dt
        reasons = ([] if dt.ok else [dt.status]) + list(camera_reasons or ())
        return PipelineResult(
            name=frame.name, classes=classes,
            probabilities=probs if self.config.probabilities else None,
            tdisp=dt.tdisp, disparity=prepared.disparity, roll=float(dt.roll),
            road=(float(dt.coeffs[0]), float(dt.coeffs[1])), status=dt.status,
            degraded=bool(reasons), reasons=reasons, mode=self.mode,
            class_names=self.class_names, timings_ms=timings, timestamp=frame.timestamp)

    def process_frame(self, frame: Frame) -> PipelineResult:
        """All stages of one :class:`Frame`."""
        return self.inference_stage(self.geometry_stage(frame))

    def process(self, left_rgb: np.ndarray, right_or_depth: np.ndarray | None = None, *,
                disparity: np.ndarray | None = None, timestamp: float | None = None,
                name: str = "frame") -> PipelineResult:
        """Classify one frame.

        Args:
            left_rgb: (H, W, 3) uint8 RGB left image (rectified for stereo).
            right_or_depth: (H, W, 3) uint8 RGB right image of a rectified
                pair; or (H, W) float32 depth in metres; or (H, W) uint16
                depth counts (times the rig's ``depth.scale``, default 1 mm);
                0 = invalid depth. May be None when ``disparity`` is given.
            disparity: (H, W) float32 disparity, pixels (0 = invalid), if the
                caller already has one.
            timestamp: capture time, seconds.
            name: frame name carried into the result.

        Returns:
            :class:`PipelineResult` at the source resolution.

        Raises:
            InputError: malformed arrays or no geometry to work with.
        """
        frame = self.make_frame(left_rgb, right_or_depth, disparity=disparity,
                                timestamp=timestamp, name=name)
        return self.process_frame(frame)

    def describe(self) -> dict[str, Any]:
        """The resolved settings, for ``run.yaml``."""
        out: dict[str, Any] = {
            "mode": self.mode,
            "model": self.model_path,
            "modality": self.modality,
            "class_names": list(self.class_names),
            "disparity": self.config.disparity,
            "roll": self.roll,
            "stereo": dataclasses.asdict(self.config.stereo),
            "stereo_resolved": dict(self.matcher.params) or None,
            "dt": dataclasses.asdict(self.dt_options),
            "providers": list(self.runner.providers) if self.runner is not None else None,
            "provider_settings": getattr(self.runner, "provider_settings", None),
            "threads": self.config.threads,
            "geometry_threads": self.config.geometry_threads,
            "geometry_nice": self.config.geometry_nice,
        }
        if self.mode == "geometry":
            out["geometry"] = dataclasses.asdict(self.config.geometry)
        if self.metadata is not None:
            out["metadata"] = self.metadata.to_dict()
            out["decision"] = "argmax" if self.decision is None else {
                "class": self.class_names[self.decision[0]], "threshold": self.decision[1]}
            out["outline"] = "colour" if self.outline else "none"
        if self.rig is not None:
            out["rig"] = {"kind": self.rig.kind, "image_size": list(self.rig.image_size),
                          "baseline": self.rig.baseline, "roll": self.rig.roll}
        return out
