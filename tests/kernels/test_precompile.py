"""kernels/precompile.py: ahead-of-time compilation into a chosen cache, then a fresh
process whose first frame loads every kernel from that cache (no JIT)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow       # a cold numba compile in a subprocess (~10-20 s)

FIRST = """
import json, kernels
report = kernels.precompile(cuda=False)
print(json.dumps({"report": report, "cache_dir": str(kernels.cache_dir())}))
"""

SECOND = """
import json, sys
import numpy as np
import kernels
kernels.configure_cache(sys.argv[1])
report = kernels.precompile(cuda=False)
from numba.core.registry import CPUDispatcher
from kernels import modalities_cpu
from kernels.transform import cpu, solver
from edge.data.synthetic import SceneConfig, render_scene
frame = render_scene(SceneConfig(height=320, width=480), 3, right=False)
for name in kernels.MODALITY_CHANNELS:
    kernels.compute_modality(name, frame.disparity, frame.intrinsics, device="cpu")
kernels.transform_disparity(frame.disparity, roll=0.02, device="cpu")
stats = {}
for module in (cpu, solver, modalities_cpu):
    for name, obj in vars(module).items():
        if isinstance(obj, CPUDispatcher) and obj.signatures:
            s = obj.stats
            stats[name] = {"hits": sum(s.cache_hits.values()),
                           "misses": sum(s.cache_misses.values()),
                           "signatures": len(obj.signatures)}
print(json.dumps({"stats": stats, "cache_dir": str(kernels.cache_dir()), "report": report}))
"""


def _run(code: str, *args: str, env: dict[str, str]) -> dict:
    proc = subprocess.run([sys.executable, "-c", code, *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> tuple[dict, dict, Path]:
    cache = tmp_path_factory.mktemp("numba_cache")
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR",
                                                             "DFM_EDGE_NUMBA_CACHE")}
    first = _run(FIRST, env=dict(env, DFM_EDGE_NUMBA_CACHE=str(cache)))
    second = _run(SECOND, str(cache), env=env)
    return first, second, cache


def test_environment_variable_sets_the_cache_before_numba_loads(runs):
    first, _, cache = runs
    assert Path(first["cache_dir"]) == cache.resolve()
    assert list(cache.rglob("*.nbi")) and list(cache.rglob("*.nbc"))


def test_precompile_reports_float32_signatures_of_every_kernel(runs):
    report = runs[0]["report"]
    kernels_ = report["kernels"]
    for name in ("kernels.transform.cpu._vdisparity", "kernels.transform.cpu._road_sums",
                 "kernels.transform.cpu._apply", "kernels.transform.cpu._hough_search",
                 "kernels.transform.cpu._sample", "kernels.transform.cpu._sample_sums",
                 "kernels.transform.solver._solve",
                 "kernels.modalities_cpu._normals", "kernels.modalities_cpu._elevation",
                 "kernels.modalities_cpu._hha", "kernels.modalities_cpu._padded",
                 "kernels.modalities_cpu._reciprocal_scaled"):
        assert name in kernels_, name
    assert "float32" in kernels_["kernels.transform.cpu._road_sums"][0]
    assert report["cuda"] is False


def test_after_precompile_the_first_frame_pays_no_jit(runs):
    _, second, cache = runs
    assert Path(second["cache_dir"]) == cache.resolve()
    stats = second["stats"]
    assert len(stats) >= 10
    for name, s in stats.items():
        assert s["misses"] == 0, f"{name} was compiled, not loaded from the cache"
        assert s["hits"] >= 1, name
