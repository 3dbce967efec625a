"""The INT8 job's model: the checks on the input, its form, and the metadata of the output.

The INT8 model carries the input model's metadata with ``precision: int8``
and the quantisation options (``quantization``, JSON). Tested by
``tests/calibration/test_int8.py``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from calibration.int8.options import Int8Options
from edge.errors import InputError

__all__ = ["check_for_tensorrt", "load_model", "output_form", "quantization_info",
           "set_metadata"]


def load_model(path: str | os.PathLike[str]) -> tuple[Any, Any]:
    """(ModelProto, ModelMetadata); InputError for anything edge-calibrate cannot quantise."""
    import onnx

    from edge.metadata import ModelMetadata

    p = Path(path)
    if not p.is_file():
        raise InputError(f"model {p} does not exist; export one with edge-export")
    try:
        model = onnx.load(str(p))
    except Exception as exc:  # noqa: BLE001 - protobuf / onnx raise several types
        raise InputError(f"cannot read {p} as ONNX ({str(exc).splitlines()[0][:80]}); "
                         f"export the model with edge-export") from None
    inputs = [i.name for i in model.graph.input
              if i.name not in {t.name for t in model.graph.initializer}]
    if sorted(inputs) != ["rgb", "second"]:
        raise InputError(f"{p} has inputs {inputs}; edge-calibrate int8 needs a dfm-edge model "
                         f"with inputs 'rgb' and 'second' (export it with edge-export)")
    props = {m.key: m.value for m in model.metadata_props}
    if not props:
        raise InputError(f"{p} has no dfm-edge metadata (setup, modality, normalisation); "
                         f"export it with edge-export")
    meta = ModelMetadata.from_props(props, source=str(p))
    if meta.extra.get("precision") not in (None, "fp32"):
        raise InputError(f"{p} is a {meta.extra['precision']} model; quantise the FP32 export "
                         f"(edge-export without --fp16)")
    return model, meta


def output_form(model: str | os.PathLike[str], proto: Any, meta: Any, opts: Int8Options) -> str:
    """The INT8 model's form: ``opts.form``, else the input's (``custom`` for a graph with
    dfm nodes or a custom / tensorrt-form export, else ``standard``).

    Raises:
        InputError: the custom form asked of a graph without dfm nodes.
    """
    from calibration.twin import dfm_nodes

    has_dfm = bool(dfm_nodes(proto))
    form = opts.form or ("custom" if has_dfm or meta.form in ("custom", "tensorrt")
                         else "standard")
    if form == "custom" and not has_dfm:
        raise InputError(f"{model} has no dfm nodes, so there is no custom form to keep; use "
                         f"--form standard (or quantise the custom-form export)")
    return form


def quantization_info(opts: Int8Options, frames: int, exclusion: Sequence[str],
                      float_nodes: Sequence[str], speedups: dict[str, Any]) -> dict[str, Any]:
    """The ``quantization`` metadata entry (also saved in the options file)."""
    return {"target": opts.target, "method": opts.method, "format": "QDQ",
            "per_channel": opts.per_channel, "quantize_bias": opts.target != "tensorrt",
            "activation_type": opts.activation_type, "weight_type": "int8",
            "symmetric_activations": opts.symmetric_activations,
            "reduce_range": opts.reduce_range, "calibration_frames": frames,
            "exclusion": list(exclusion), "float_nodes": list(float_nodes),
            "cpu_speedups": speedups or None, "calibrated_on": "standard-op twin"}


def set_metadata(path: Path, dest: Path, props: dict[str, str], form: str,
                 info: dict[str, Any], *, plugins: bool = False) -> str:
    """Write ``path`` with the metadata to ``dest`` (named as the final file: big weights
    go to ``dest.name + '.data'`` beside it, page-aligned, see :mod:`export.external_data`).

    With ``plugins`` the dfm nodes get ``plugin_version`` / ``plugin_namespace`` (as
    the tensorrt-form export's: how TensorRT's parser finds a plugin; ONNX Runtime still
    runs them with the native kernel) and the form recorded is ``tensorrt``.

    Returns:
        The form recorded in the metadata.
    """
    import onnx

    from export.dynamic_channelwise import PLUGIN_NAMESPACE, PLUGIN_VERSION
    from export.external_data import save_model

    model = onnx.load(str(path))
    if plugins:
        form = "tensorrt"
        for node in model.graph.node:
            have = {a.name for a in node.attribute}
            if node.op_type == "DynamicChannelwiseConv" and "plugin_version" not in have:
                node.attribute.extend([
                    onnx.helper.make_attribute("plugin_version", PLUGIN_VERSION),
                    onnx.helper.make_attribute("plugin_namespace", PLUGIN_NAMESPACE)])
    meta = dict(props)
    meta.update(form=form, precision="int8", quantization=json.dumps(info))
    del model.metadata_props[:]
    onnx.helper.set_model_props(model, meta)
    model.producer_name = "dfm-edge"
    save_model(model, dest)
    return form


def check_for_tensorrt(path: Path, opts: Int8Options) -> dict[str, Any]:
    """``check-trt`` on the INT8 candidate of a tensorrt target, and its zero points.

    Returns:
        The check report (``TrtCheckReport.to_dict``) plus ``zero_points``: how many
        Q/DQ zero points the graph has (all int8 and 0).

    Raises:
        ExportError: a node offends, or a zero point is not an int8 0 (a bug).
    """
    import numpy as np
    import onnx
    from onnx import numpy_helper

    from edge.errors import ExportError
    from export.tensorrt_check import check_tensorrt

    model = onnx.load(str(path))
    report = check_tensorrt(model, trt_version=opts.trt_version)
    if not report.ok:
        first = report.offending[0]
        raise ExportError(f"the INT8 model does not pass check-trt against TensorRT "
                          f"{report.tensorrt_version}: {len(report.offending)} offending "
                          f"node(s), first {first.node} ({first.op_type}): {first.reason}; "
                          f"quantise with --form standard or report it")
    inits = {t.name: t for t in model.graph.initializer}
    points = [inits[n.input[2]] for n in model.graph.node
              if n.op_type in ("QuantizeLinear", "DequantizeLinear") and len(n.input) > 2
              and n.input[2] in inits]
    bad = [t.name for t in points if t.data_type != onnx.TensorProto.INT8
           or np.any(numpy_helper.to_array(t) != 0)]
    if bad:
        raise ExportError(f"zero point {bad[0]} is not an int8 0 in the tensorrt target")
    return {**report.to_dict(), "zero_points": len(points)}
