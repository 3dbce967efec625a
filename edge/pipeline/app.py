"""One call from command-line settings to a finished run: :func:`execute` (what edge-run calls).

:func:`pipeline_config` turns ``--set`` overrides and edge-run's own flags
(``--stereo``, ``--disparity``, ``--roll``, ``--threads``,
``--anomaly-threshold``, ``--providers``) into a :class:`PipelineConfig`;
:func:`execute` resolves the rig file, builds the source
(:func:`edge.pipeline.sources.make_source`) and the pipeline, runs the
start-up checks (:func:`edge.pipeline.preflight.preflight`) and
:func:`edge.pipeline.loop.run`, and returns its summary.

Tested by ``tests/pipeline/test_app.py`` and ``tests/cli/test_run.py``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from edge.errors import ConfigError, InputError
from edge.overrides import apply_overrides
from edge.pipeline.core import Pipeline
from edge.pipeline.loop import RunOptions, RunSummary, run
from edge.pipeline.outdir import claimed
from edge.pipeline.pipeline_config import PipelineConfig
from edge.pipeline.preflight import preflight
from edge.pipeline.signals import StopSignals
from edge.pipeline.sources.factory import SOURCE_KINDS, SourceSpec, make_source
from edge.rig import load_rig

__all__ = ["FLAG_KEYS", "MAX_SIDE", "SOURCE_KINDS", "SourceSpec", "execute", "parse_size",
           "pipeline_config"]

log = logging.getLogger("edge.pipeline")

_TOP_KEYS = ("disparity", "roll", "threads", "geometry_threads", "geometry_nice",
             "probabilities", "decision", "outline")
#: edge-run's flags that set a ``--set`` key: keyword of :func:`pipeline_config` -> key.
FLAG_KEYS = {"stereo": "stereo.method", "disparity": "disparity", "roll": "roll",
             "threads": "threads", "anomaly_threshold": "geometry.anomaly_threshold"}


#: Largest ``--size`` side, pixels (8K; a larger frame is a typo, and its buffers an OOM).
MAX_SIDE = 8192


def parse_size(text: str | None, what: str = "--size") -> tuple[int, int] | None:
    """``"640x480"`` -> (640, 480) (width x height); None stays None.

    Raises:
        InputError: not WIDTHxHEIGHT, a zero side, or a side over :data:`MAX_SIDE`.
    """
    if text is None:
        return None
    w, sep, h = str(text).lower().partition("x")
    if not sep or not w.strip().isdigit() or not h.strip().isdigit() or not int(w) or not int(h):
        raise InputError(f"{what} {text!r}: expected WIDTHxHEIGHT in pixels, e.g. 640x480")
    if max(int(w), int(h)) > MAX_SIDE:
        raise InputError(f"{what} {text}: a side over {MAX_SIDE} px; use at most "
                         f"{MAX_SIDE}x{MAX_SIDE} (e.g. 640x480)")
    return int(w), int(h)


def pipeline_config(overrides: Mapping[str, Any] | None = None, *,
                    base: PipelineConfig | None = None, stereo: str | None = None,
                    disparity: str | None = None, roll: float | None = None,
                    threads: int | None = None, anomaly_threshold: float | None = None,
                    providers: str | Sequence[str] | None = None) -> PipelineConfig:
    """A :class:`PipelineConfig` with ``--set`` overrides and edge-run's flags applied.

    Keys: ``stereo.<field>`` (``StereoConfig``), ``geometry.<field>``
    (``GeometryConfig``), ``dt.<field>`` (``kernels.DTOptions``) and the
    top-level ``disparity``, ``roll``, ``threads``, ``geometry_threads``,
    ``geometry_nice``, ``probabilities``, ``decision``, ``outline``.

    Args:
        overrides: ``--set`` key -> value.
        base: the config to start from (defaults when None).
        stereo, disparity, roll, threads, anomaly_threshold: the flags of
            the same names; each given one sets its key (:data:`FLAG_KEYS`)
            and wins over ``overrides``. ``roll`` in radians,
            ``anomaly_threshold`` in pixels.
        providers: ONNX Runtime execution providers, a comma-separated string
            (``"cuda,cpu"``) or a sequence; None or empty: the default order.

    Raises:
        ConfigError: unknown key (with the closest one) or a bad value.
    """
    cfg = base or PipelineConfig()
    flags = {"stereo": stereo, "disparity": disparity, "roll": roll, "threads": threads,
             "anomaly_threshold": anomaly_threshold}
    values = dict(overrides or {})
    values.update({FLAG_KEYS[k]: v for k, v in flags.items() if v is not None})
    groups: dict[str, dict[str, Any]] = {"stereo": {}, "geometry": {}, "dt": {}, "": {}}
    for key, value in values.items():
        prefix, dot, name = str(key).partition(".")
        if dot and prefix in groups:
            groups[prefix][name] = value
        elif not dot and key in _TOP_KEYS:
            groups[""][key] = value
        else:
            raise ConfigError(f"--set {key}: unknown key; use stereo.<field>, geometry.<field>, "
                              f"dt.<field> or one of {', '.join(_TOP_KEYS)}")
    stereo_cfg = apply_overrides(cfg.stereo, groups["stereo"], source="--set stereo.*")
    geometry = apply_overrides(cfg.geometry, groups["geometry"], source="--set geometry.*")
    dt = dict(cfg.dt)
    if groups["dt"]:
        from edge._kernels import kernels

        checked = apply_overrides(kernels.DTOptions(), {**dt, **groups["dt"]},
                                  source="--set dt.*")
        dt = {k: getattr(checked, k) for k in {**dt, **groups["dt"]}}
    cfg = apply_overrides(cfg, groups[""], source="--set")
    cfg = dataclasses.replace(cfg, stereo=stereo_cfg, geometry=geometry, dt=dt)
    if providers:
        names = providers.split(",") if isinstance(providers, str) else providers
        cfg = dataclasses.replace(cfg, providers=tuple(x.strip() for x in names))
    return cfg


def _check_paths(spec: SourceSpec, model: str | os.PathLike[str] | None) -> None:
    """A folder given where a file is expected is its own error, not "does not exist"."""
    if spec.kind == "video" and spec.value is not None and Path(spec.value).is_dir():
        raise InputError(f"--video {spec.value} is a folder; pass a side-by-side stereo video "
                         f"file (or --images {spec.value} for a dataset folder)")
    if model is not None and Path(model).is_dir():
        raise InputError(f"--model {model} is a folder; pass the .onnx file edge-export wrote")


def execute(spec: SourceSpec, *, model: str | os.PathLike[str] | None = None,
            rig: str | os.PathLike[str] | None = None,
            config: PipelineConfig | None = None, options: RunOptions | None = None,
            numba_cache: str | os.PathLike[str] | None = None,
            handle_signals: bool = False, signals: StopSignals | None = None) -> RunSummary:
    """Claim the output folder, open the source, build the pipeline, check, run.

    Order: the paths and ``--out`` first (:class:`edge.pipeline.outdir.OutDir`:
    writable, not held by another run, no earlier run unless ``overwrite``),
    then the rig, the source, the model and kernels, then every start-up
    check (:func:`edge.pipeline.preflight.preflight`); only then does the
    run write anything. A failed start leaves nothing (the claim removes
    what it made).

    Args:
        spec: the source (:func:`edge.pipeline.sources.make_source`).
        model: the ``.onnx`` model; None = geometry-only mode.
        rig: the rig file.
        config: the pipeline's settings (:func:`pipeline_config`).
        options: how the run is driven and what it writes.
        numba_cache: numba kernel cache directory.
        handle_signals: SIGINT/SIGTERM stop the run cleanly (main thread),
            unless ``signals`` is given.
        signals: the caller's installed :class:`StopSignals` (edge-run installs
            them before anything loads; a signal during start-up raises
            :class:`edge.pipeline.signals.Interrupted`).

    Raises:
        InputError / ConfigError: bad source, model, rig, output folder or
            settings (exit 2).
        BackendError: the source was lost for good (exit 1).
        Interrupted: a stop signal arrived during start-up (nothing written).
    """
    opts = options or RunOptions()
    with contextlib.ExitStack() as stack:
        if signals is None and handle_signals:
            signals = stack.enter_context(StopSignals())
        checkpoint = signals.checkpoint if signals is not None else _no_checkpoint
        checkpoint()
        _check_paths(spec, model)
        claim = stack.enter_context(claimed(opts.out_dir, overwrite=opts.overwrite,
                                            min_free_mb=opts.min_free_mb))
        if opts.out_dir is None and opts.serve is None and not opts.show:
            log.warning("no --out, --serve or --show: results are computed and summarised "
                        "only")
        rig_obj = load_rig(rig) if rig is not None else None
        source = make_source(spec, rig=rig_obj, frames=opts.frames)
        source.open()
        stack.callback(source.close)
        checkpoint()
        _log_source(spec, source, rig_obj)
        pipe = Pipeline(model, rig_obj, config=config, numba_cache=numba_cache)
        _log_pipeline(pipe)
        ready = preflight(source, pipe, opts, checkpoint=checkpoint)
        extra = {"request": {"source": spec.describe(),
                             "model": str(model) if model else None,
                             "rig": str(Path(rig)) if rig else None}}
        return run(source, pipe, opts, signals=signals, ready=ready, claim=claim,
                   config=extra)


def _no_checkpoint() -> None:
    return None


def _log_source(spec: SourceSpec, source: Any, rig_obj: Any) -> None:
    if rig_obj is None and not source.calibrated:
        log.info("no --rig: %s is used unrectified with default intrinsics (fx = fy = "
                 "0.75 x width, principal point at the centre, baseline 0.12 m) and a "
                 "per-frame roll fit", source.description)
    elif rig_obj is None:
        log.info("no --rig: %s uses its own intrinsics and a per-frame roll fit",
                 source.description)
    if rig_obj is not None and spec.kind in ("images", "demo"):
        log.info("--rig with %s: only its roll and road model are used (the frames carry "
                 "their own intrinsics)", source.description)


def _log_pipeline(pipe: Pipeline) -> None:
    if pipe.mode == "geometry":
        log.info("no --model: geometry-only mode (drivable = road-level ground ahead, "
                 "anomaly = T-Disp departing from delta on the road; mode: geometry)")
    else:
        log.info("model %s: %s, %s modality, %dx%d input, providers %s", pipe.model_path,
                 pipe.metadata.setup, pipe.modality, pipe.metadata.input_width,
                 pipe.metadata.input_height, ",".join(pipe.runner.providers))
