"""The standard-op twin of a custom-form graph, built by graph surgery (no torch, no checkpoint).

ONNX Runtime's calibrator (``onnxruntime.quantization``) runs the graph in
its own session, which cannot load the project's native custom-op library
(BRIEF §8). The twin replaces every ``dfm::DynamicChannelwiseConv`` node
with the standard-op decomposition the ``standard`` export form uses
(:func:`export.dynamic_channelwise.standard_translation`):

    cols = Conv(X, onehot_taps, group=C, kernel K x K, pads r*d, dilation d)
    Y = Reshape(ReduceSum(Reshape(cols, [0, G, C/G, K*K, -1])
                          * Reshape(W, [0, G, 1, K*K, -1]), axes=[3]), Shape(X))

where ``onehot_taps`` (C*K*K, 1, K, K) picks tap (i, j) of channel c into
output channel ``c*K*K + i*K + j``. Everything else is kept verbatim:
the same weights, node names and tensor names, so the twin's calibration
ranges apply name for name to the custom graph (the decomposition's own
tensors are extra names the custom graph simply does not have) and the
twin's logits equal the custom model's up to float rounding.

Why surgery rather than a second export from the checkpoint
(``export_onnx(form="standard")``): it needs no checkpoint and no torch,
it is exact by construction (one set of weights), and tensor names cannot
drift between two exports. Tested by ``tests/calibration/test_int8.py``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from edge.errors import InputError

__all__ = ["DFM_DOMAIN", "DFM_OP", "Twin", "dfm_nodes", "standard_twin", "value_types"]

DFM_DOMAIN = "dfm"
DFM_OP = "DynamicChannelwiseConv"
_NP = {TensorProto.FLOAT: np.float32, TensorProto.FLOAT16: np.float16}


@dataclasses.dataclass
class Twin:
    """A standard-op graph and how it maps to the graph it was built from.

    Attributes:
        model: the twin (opset imports without the ``dfm`` domain).
        replaced: name of each replaced ``dfm`` node -> names of the nodes
            of its decomposition (in graph order).
    """

    model: onnx.ModelProto

    replaced: dict[str, list[str]]

    @property
    def decomposition_nodes(self) -> list[str]:
        """Every node name of every decomposition (to keep them out of quantisation)."""
        return [name for names in self.replaced.values() for name in names]


def dfm_nodes(model: onnx.ModelProto) -> list[onnx.NodeProto]:
    """The ``dfm::DynamicChannelwiseConv`` nodes of the main graph, in order."""
    return [n for n in model.graph.node if n.domain == DFM_DOMAIN and n.op_type == DFM_OP]


def _attr(node: onnx.NodeProto, name: str, default: int) -> int:
    for a in node.attribute:
        if a.name == name:
            return int(helper.get_attribute_value(a))
    return default


def _weightless(model: onnx.ModelProto) -> onnx.ModelProto:
    """``model`` without its weights' values (names, types and dims kept); int64 and small
    initializers keep theirs: the inputs shape inference reads (Reshape's shape, Resize's
    scales...)."""
    light = onnx.ModelProto()
    light.ir_version = model.ir_version
    light.opset_import.extend(model.opset_import)
    light.functions.extend(model.functions)
    for field in ("node", "input", "output", "value_info"):
        getattr(light.graph, field).extend(getattr(model.graph, field))
    for init in model.graph.initializer:
        kept = light.graph.initializer.add()
        if init.data_type == onnx.TensorProto.INT64 or int(np.prod(init.dims)) <= 64:
            kept.CopyFrom(init)
        else:
            kept.name, kept.data_type = init.name, init.data_type
            kept.dims.extend(init.dims)
    return light


def value_types(model: onnx.ModelProto) -> dict[str, tuple[int, tuple[int | None, ...]]]:
    """Element type and static dims (None = symbolic; () where no shape is known) of every
    typed value, after shape inference (with the dfm schema registered, so it runs
    through the custom nodes). Inferred on :func:`_weightless` ``model``: the same
    shapes, in milliseconds instead of the ~9 s ONNX takes over RTFNet-50's 830 MB."""
    from export.dynamic_channelwise import register_schema

    register_schema()
    try:
        inferred = onnx.shape_inference.infer_shapes(_weightless(model))
    except Exception:  # noqa: BLE001 - fall back to the types the file carries
        inferred = model
    out: dict[str, tuple[int, tuple[int | None, ...]]] = {}
    for vi in (*inferred.graph.input, *inferred.graph.value_info, *inferred.graph.output):
        t = vi.type.tensor_type
        dims = tuple(d.dim_value if d.HasField("dim_value") else None
                     for d in t.shape.dim) if t.HasField("shape") else ()
        out[vi.name] = (t.elem_type, dims)
    return out


