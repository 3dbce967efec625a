"""edge/pipeline/app.py: edge-run's flags and --set keys -> PipelineConfig; execute."""

from __future__ import annotations

import logging

import pytest

from edge.errors import ConfigError
from edge.pipeline.app import FLAG_KEYS, SourceSpec, execute, pipeline_config
from edge.pipeline.options import RunOptions


def test_flags_set_their_keys_and_win_over_set():
    cfg = pipeline_config({"roll": 0.01, "stereo.method": "sgbm", "dt.delta": 25.0,
                           "geometry.weak_threshold": 0.4},
                          stereo="bm", disparity="stereo", roll=0.02, threads=2,
                          anomaly_threshold=1.5, providers="cpu, cuda")
    assert cfg.stereo.method == "bm" and cfg.disparity == "stereo" and cfg.roll == 0.02
    assert cfg.threads == 2 and cfg.geometry.anomaly_threshold == 1.5
    assert cfg.geometry.weak_threshold == 0.4 and cfg.dt == {"delta": 25.0}
    assert cfg.providers == ("cpu", "cuda")
    assert set(FLAG_KEYS) == {"stereo", "disparity", "roll", "threads", "anomaly_threshold"}


def test_absent_flags_leave_the_overrides_and_defaults():
    cfg = pipeline_config({"roll": 0.01})
    assert cfg.roll == 0.01 and cfg.stereo.method == "sgbm" and cfg.providers is None
    assert pipeline_config(providers="").providers is None
    assert pipeline_config(providers=["CPUExecutionProvider"]).providers == (
        "CPUExecutionProvider",)
    with pytest.raises(ConfigError, match="--set delta: unknown key"):
        pipeline_config({"delta": 1.0})
    with pytest.raises(ConfigError, match="geometry.weak_threshold"):
        pipeline_config({"geometry.weak_threshold": 2.0}, anomaly_threshold=1.0)


def test_matching_settings_round_trip_through_set_and_run_yaml():
    import dataclasses

    import yaml

    from edge.geometry.stereo import StereoConfig
    from edge.pipeline import Pipeline, PipelineConfig

    cfg = pipeline_config({"stereo.downscale": 2, "stereo.sgbm_mode": "hh4"})
    assert cfg.stereo.downscale == 2 and cfg.stereo.sgbm_mode == "hh4"
    default = PipelineConfig().stereo
    assert (default.downscale, default.sgbm_mode) == (1, "3way")
    described = Pipeline(config=cfg, precompile=False).describe()
    back = StereoConfig(**yaml.safe_load(yaml.safe_dump(described["stereo"])))
    assert back == cfg.stereo and dataclasses.asdict(back)["downscale"] == 2
    with pytest.raises(ConfigError, match="stereo.downscale=5"):
        pipeline_config({"stereo.downscale": 5})


def test_execute_without_outputs_warns_and_summarises(caplog):
    with caplog.at_level("WARNING", logger="edge.pipeline"):
        summary = execute(SourceSpec("demo", size=(64, 48)),
                          options=RunOptions(frames=2, progress=False))
    assert summary.frames_processed == 2 and summary.mode == "geometry"
    assert any(r.levelno == logging.WARNING and "no --out, --serve or --show" in r.message
               for r in caplog.records)
