"""The session factory and runner: providers, native library, one-line errors."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from edge.errors import InputError
from edge.runtime import OrtRunner, create_session, read_model_header, select_providers


def test_providers_default_order_and_unknown_ones():
    assert select_providers()[-1] == "CPUExecutionProvider"
    assert select_providers(["cpu"]) == ["CPUExecutionProvider"]
    with pytest.raises(InputError, match="'cuda' is not available"):
        select_providers(["cuda"])


def test_corrupt_and_missing_models_are_one_line_input_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        create_session(tmp_path / "none.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"\x08\x07garbage that is not protobuf \xff\xff\xff")
    with pytest.raises(InputError, match="not a valid ONNX model") as err:
        create_session(junk)
    assert "\n" not in str(err.value)
    empty = tmp_path / "empty.onnx"
    empty.write_bytes(b"")
    with pytest.raises(InputError, match="empty"):
        create_session(empty)


def test_header_reader_matches_onnx(tiny_exports):
    import onnx

    path = tiny_exports["custom"].path
    header = read_model_header(path)
    proto = onnx.load(str(path), load_external_data=False)
    assert header.opsets == {o.domain: o.version for o in proto.opset_import}
    assert header.metadata == {p.key: p.value for p in proto.metadata_props}
    assert header.producer == "dfm-edge"


def test_wrong_feed_shapes_and_names_are_named(tiny_exports):
    runner = OrtRunner(tiny_exports["standard"].path)
    good = {"rgb": np.zeros((1, 3, 64, 96), np.float32),
            "second": np.zeros((1, 1, 64, 96), np.float32)}
    assert runner.infer(good)["logits"].shape == (1, 3, 64, 96)
    assert len(runner.timings_ms) == 1
    with pytest.raises(InputError, match=r"'rgb' has shape \(1, 3, 60, 96\).*\(1, 3, 64, 96\)"):
        runner.infer({**good, "rgb": np.zeros((1, 3, 60, 96), np.float32)})
    with pytest.raises(InputError, match="float64"):
        runner.infer({**good, "second": np.zeros((1, 1, 64, 96))})
    with pytest.raises(InputError, match="missing"):
        runner.infer({"rgb": good["rgb"]})


def test_missing_native_library_stops_naming_the_build_command(tiny_exports, tmp_path):
    """No cached library: a one-line ConfigError naming the build command, and nothing is
    built, fetched or compiled even though a compiler and apt are on this machine."""
    cache = tmp_path / "cache"
    env = dict(os.environ, DFM_EDGE_CACHE=str(cache))
    env.pop("ORT_INCLUDE_DIR", None)
    code = ("import sys\n"
            "from edge.runtime import create_session\n"
            "from edge.errors import ConfigError\n"
            "try:\n"
            f"    create_session({str(tiny_exports['custom'].path)!r})\n"
            "except ConfigError as e:\n"
            "    print(e); sys.exit(3)\n")
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert proc.returncode == 3, proc.stderr
    msg = proc.stdout.strip()
    assert "dfm custom op" in msg and "edge-kernels build-op" in msg and "\n" not in msg
    assert not list(cache.rglob("*.so")) and not (cache / "ort-headers").exists()


def test_export_verification_builds_the_missing_library_on_a_development_machine(
        tiny_exports, tmp_path):
    """``build=True`` (edge-export's verification) compiles the CPU library into an empty
    cache from headers already on this machine, then runs the graph; the run path
    (``build=False``, the default) refuses the same empty cache (test above)."""
    from kernels.ort_headers import find_ort_headers

    headers = find_ort_headers(fetch=False)
    cache = tmp_path / "cache"
    env = dict(os.environ, DFM_EDGE_CACHE=str(cache), ORT_INCLUDE_DIR=str(headers.include_dir))
    code = ("from edge.runtime import create_session\n"
            f"s = create_session({str(tiny_exports['custom'].path)!r}, build=True)\n"
            "print(s.get_providers()[0])\n")
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "CPUExecutionProvider"
    assert len(list(cache.rglob("dfm_ops-*.so"))) == 1


def test_memory_settings_reach_the_session_options(tmp_path):
    """create_session applies DEFAULT_MEMORY (or the caller's SessionMemory) to the
    onnxruntime.SessionOptions it builds, and records it on the session."""
    import dataclasses

    import onnxruntime as ort

    from edge.runtime import DEFAULT_MEMORY, SessionMemory
    from export.external_data import save_model
    from tests.helpers.toy_model import conv_chain_model, conv_chain_reference

    proto, params = conv_chain_model(channels=16, layers=2)
    save_model(proto, tmp_path / "c.onnx")
    x = np.random.default_rng(2).standard_normal((1, 16, 8, 8)).astype(np.float32)
    levels = {"all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
              "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC}
    other = dataclasses.replace(DEFAULT_MEMORY, cpu_arena=not DEFAULT_MEMORY.cpu_arena,
                                mem_pattern=not DEFAULT_MEMORY.mem_pattern,
                                prepacking=not DEFAULT_MEMORY.prepacking, optimization="basic")
    for memory in (None, other):
        session = create_session(tmp_path / "c.onnx", threads=1, memory=memory)
        want = DEFAULT_MEMORY if memory is None else memory
        opts = session.get_session_options()
        assert session.dfm_memory == want
        assert opts.enable_cpu_mem_arena == want.cpu_arena
        assert opts.enable_mem_pattern == want.mem_pattern
        assert opts.graph_optimization_level == levels[want.optimization]
        if want.prepacking:
            with pytest.raises(RuntimeError, match="does not have configuration"):
                opts.get_session_config_entry("session.disable_prepacking")
        else:
            assert opts.get_session_config_entry("session.disable_prepacking") == "1"
        (y,) = session.run(None, {"x": x})
        np.testing.assert_allclose(y, conv_chain_reference(x, params), rtol=1e-4, atol=1e-5)
    with pytest.raises(ValueError, match="optimization"):
        SessionMemory(optimization="max")
    # the default the session module documents (tools/bench_memory.py measured it)
    assert DEFAULT_MEMORY == SessionMemory(cpu_arena=True, mem_pattern=False, prepacking=True,
                                           env_arena=False, optimization="all")


def test_a_models_own_session_config_is_applied_and_unknown_keys_refused(tmp_path):
    """The ``ort_session_config`` metadata (written by the INT8 job) reaches the session
    options; a key outside MODEL_SESSION_KEYS, or text that is no JSON object, is a
    one-line InputError naming it."""
    import json

    import onnx

    from edge.runtime.session import MODEL_SESSION_CONFIG
    from export.external_data import save_model
    from tests.helpers.toy_model import conv_chain_model

    proto, _ = conv_chain_model(channels=4, layers=1)
    cases = {"ok": json.dumps({"session.qdqisint8allowed": "1"}),
             "unknown": json.dumps({"session.disable_prepacking": "1"}),
             "bad": "[1, 2]"}
    for name, text in cases.items():
        model = onnx.ModelProto()
        model.CopyFrom(proto)
        onnx.helper.set_model_props(model, {MODEL_SESSION_CONFIG: text})
        save_model(model, tmp_path / f"{name}.onnx")
    opts = create_session(tmp_path / "ok.onnx").get_session_options()
    assert opts.get_session_config_entry("session.qdqisint8allowed") == "1"
    with pytest.raises(InputError, match="'session.disable_prepacking'.*edge-calibrate"):
        create_session(tmp_path / "unknown.onnx")
    with pytest.raises(InputError, match="not a JSON object"):
        create_session(tmp_path / "bad.onnx")
