"""edge/runtime/providers.py: providers and their ORT options, resolved once and recorded.

The TensorRT and CUDA option dicts are checked against ONNX Runtime's documented names
(no GPU provider runs here: ``available=`` stands for an onnxruntime-gpu build); the CPU
path runs in a real session.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from edge.errors import ConfigError, InputError
from edge.runtime import OrtRunner, create_session
from edge.runtime.providers import (
    CPU,
    CUDA,
    TENSORRT,
    ResolvedProviders,
    build_engine,
    resolve_providers,
)
from edge.runtime.session import DEFAULT_MEMORY

GPU_BUILD = [TENSORRT, CUDA, CPU]


def test_default_order_and_plain_options():
    r = resolve_providers(available=GPU_BUILD)
    assert r.providers == (TENSORRT, CUDA, CPU)
    assert r.options == ({"device_id": "0", "trt_fp16_enable": "False"}, {"device_id": "0"}, {})
    assert r.library == "cuda" and r.engine_cache is None and r.engine_cached is None
    cpu = resolve_providers(available=[CPU])
    assert cpu.providers == (CPU,) and cpu.library == "cpu"
    assert resolve_providers("cuda", available=GPU_BUILD).providers == (CUDA, CPU)


def test_fp16_engine_and_timing_caches(tmp_path):
    r = resolve_providers("trt", fp16=True, engine_cache=tmp_path / "engines", device_id=1,
                          available=GPU_BUILD)
    trt = dict(zip(r.providers, r.options))[TENSORRT]
    assert trt == {"device_id": "1", "trt_fp16_enable": "True",
                   "trt_engine_cache_enable": "True",
                   "trt_engine_cache_path": str(tmp_path / "engines"),
                   "trt_timing_cache_enable": "True",
                   "trt_timing_cache_path": str(tmp_path / "engines")}
    assert r.engine_cached is False                       # nothing built yet
    (tmp_path / "engines").mkdir()
    (tmp_path / "engines" / "TensorrtExecutionProvider_TRTKernel_graph_1.engine").write_bytes(b"x")
    again = resolve_providers("trt", engine_cache=tmp_path / "engines",
                              timing_cache=tmp_path / "timing", available=GPU_BUILD)
    assert again.engine_cached is True
    assert again.options[0]["trt_timing_cache_path"] == str(tmp_path / "timing")
    record = again.to_dict()
    assert record["options"][TENSORRT]["trt_engine_cache_enable"] == "True"
    assert CPU not in record["options"] and record["requested"]["providers"] == "trt"


def test_int8_table_is_read_from_the_engine_cache(tmp_path):
    calib = tmp_path / "calib"
    calib.mkdir()
    table = calib / "m.int8.calibration.flatbuffers"
    table.write_bytes(b"\x10\x00table bytes")
    (calib / "m.int8.calibration.json").write_text("{}")
    # no --engine-cache: the table's folder is the cache
    r = resolve_providers("trt", int8_table=table, available=GPU_BUILD)
    trt = r.options[0]
    assert trt["trt_int8_enable"] == "True"
    assert trt["trt_int8_calibration_table_name"] == table.name
    assert trt["trt_int8_use_native_calibration_table"] == "False"
    assert trt["trt_engine_cache_path"] == str(calib)
    # elsewhere: copied into the cache folder, byte for byte; the .json names its sibling
    cache = tmp_path / "engines"
    r2 = resolve_providers("trt", int8_table=calib / "m.int8.calibration.json",
                           engine_cache=cache, available=GPU_BUILD)
    assert (cache / table.name).read_bytes() == table.read_bytes()
    assert r2.options[0]["trt_engine_cache_path"] == str(cache)
    assert any("copied" in n for n in r2.notes) and any(".flatbuffers" in n for n in r2.notes)
    with pytest.raises(InputError, match="edge-calibrate int8"):
        resolve_providers("trt", int8_table=tmp_path / "none.flatbuffers", available=GPU_BUILD)


def test_tensorrt_only_settings_need_tensorrt(tmp_path):
    with pytest.raises(InputError, match="--engine-cache apply to TensorRT"):
        resolve_providers("cuda", engine_cache=tmp_path, available=GPU_BUILD)
    r = resolve_providers("cuda", fp16=True, available=GPU_BUILD)
    assert r.options[0] == {"device_id": "0"}
    assert r.notes == ("--fp16 acts on TensorRT only; CUDA runs the graph's dtypes",)
    with pytest.raises(InputError, match="device_id"):
        resolve_providers("cuda", device_id=-1, available=GPU_BUILD)
    with pytest.raises(InputError, match="'cuda' is not available"):
        resolve_providers("cuda", available=[CPU])


def _add_model(path):
    from onnx import TensorProto, helper

    graph = helper.make_graph(
        [helper.make_node("Add", ["rgb", "rgb"], ["logits"])], "g",
        [helper.make_tensor_value_info("rgb", TensorProto.FLOAT, [1, 3, 4, 4])],
        [helper.make_tensor_value_info("logits", TensorProto.FLOAT, [1, 3, 4, 4])])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    model.ir_version = 9
    path.write_bytes(model.SerializeToString())
    return path


def test_real_cpu_session_records_what_it_resolved(tmp_path):
    pytest.importorskip("onnx")
    model = _add_model(tmp_path / "add.onnx")
    session = create_session(model, providers=["cpu"], fp16=True)
    assert session.get_providers() == [CPU]
    assert session.dfm_providers.providers == (CPU,)
    assert "--fp16 acts on TensorRT only" in session.dfm_providers.notes[0]
    with OrtRunner(model, provider_options={"fp16": True}) as runner:
        x = np.ones((1, 3, 4, 4), np.float32)
        assert np.array_equal(runner.infer({"rgb": x})["logits"], 2 * x)
        assert runner.provider_settings["providers"][-1] == CPU
        assert runner.provider_settings["requested"]["fp16"] is True
        assert runner.provider_settings["memory"] == DEFAULT_MEMORY.to_dict()
        assert runner.provider_settings["memory"]["mem_pattern"] is False
    with pytest.raises(InputError, match="not available"):
        create_session(model, providers=["tensorrt"], engine_cache=tmp_path)
    with pytest.raises(InputError, match="not available"):
        build_engine(model, engine_cache=tmp_path / "engines")   # no TensorRT here


def test_cuda_providers_pick_the_cuda_library(tmp_path, monkeypatch):
    from edge.runtime.session import _dfm_library

    gpu = ResolvedProviders((CUDA, CPU), ({"device_id": "0"}, {}))
    monkeypatch.setenv("DFM_EDGE_CACHE", str(tmp_path / "empty-cache"))
    with pytest.raises(ConfigError, match="edge-kernels build-op --cuda"):
        _dfm_library(tmp_path / "m.onnx", gpu)
    monkeypatch.undo()
    if not (shutil.which("nvcc") and shutil.which("g++")):
        pytest.skip("no nvcc")
    from kernels.cuda_build import build_cuda_op_library, fatbin_arches

    built = build_cuda_op_library(arches="87,90")
    assert _dfm_library(tmp_path / "m.onnx", gpu) == built
    assert fatbin_arches(_dfm_library(tmp_path / "m.onnx", gpu))
    cpu = ResolvedProviders((CPU,), ({},))
    assert fatbin_arches(_dfm_library(tmp_path / "m.onnx", cpu)) == []
