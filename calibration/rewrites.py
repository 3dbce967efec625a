"""Exact graph rewrites and float-island rules that make QDQ models fast on ONNX Runtime's CPU EP.

Measured on this project's DFM-RTFNet (``tools/bench_int8.py``): ORT CPU
fuses ``DequantizeLinear -> Conv -> QuantizeLinear`` into ``QLinearConv``
(VNNI int8 kernels) but has no integer ``ConvTranspose``, and runs a few
ops much slower on uint8 than on float. Three measures, all optional
(``Int8Options.cpu_speedups``):

1. **ConvTranspose k2 s2 -> 1x1 Conv + DepthToSpace** (exact). The
   decoder's upsampling ``ConvTranspose`` (kernel 2, stride 2, no padding,
   one group) computes ``Y[n, o, 2i+a, 2j+b] = sum_c X[n, c, i, j] W[c, o,
   a, b] + B[o]``: a 1x1 convolution to ``4 C_out`` channels (filter
   ``4 o + 2 a + b`` = ``W[:, o, a, b]``, bias ``B[o]`` repeated) followed
   by ``DepthToSpace(blocksize 2, mode CRD)``. The convolution becomes a
   ``QLinearConv`` and ORT drops the Q/DQ pair around ``DepthToSpace``
   (a pure permutation with identical input and output ranges), so the
   upsampling runs in int8. The output keeps the ConvTranspose's tensor
   name; the intermediate is ``<output>/phases``.
2. **MaxPool not fed by a convolution stays float**: ORT turns
   ``QLinearConv -> MaxPool`` into a fast NHWC uint8 max-pool, but a
   uint8 ``MaxPool`` in NCHW (here: after the first fusion's ``Add``) took
   about 20 times the float one.
3. **The DFM generators' last convolution stays float**: its output (the
   per-pixel kernels W1, C*K*K / (C/G) channels at the fusion resolution)
   feeds the float ``dfm`` node directly, so quantising it only adds a
   ``DequantizeLinear`` of the largest tensor of the fusion; in float the
   kernels also keep their full precision.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import onnx
from onnx import helper, numpy_helper

__all__ = ["CpuRewrite", "convtranspose_to_depthtospace", "cpu_float_nodes"]


@dataclasses.dataclass
class CpuRewrite:
    """A rewritten graph and what was changed.

    Attributes:
        model: the rewritten model (a copy).
        replaced: ConvTranspose node name -> (conv node, DepthToSpace node) names.
    """

    model: onnx.ModelProto
    replaced: dict[str, tuple[str, str]]


def _attr(node: onnx.NodeProto, name: str, default: object) -> object:
    for a in node.attribute:
        if a.name == name:
            return helper.get_attribute_value(a)
    return default


def _is_k2s2(node: onnx.NodeProto, inits: dict[str, onnx.TensorProto]) -> bool:
    if node.op_type != "ConvTranspose" or node.input[1] not in inits:
        return False
    return (list(_attr(node, "kernel_shape", [2, 2])) == [2, 2]
            and list(_attr(node, "strides", [1, 1])) == [2, 2]
            and list(_attr(node, "dilations", [1, 1])) == [1, 1]
            and int(_attr(node, "group", 1)) == 1
            and not any(_attr(node, "pads", [0, 0, 0, 0]))
            and not any(_attr(node, "output_padding", [0, 0]))
            and _attr(node, "output_shape", None) is None
            and _attr(node, "auto_pad", b"NOTSET") in (b"NOTSET", "NOTSET")
            and numpy_helper.to_array(inits[node.input[1]]).ndim == 4
            and (len(node.input) < 3 or not node.input[2] or node.input[2] in inits))


def convtranspose_to_depthtospace(model: onnx.ModelProto) -> CpuRewrite:
    """Rewrite every kernel-2 stride-2 ConvTranspose as a 1x1 Conv + DepthToSpace (exact).

    Returns:
        :class:`CpuRewrite` (a copy; ``model`` is not modified). Weights
        that no node uses any more are dropped.
    """
    out = onnx.ModelProto()
    out.CopyFrom(model)
    graph = out.graph
    inits = {i.name: i for i in graph.initializer}
    nodes: list[onnx.NodeProto] = []
    new_inits: list[onnx.TensorProto] = []
    replaced: dict[str, tuple[str, str]] = {}
    for node in graph.node:
        if not _is_k2s2(node, inits):
            nodes.append(node)
            continue
        w = numpy_helper.to_array(inits[node.input[1]])            # (C_in, C_out, 2, 2)
        c_in, c_out = w.shape[:2]
        name = node.name or node.output[0]
        weight = np.ascontiguousarray(w.transpose(1, 2, 3, 0).reshape(4 * c_out, c_in, 1, 1))
        inputs = [node.input[0], f"{name}/phase_weight"]
        new_inits.append(numpy_helper.from_array(weight, inputs[1]))
        if len(node.input) > 2 and node.input[2]:
            bias = np.repeat(numpy_helper.to_array(inits[node.input[2]]), 4)
            inputs.append(f"{name}/phase_bias")
            new_inits.append(numpy_helper.from_array(bias, inputs[2]))
        phases = f"{node.output[0]}/phases"
        conv = helper.make_node("Conv", inputs, [phases], name=f"{name}/phase_conv",
                                kernel_shape=[1, 1])
        d2s = helper.make_node("DepthToSpace", [phases], [node.output[0]],
                               name=f"{name}/depth_to_space", blocksize=2, mode="CRD")
        nodes += [conv, d2s]
        replaced[node.name] = (conv.name, d2s.name)
    if not replaced:
        return CpuRewrite(out, {})
    del graph.node[:]
    graph.node.extend(nodes)
    graph.initializer.extend(new_inits)
    used = {i for n in graph.node for i in n.input}
    keep = [i for i in graph.initializer if i.name in used]
    del graph.initializer[:]
    graph.initializer.extend(keep)
    return CpuRewrite(out, replaced)


def cpu_float_nodes(model: onnx.ModelProto) -> list[str]:
    """Nodes rules 2 and 3 of the module docstring keep float (names, graph order)."""
    from calibration.twin import dfm_nodes

    producer = {o: n for n in model.graph.node for o in n.output}
    picked = [n.name for n in model.graph.node
              if n.op_type == "MaxPool" and n.input[0] in producer
              and producer[n.input[0]].op_type not in ("Conv", "Relu")]
    for node in dfm_nodes(model):
        gen = producer.get(node.input[1])
        if gen is not None and gen.op_type == "Conv":
            picked.append(gen.name)
    return picked
