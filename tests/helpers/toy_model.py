"""Small hand-built ONNX models for the pipeline tests (real ONNX Runtime, no torch).

``logits = Conv1x1(concat(rgb, second))`` with fixed weights: any modality and
channel count, with or without dfm-edge metadata, built in milliseconds.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from edge.metadata import ModelMetadata


def toy_metadata(modality: str = "tdisp", channels: int = 1, height: int = 64,
                 width: int = 96) -> ModelMetadata:
    return ModelMetadata(
        setup="toy", depth=18, second_modality=modality, second_channels=channels,
        input_height=height, input_width=width,
        class_names=("background", "drivable", "anomaly"),
        rgb_mean=(0.485, 0.456, 0.406), rgb_std=(0.229, 0.224, 0.225),
        second_mean=(0.0,) * channels, second_std=(1.0,) * channels, form="standard",
        dfm_op_version=1)


def write_toy_model(path: str | Path, *, modality: str = "tdisp", channels: int = 1,
                    height: int = 64, width: int = 96, metadata: bool = True,
                    graph_channels: int | None = None, output: str = "logits",
                    meta_size: tuple[int, int] | None = None) -> Path:
    """Write the toy model; ``graph_channels`` makes the graph disagree with the metadata.

    ``output`` names the graph's output; ``meta_size`` (height, width) writes
    metadata whose input size differs from the graph's fixed one.
    """
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    c = graph_channels if graph_channels is not None else channels
    weight = np.random.default_rng(0).normal(0, 0.5, (3, 3 + c, 1, 1)).astype(np.float32)
    nodes = [helper.make_node("Concat", ["rgb", "second"], ["x"], axis=1),
             helper.make_node("Conv", ["x", "w"], [output])]
    graph = helper.make_graph(
        nodes, "toy",
        [helper.make_tensor_value_info("rgb", TensorProto.FLOAT, [1, 3, height, width]),
         helper.make_tensor_value_info("second", TensorProto.FLOAT, [1, c, height, width])],
        [helper.make_tensor_value_info(output, TensorProto.FLOAT, [1, 3, height, width])],
        [numpy_helper.from_array(weight, "w")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)],
                              producer_name="dfm-edge-tests")
    model.ir_version = 9
    if metadata:
        mh, mw = meta_size if meta_size is not None else (height, width)
        props = toy_metadata(modality, channels, mh, mw).to_props()
        onnx.helper.set_model_props(model, props)
    out = Path(path)
    onnx.save(model, str(out))
    return out


def conv_chain_model(channels: int, layers: int, size: int = 8, seed: int = 0):
    """A chain of ``layers`` 1x1 Conv (``channels`` -> ``channels``, bias) + Relu on input
    ``x`` (1, channels, size, size) float32; the weights are the bulk of the bytes.

    Returns:
        (onnx.ModelProto, [(weight (C, C, 1, 1) float32, bias (C,) float32), ...]).
    """
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(seed)
    params = [((rng.standard_normal((channels, channels, 1, 1)) / np.sqrt(channels))
               .astype(np.float32), rng.standard_normal(channels).astype(np.float32) * 0.1)
              for _ in range(layers)]
    nodes, inits, x = [], [], "x"
    for i, (w, b) in enumerate(params):
        inits += [numpy_helper.from_array(w, f"w{i}"), numpy_helper.from_array(b, f"b{i}")]
        nodes += [helper.make_node("Conv", [x, f"w{i}", f"b{i}"], [f"c{i}"]),
                  helper.make_node("Relu", [f"c{i}"], [f"r{i}"])]
        x = f"r{i}"
    shape = [1, channels, size, size]
    graph = helper.make_graph(nodes, "conv_chain",
                              [helper.make_tensor_value_info("x", TensorProto.FLOAT, shape)],
                              [helper.make_tensor_value_info(x, TensorProto.FLOAT, shape)], inits)
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), params


def conv_chain_reference(x: np.ndarray, params) -> np.ndarray:
    """numpy forward of :func:`conv_chain_model`: x (1, C, H, W) float32 -> same shape."""
    y = x.astype(np.float64)
    for w, b in params:
        y = np.maximum(np.einsum("oc,nchw->nohw", w[:, :, 0, 0], y) + b[None, :, None, None], 0)
    return y