def _onehot(channels: int, k: int, dtype: np.dtype) -> np.ndarray:
    """(C*K*K, 1, K, K): filter c*K*K + i*K + j is 1 at tap (i, j), else 0."""
    taps = k * k
    w = np.zeros((channels * taps, 1, k, k), dtype=dtype)
    idx = np.arange(channels * taps)
    w[idx, 0, (idx % taps) // k, (idx % taps) % k] = 1
    return w


def _decompose(node: onnx.NodeProto, channels: int, groups: int, dtype: np.dtype
               ) -> tuple[list[onnx.NodeProto], list[onnx.TensorProto]]:
    k = _attr(node, "kernel_size", 3)
    d = _attr(node, "dilation", 1)
    taps, pad = k * k, (k - 1) // 2 * d
    x, w = node.input[0], node.input[1]
    y = node.output[0]
    p = f"{node.name or y}/twin"
    inits = [
        numpy_helper.from_array(_onehot(channels, k, dtype), f"{p}/onehot_taps"),
        numpy_helper.from_array(np.array([0, groups, channels // groups, taps, -1], np.int64),
                                f"{p}/cols_shape"),
        numpy_helper.from_array(np.array([0, groups, 1, taps, -1], np.int64),
                                f"{p}/kernel_shape"),
        numpy_helper.from_array(np.array([3], np.int64), f"{p}/tap_axis"),
    ]
    nodes = [
        helper.make_node("Conv", [x, f"{p}/onehot_taps"], [f"{p}/cols"], name=f"{p}/gather",
                         group=channels, kernel_shape=[k, k], pads=[pad] * 4,
                         dilations=[d, d], strides=[1, 1]),
        helper.make_node("Reshape", [f"{p}/cols", f"{p}/cols_shape"], [f"{p}/cols5"],
                         name=f"{p}/cols_view"),
        helper.make_node("Reshape", [w, f"{p}/kernel_shape"], [f"{p}/kernel5"],
                         name=f"{p}/kernel_view"),
        helper.make_node("Mul", [f"{p}/cols5", f"{p}/kernel5"], [f"{p}/products"],
                         name=f"{p}/weigh"),
        helper.make_node("ReduceSum", [f"{p}/products", f"{p}/tap_axis"], [f"{p}/sums"],
                         name=f"{p}/sum_taps", keepdims=0),
        helper.make_node("Shape", [x], [f"{p}/x_shape"], name=f"{p}/x_shape"),
        helper.make_node("Reshape", [f"{p}/sums", f"{p}/x_shape"], [y], name=f"{p}/restore"),
    ]
    return nodes, inits


def standard_twin(model: onnx.ModelProto) -> Twin:
    """The standard-op twin of ``model`` (a copy; ``model`` is not modified).

    A graph without ``dfm`` nodes is returned as a copy with ``replaced`` empty.

    Raises:
        InputError: a ``dfm`` node whose X channel count or W channel count
            is not static (the decomposition bakes C and G in), or whose W
            channels are not a multiple of K*K dividing C.
    """
    twin = onnx.ModelProto()
    twin.CopyFrom(model)
    nodes = dfm_nodes(twin)
    if not nodes:
        return Twin(twin, {})
    values = value_types(model)
    replaced: dict[str, list[str]] = {}
    new_nodes: list[onnx.NodeProto] = []
    for node in twin.graph.node:
        if not (node.domain == DFM_DOMAIN and node.op_type == DFM_OP):
            new_nodes.append(node)
            continue
        k = _attr(node, "kernel_size", 3)
        x_type, xs = values.get(node.input[0], (TensorProto.FLOAT, ()))
        _, ws = values.get(node.input[1], (TensorProto.FLOAT, ()))
        c = xs[1] if xs and len(xs) == 4 else None
        gk = ws[1] if ws and len(ws) == 4 else None
        if not c or not gk or gk % (k * k) or c % (gk // (k * k)):
            raise InputError(f"dfm node {node.name!r}: X has {c} channels and W {gk}; the "
                             f"standard twin needs static channel counts with W = G*{k * k} "
                             f"and G dividing C (re-export the model with edge-export)")
        dtype = _NP.get(x_type, np.float32)
        parts, inits = _decompose(node, c, gk // (k * k), dtype)
        new_nodes.extend(parts)
        twin.graph.initializer.extend(inits)
        replaced[node.name] = [n.name for n in parts]
    del twin.graph.node[:]
    twin.graph.node.extend(new_nodes)
    keep = [o for o in twin.opset_import if o.domain != DFM_DOMAIN]
    del twin.opset_import[:]
    twin.opset_import.extend(keep)
    return Twin(twin, replaced)
