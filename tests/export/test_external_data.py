"""Aligned external-data model files: layout, round trip, ONNX Runtime output and memory."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import onnx
from onnx import numpy_helper

from export.external_data import ALIGNMENT, MIN_TENSOR_BYTES, initializer_bytes, save_model
from tests.helpers.toy_model import conv_chain_model, conv_chain_reference


def test_weights_sit_page_aligned_in_the_data_file_and_run_as_before(tmp_path):
    proto, params = conv_chain_model(channels=96, layers=3)
    path = tmp_path / "m.onnx"
    assert save_model(proto, path, external=True)
    data = tmp_path / "m.onnx.data"
    assert data.exists()
    stored = onnx.load(str(path), load_external_data=False)
    external = {t.name: {e.key: e.value for e in t.external_data}
                for t in stored.graph.initializer if t.external_data}
    assert set(external) == {f"w{i}" for i in range(3)}     # 36 KiB weights out, 384 B biases in
    raw = data.read_bytes()
    for i, (w, b) in enumerate(params):
        info = external[f"w{i}"]
        offset, length = int(info["offset"]), int(info["length"])
        assert info["location"] == "m.onnx.data" and offset % ALIGNMENT == 0
        assert length == w.nbytes
        np.testing.assert_array_equal(np.frombuffer(raw[offset:offset + length], np.float32),
                                      w.ravel())
        assert b.nbytes < MIN_TENSOR_BYTES
    loaded = {t.name: numpy_helper.to_array(t) for t in onnx.load(str(path)).graph.initializer}
    for i, (w, b) in enumerate(params):
        np.testing.assert_array_equal(loaded[f"w{i}"], w)
        np.testing.assert_array_equal(loaded[f"b{i}"], b)

    from edge.runtime import create_session

    x = np.random.default_rng(1).standard_normal((1, 96, 8, 8)).astype(np.float32)
    (y,) = create_session(path, threads=1).run(None, {"x": x})
    np.testing.assert_allclose(y, conv_chain_reference(x, params), rtol=1e-4, atol=1e-4)


def test_small_models_stay_one_file(tmp_path):
    proto, params = conv_chain_model(channels=32, layers=2)
    assert initializer_bytes(proto) == sum(w.nbytes + b.nbytes for w, b in params)
    assert not save_model(proto, tmp_path / "s.onnx")
    assert not (tmp_path / "s.onnx.data").exists()
    assert initializer_bytes(onnx.load(str(tmp_path / "s.onnx"))) == initializer_bytes(proto)


_PEAK = """
import json, sys
import numpy as np
import onnxruntime
from edge.profile.memory import MemoryProbe
from edge.runtime import create_session
x = np.ones((1, 1024, 8, 8), np.float32)
with MemoryProbe("cpu", "ort") as probe:
    create_session(sys.argv[1], threads=1).run(None, {"x": x})
print(json.dumps(probe.reading.peak_bytes))
"""


def _peak(path) -> int:
    out = subprocess.run([sys.executable, "-c", _PEAK, str(path)], capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_external_weights_are_not_held_twice_while_loading(tmp_path):
    """48 MiB of Conv weights, each in a fresh process with create_session's defaults: the
    embedded file's parsed protobuf holds the weights beside the session's copies; from
    the aligned external file it does not (measured, ORT 1.32: 126-162 vs 106-110 MiB,
    the embedded reading varying with the machine's state)."""
    proto, _ = conv_chain_model(channels=1024, layers=12)
    weights = initializer_bytes(proto)
    save_model(proto, tmp_path / "embedded.onnx", external=False)
    save_model(proto, tmp_path / "external.onnx", external=True)
    embedded, external = _peak(tmp_path / "embedded.onnx"), _peak(tmp_path / "external.onnx")
    assert external < embedded - 0.25 * weights, (embedded / 2**20, external / 2**20)
    assert external < 2.5 * weights
