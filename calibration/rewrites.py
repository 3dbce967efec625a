"""Exact graph rewrites and float-island rules that make QDQ models fast on ONNX Runtime's CPU EP.

Measured on this project's DFM-RTFNet (``tools/bench_int8.py``): ORT CPU
fuses ``DequantizeLinear -> Conv -> QuantizeLinear`` into ``QLinearConv``
(VNNI int8 kernels) but has no integer ``ConvTranspose``, and runs a few
ops much slower on uint8 than on float. Nine measures, all optional
(``Int8Options.cpu_speedups``; rule 4 ``Int8Options.signed_matmul``, rule 7
``Int8Options.split_filters``, rule 8 ``Int8Options.qlinear_dfm``, rule 9
``Int8Options.qlinear_mixture``):

1. **ConvTranspose k2 s2 -> 1x1 Conv + a 2x2 pixel shuffle** (exact). The
   decoder's upsampling ``ConvTranspose`` (kernel 2, stride 2, no padding,
   one group) computes ``Y[n, o, 2i+a, 2j+b] = sum_c X[n, c, i, j] W[c, o,
   a, b] + B[o]``: a 1x1 convolution to ``4 C_out`` channels followed by a
   shuffle of the four phases ``(a, b)`` into the 2x2 blocks. The
   convolution becomes a ``QLinearConv``. The shuffle is written for the
   layout ORT runs int8 convolutions in (NHWC, after its layout
   transformer): phases ordered ``(2a + b) C_out + o`` (filter ``W[:, o, a,
   b]``, bias ``B[o]`` tiled), ``Transpose`` to NHWC, ``Reshape`` (N, H, W,
   2, 2, C_out), ``Transpose`` swapping the W and a axes (a copy of blocks
   of 2 C_out contiguous bytes), ``Reshape`` (N, 2H, 2W, C_out),
   ``Transpose`` to NCHW. ORT cancels the first and last ``Transpose``
   against the layout ones it inserts around the neighbouring
   ``QLinearConv`` nodes and drops the Q/DQ pairs around the data-movement
   ops, so one uint8 block copy remains. (The earlier form, ``DepthToSpace``
   in CRD order, ran as an element-wise 6-D shuffle on uint8 between two
   layout ``Transpose`` nodes: E at RTFNet-18, 320x480, 2 threads, INT8
   610 -> 463 ms, ``tools/bench_int8.py``.) Where shape inference gives no
   static width, ``DepthToSpace`` (CRD) is kept. The output keeps the
   ConvTranspose's tensor name; the intermediates are ``<output>/phases...``.
   Tried, not kept: the quantised phase convolution split by the row phase ``a``
   into two (``2 C_out`` channels each, same output scale) whose NHWC outputs a
   uint8 ``Concat`` interleaves as rows (copies of ``2 W C_out`` bytes), bit-equal.
   E, RTFNet-50, 320x480, 2 threads, AVX2, ORT's profile, min of three
   alternating rounds: the ten shuffles 2.58 -> 1.52 ms, but the twenty half
   convolutions 51.7 -> 53.2 ms against the ten whole ones (the two
   ``C_out = 3`` ones 1.28 -> 2.23 ms): no net gain.
2. **MaxPool not fed by a quantised convolution stays float**: ORT turns
   ``QLinearConv -> MaxPool`` into a fast NHWC uint8 max-pool, but a
   uint8 ``MaxPool`` in NCHW (here: after the first fusion's ``Add``) took
   about 20 times the float one. The same holds after a float convolution
   (directly or through a ``Relu``): where an exclusion level keeps the
   second stream's first convolution float, its MaxPool is kept float with
   it (:func:`pools_after_float`, and :func:`pools_read_float` after
   quantisation, else ORT drops the equal DQ / Q pair around it; E,
   RTFNet-50, 320x480, 2 threads, AVX2: the uint8 NCHW pool took
   6.7-7.8 ms, the float NCHWc one 0.3-0.8 ms).
3. **The DFM generators' last convolution stays float**: its output (the
   per-pixel kernels W1, C*K*K / (C/G) channels at the fusion resolution)
   feeds the float ``dfm`` node directly, so quantising it only adds a
   ``DequantizeLinear`` of the largest tensor of the fusion; in float the
   kernels also keep their full precision. Measured against quantising it
   (E, RTFNet-50, 320x480, two round-robin runs of 10 and 16 rounds, 2026-12-21):
   INT8 speed-up over FP32 3.23 vs 3.42x and 3.28 vs 3.18x (median; the host's
   noise), smoke-model mIoU -0.21 vs -0.25: kept.
4. **A MatMul's second operand quantised signed** when it is not a weight
   (the DFM's ``W2 F'`` and ``alpha K``, whose right operands are the
   reshaped ``dfm`` output and bank): ORT's x86 integer GEMM (MLAS) has
   VNNI kernels for uint8 x int8 only; with both operands uint8 (the
   default activation type) its ``QLinearMatMul`` takes a widening uint8 x
   uint8 path, and int8 x uint8 is not implemented. Measured on this
   machine (2 threads, AVX-512 VNNI, the five ``W2 F'`` shapes of RTFNet-50
   at 320x480, 0.16-0.63 GMAC each): uint8 x uint8 1.2-5.1 ms, uint8 x
   int8 1.0-2.0 ms, fp32 1.9-7.6 ms. The operand gets symmetric int8 (zero
   point 0) through ``quantize_static``'s ``TensorQuantOverrides``, as do
   the tensors it is reshaped from, so the Q / DQ pairs around the
   ``Reshape`` still cancel; the INT8 model asks ORT to keep int8
   activations (``edge.runtime.session``), else its x86 optimiser turns
   them back into uint8. E, RTFNet-50, 320x480: QLinearMatMul 17.7 -> 11.2
   ms per run, INT8 3-7 % faster (``tools/bench_int8.py --variants
   default,uint8-matmul``). Off with 7-bit weights (``reduce_range``, the
   default on x86 without VNNI, whose uint8 x int8 pair sums saturate
   int16: ORT takes no 7-bit range for an activation).
5. **The DFM's output BatchNormalization folded into its kernel bank**
   (exact up to rounding). ``BN(W2 F')`` with ``W2 = sum_m alpha_m K_m``
   is ``diag(s) W2 F' + b`` (``s = gamma / sqrt(var + eps)``, ``b = beta -
   mean s``) and ``diag(s) W2 = sum_m alpha_m diag(s) K_m``: each bank
   kernel's rows are scaled by ``s`` and the BN becomes an ``Add`` of
   ``b`` (per channel). ORT has no integer BatchNormalization, so the BN
   ran float between a ``DequantizeLinear`` and a ``QuantizeLinear`` of the
   whole fused tensor; the ``Add`` runs as ``QLinearAdd``. Matched on the
   export's form: ``BN(Reshape(MatMul(Reshape(MatMul(alpha, Reshape(bank))),
   F')))``, every intermediate used once, the bank an (M, C, C) initializer
   (or the (M, C*C) one the exporter folds ``Reshape(bank)`` into).
6. **ReduceMean over H and W -> GlobalAveragePool** (exact). The exporter
   writes each DFM router's ``adaptive_avg_pool2d(F_t, 1)`` as a
   ``ReduceMean`` (axes H, W, keepdims). ORT has no integer ReduceMean: it
   ran float in NCHW, behind a layout ``Transpose`` and a
   ``DequantizeLinear`` of the whole uint8 feature and before a
   ``QuantizeLinear``, only to give C means. ``GlobalAveragePool`` becomes
   ``QLinearGlobalAveragePool``, which ORT runs channels-last on the NHWC
   tensor its convolutions write: per DFM a DequantizeLinear and a
   QuantizeLinear fewer, and the layout Transpose moves to the C means (E,
   RTFNet-50, 320x480, 2 threads, AVX2, ORT's profile: DequantizeLinear 17
   -> 12 nodes, 3.8 -> 2.3 ms; QuantizeLinear 13 -> 8; Transpose 6.6 -> 4.8
   ms per run).
7. **A convolution with a wide int8 filter split by output channels** (exact; on
   the quantised QDQ graph, :func:`split_wide_filters`). ORT's ``QLinearConv``
   gives each thread thin slices of the output pixels (about five per thread) and
   streams the whole filter once per slice, so a filter larger than the last-level
   cache comes from memory every time, both threads at once. RTFNet-50's decoder
   has two 3x3 2048 -> 2048 convolutions at 1/32 scale (10 x 15 pixels at 320 x
   480) with 36 MiB filters: they ran at 82 % of the int8 GEMM peak where every
   other large layer ran at 100 %. Where an int8 filter exceeds
   :data:`WIDE_FILTER_BYTES`, the convolution becomes the fewest equal
   output-channel chunks within it (a power of two, each a multiple of 64
   channels, MLAS's AVX-512 channel block), each with its slice of the weights,
   scales and bias and the whole output's scale and zero point, joined by a
   ``Concat`` that ORT runs as a ``QLinearConcat`` of equal scales (a copy). Each
   chunk's filter stays in the cache across the slices. Measured (E, RTFNet-50,
   320 x 480, 2 threads, AVX2 with a 32 MiB L3, ORT's profile, best of three): the
   two layers 37.5 / 37.6 -> 33.2 / 33.3 ms (four chunks; eight: 32.7 / 33.0); the
   9 MiB filters (3x3 1024 -> 1024) gained nothing from a split (8.08 vs 8.12 ms)
   and stay whole; INT8 round-robin 612.4 -> 605.3 ms (median of 12,
   ``tools/bench_int8.py --variants default,whole-filters``). One thread streams
   alone and gains nothing (65.8 ms both ways, the layer alone in a scratch
   benchmark).
8. **The dfm node reads and writes the quantised tensors** (exact; on the
   quantised QDQ graph, :func:`fuse_qlinear_dfm`). A ``dfm`` node runs float: the
   quantiser leaves ``DequantizeLinear`` (F_r) -> ``DynamicChannelwiseConv`` ->
   ``QuantizeLinear`` (F'), which ORT runs as three nodes, writing and reading two
   float tensors of the fusion's size. The native library's
   ``QLinearDynamicChannelwiseConv`` (``kernels/csrc/dynamic_channelwise_conv.cc``;
   ONNX's QLinear input order: X, x_scale, x_zero_point, W, y_scale, y_zero_point)
   dequantises F_r as it fills its tile and quantises each output block as it
   writes it, with ORT's own DequantizeLinear / QuantizeLinear arithmetic and the
   float kernel's summation order, so F' is bit-equal to the three nodes' (tested
   against ORT for uint8 / int8 in and out). Per-tensor scales and zero points only;
   the kernels W stay float (rule 3). Measured (E, RTFNet-50, 320 x 480, 2 threads,
   AVX2, ORT's profile, min of three alternating rounds): DequantizeLinear (12 -> 7
   nodes), the dfm op and QuantizeLinear (8 -> 3) 11.55 -> 7.62 ms per run (the op alone is
   no faster than the float one: its exact quantisation divides, as ORT's does; the
   saving is the float tensors), logits bit-equal; end to end, 0.6 %, below that
   host's noise (``tools/bench_int8.py --variants default,float-dfm``).
   The node still runs in NCHW between ORT's NHWC convolutions: the layout
   ``Transpose`` of F_r before it (which the residual ``Add`` reads as well) and of
   the fused result after the ``Add``: about ten nodes, 2.4-3.7 ms per run on that host.
   Removing them takes the whole fusion channels-last (the node, ``W2 F'`` as
   ``F'^T W2^T`` with the bank's columns permuted, the bias and residual adds),
   which swaps the ``MatMul``'s operands, so rule 4's signed operand becomes
   ``W2^T`` and the rewrite has to come before quantisation: not built.
9. **A short-K quantised MatMul as one streaming node** (exact; on the
   quantised QDQ graph, :func:`fuse_qlinear_mixture`). Each DFM mixes its
   ``M`` = 4 kernels as ``alpha (N, M) x bank (M, C*C)``: ORT's
   ``QLinearMatMul`` writes the whole (N, C*C) int32 product to a temporary
   and requantises it in a second pass, 16 MB of int32 for 4 MB of output at
   C = 2048. The native library's ``QLinearMixture`` (QLinearMatMul's inputs,
   2-D A (N, K) and B (K, L), K <= 64) sums the K products in registers and
   writes the 8-bit output directly, with ORT's arithmetic (the scale
   ``a_scale * b_scale / y_scale`` in that order, the clamp before the rounding,
   half to even): equal to ``QLinearMatMul`` wherever ORT's sum is exact (tested
   uint8 x uint8, int8 x int8, and uint8 x int8 within +-64; ORT's AVX2 uint8 x int8
   kernel can saturate its int16 pair sums with 8-bit weights, this one cannot). Only per-tensor
   parameters: a bank the quantiser took for a weight (an initializer the MatMul
   reads directly, per-column scales) stays a ``QLinearMatMul``. Measured (2
   threads, AVX2): the op alone, min of 30, (1, 4) x (4, 2048^2) 3.38 -> 1.81 ms,
   x (4, 1024^2) 0.78 -> 0.48 ms; in E at RTFNet-50, 320 x 480 (ORT's profile, min of
   four alternating rounds) the five mixtures 4.07 -> 2.09 ms per run (six more: 3.32 ->
   2.12), logits bit-equal,
   and the session's peak RSS 325 -> 298 MiB (load peak 254 -> 228 MiB: about the
   banks' 21 MB, which ORT's QLinearMatMul packs at load).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection

import numpy as np
import onnx
from onnx import helper, numpy_helper

__all__ = ["MIXTURE_MAX_K", "QLINEAR_DFM_OP", "QLINEAR_MIXTURE_OP", "WIDE_FILTER_BYTES",
           "CpuRewrite", "convtranspose_to_shuffle", "cpu_float_nodes", "fold_mixture_norm",
           "fuse_qlinear_dfm", "fuse_qlinear_mixture", "mean_to_global_pool",
           "pools_after_float", "pools_read_float", "qlinear_dfm_nodes",
           "qlinear_mixture_nodes", "signed_operands", "split_wide_filters", "wide_filters"]

#: Rule 7 splits an int8 filter larger than this (half a 32 MiB L3; RTFNet-50's 9 MiB
#: filters gained nothing from a split).
WIDE_FILTER_BYTES = 16 * 2**20
#: Rule 7's chunks are multiples of this many output channels (MLAS's AVX-512 block).
_CHUNK_ALIGN = 64
#: Rule 8's node (domain ``dfm``), registered by the native op library.
QLINEAR_DFM_OP = "QLinearDynamicChannelwiseConv"
#: Rule 9's node (domain ``dfm``), registered by the native op library, and its
#: largest inner dimension (``kMixMaxK`` in kernels/csrc/dynamic_channelwise_conv.cc).
QLINEAR_MIXTURE_OP = "QLinearMixture"
MIXTURE_MAX_K = 64
_EIGHT_BIT = (onnx.TensorProto.UINT8, onnx.TensorProto.INT8)


@dataclasses.dataclass
class CpuRewrite:
    """A rewritten graph and what was changed.

    Attributes:
        model: the rewritten model (a copy).
        replaced: the replaced node's name -> the names of what replaced it (rule 1:
            ConvTranspose -> (conv node, last shuffle node); rule 5: BatchNormalization
            -> (folded bank initializer, Add node); rule 6: ReduceMean ->
            (GlobalAveragePool node, its output)).
    """

    model: onnx.ModelProto
    replaced: dict[str, tuple[str, str]]


def _attr(node: onnx.NodeProto, name: str, default: object) -> object:
    for a in node.attribute:
        if a.name == name:
            return helper.get_attribute_value(a)
    return default


def _set_nodes(graph: onnx.GraphProto, nodes: list[onnx.NodeProto]) -> None:
    """Give ``graph`` these nodes and drop the initializers no node reads any more."""
    del graph.node[:]
    graph.node.extend(nodes)
    used = {i for n in graph.node for i in n.input}
    keep = [i for i in graph.initializer if i.name in used]
    del graph.initializer[:]
    graph.initializer.extend(keep)


def _set_read_nodes(graph: onnx.GraphProto, nodes: list[onnx.NodeProto]) -> None:
    """:func:`_set_nodes` without the ``DequantizeLinear`` nodes whose output nothing
    reads any more (a rewired quantised graph's bypassed or replaced ones)."""
    used = {name for n in nodes for name in n.input} | {o.name for o in graph.output}
    _set_nodes(graph, [n for n in nodes
                       if n.op_type != "DequantizeLinear" or n.output[0] in used])


def _use_counts(graph: onnx.GraphProto) -> dict[str, int]:
    """Tensor name -> how many node inputs read it."""
    uses: dict[str, int] = {}
    for node in graph.node:
        for name in node.input:
            uses[name] = uses.get(name, 0) + 1
    return uses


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


def _static_shapes(model: onnx.ModelProto) -> dict[str, tuple[int | None, ...]]:
    """Tensor name -> its shape from shape inference (None for a dimension it left open,
    () where it knows none): :func:`calibration.twin.value_types`' dims."""
    from calibration.twin import value_types

    return {name: dims for name, (_, dims) in value_types(model).items()}


def _static_widths(model: onnx.ModelProto) -> dict[str, int]:
    """Tensor name -> its static width (last dim of a 4-D tensor), from shape inference."""
    return {name: dims[3] for name, dims in _static_shapes(model).items()
            if len(dims) == 4 and dims[3] is not None}


def _nhwc_shuffle(phases: str, output: str, name: str, c_out: int, width: int
                  ) -> tuple[list[onnx.NodeProto], list[onnx.TensorProto]]:
    """The 2x2 pixel shuffle of DCR-ordered phases as Transpose / Reshape / Transpose.

    ``phases`` (N, 4 C, H, W) with channel ``(2a + b) C + o`` -> ``output`` (N, C, 2H, 2W),
    ``output[n, o, 2i + a, 2j + b] = phases[n, (2a + b) C + o, i, j]``: to NHWC
    (N, H, W, 2, 2, C), swap the W and a axes (blocks of 2 C contiguous elements,
    a block copy), back to (N, C, 2H, 2W). After ORT's layout transformer puts the
    neighbouring QLinearConvs in NHWC, the first and last Transposes cancel against
    the ones it inserts, leaving one block-copy Transpose where DepthToSpace needed
    an element-wise 6-D shuffle between two layout Transposes.
    """
    nhwc, split, swapped, merged = (f"{phases}/{s}" for s in ("nhwc", "split", "swapped",
                                                               "merged"))
    shape6 = numpy_helper.from_array(np.array([0, 0, 0, 2, 2, c_out], np.int64),
                                     f"{name}/shuffle_shape6")
    shape4 = numpy_helper.from_array(np.array([0, -1, 2 * width, c_out], np.int64),
                                     f"{name}/shuffle_shape4")
    nodes = [
        helper.make_node("Transpose", [phases], [nhwc], name=f"{name}/to_nhwc",
                         perm=[0, 2, 3, 1]),
        helper.make_node("Reshape", [nhwc, shape6.name], [split], name=f"{name}/split"),
        helper.make_node("Transpose", [split], [swapped], name=f"{name}/shuffle",
                         perm=[0, 1, 3, 2, 4, 5]),
        helper.make_node("Reshape", [swapped, shape4.name], [merged], name=f"{name}/merge"),
        helper.make_node("Transpose", [merged], [output], name=f"{name}/to_nchw",
                         perm=[0, 3, 1, 2]),
    ]
    return nodes, [shape6, shape4]


def convtranspose_to_shuffle(model: onnx.ModelProto, *, nhwc: bool = True) -> CpuRewrite:
    """Rewrite every kernel-2 stride-2 ConvTranspose as a 1x1 Conv + a pixel shuffle (exact).

    Args:
        model: the graph.
        nhwc: the shuffle as Transpose / Reshape for ORT's NHWC int8 layout (rule 1 of
            the module docstring); False: ``DepthToSpace`` (CRD).

    Returns:
        :class:`CpuRewrite` (a copy; ``model`` is not modified). Weights
        that no node uses any more are dropped.
    """
    out = onnx.ModelProto()
    out.CopyFrom(model)
    graph = out.graph
    widths = _static_widths(out) if nhwc else {}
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
        width = widths.get(node.input[0])
        # filter (2a + b) C_out + o = W[:, o, a, b] (DCR) for the NHWC shuffle, else 4o + 2a + b
        order = (2, 3, 1, 0) if width else (1, 2, 3, 0)
        weight = np.ascontiguousarray(w.transpose(*order).reshape(4 * c_out, c_in, 1, 1))
        inputs = [node.input[0], f"{name}/phase_weight"]
        new_inits.append(numpy_helper.from_array(weight, inputs[1]))
        if len(node.input) > 2 and node.input[2]:
            b = numpy_helper.to_array(inits[node.input[2]])
            bias = np.tile(b, 4) if width else np.repeat(b, 4)
            inputs.append(f"{name}/phase_bias")
            new_inits.append(numpy_helper.from_array(bias, inputs[2]))
        phases = f"{node.output[0]}/phases"
        conv = helper.make_node("Conv", inputs, [phases], name=f"{name}/phase_conv",
                                kernel_shape=[1, 1])
        if width:
            shuffle, consts = _nhwc_shuffle(phases, node.output[0], name, c_out, width)
            new_inits += consts
        else:
            shuffle = [helper.make_node("DepthToSpace", [phases], [node.output[0]],
                                        name=f"{name}/depth_to_space", blocksize=2, mode="CRD")]
        nodes += [conv, *shuffle]
        replaced[node.name] = (conv.name, shuffle[-1].name)
    if replaced:
        graph.initializer.extend(new_inits)
        _set_nodes(graph, nodes)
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


#: Data-movement ops a signed operand is followed back through (rule 4).
_RESHAPES = ("Reshape", "Flatten", "Squeeze", "Unsqueeze")


def signed_operands(model: onnx.ModelProto) -> list[str]:
    """Tensors rule 4 of the module docstring quantises as symmetric int8 (graph order).

    Each MatMul's second input that is not an initializer, and the tensors it
    is reshaped from (through :data:`_RESHAPES` whose input has that one
    consumer and is no initializer).
    """
    inits = {i.name for i in model.graph.initializer}
    producer = {o: n for n in model.graph.node for o in n.output}
    uses = _use_counts(model.graph)
    picked: list[str] = []
    for node in model.graph.node:
        if node.op_type != "MatMul" or node.input[1] in inits:
            continue
        name = node.input[1]
        picked.append(name)
        source = producer.get(name)
        while (source is not None and source.op_type in _RESHAPES
               and source.input[0] not in inits and uses.get(source.input[0]) == 1):
            name = source.input[0]
            picked.append(name)
            source = producer.get(name)
    return list(dict.fromkeys(picked))


def _mixture_bank(bn: onnx.NodeProto, producer: dict[str, onnx.NodeProto],
                  inits: dict[str, onnx.TensorProto], uses: dict[str, int]
                  ) -> tuple[onnx.NodeProto, np.ndarray] | None:
    """When ``bn`` normalises a DFM's ``W2 F'`` (rule 5's pattern, intermediates used
    once): the node that reads the bank initializer (the export's ``Reshape`` of it,
    input 0, or the mixing MatMul itself, input 1, where the exporter folded that
    Reshape into an (M, C*C) initializer) and the bank as (M, C, C) weights; else None."""
    name, node = bn.input[0], None
    for op, index in (("Reshape", 0), ("MatMul", 0), ("Reshape", 0), ("MatMul", 1)):
        node = producer.get(name)
        if node is None or node.op_type != op or uses.get(name) != 1:
            return None
        name = node.input[index]
    if name not in inits:                                  # the export's Reshape(bank)
        node = producer.get(name)
        if node is None or node.op_type != "Reshape" or uses.get(name) != 1:
            return None
        name = node.input[0]
    if name not in inits or uses.get(name) != 1 or bn.input[1] not in inits:
        return None
    channels = numpy_helper.to_array(inits[bn.input[1]]).shape[0]
    bank = numpy_helper.to_array(inits[name])
    if bank.size % (channels * channels) or bank.shape[-1] not in (channels,
                                                                   channels * channels):
        return None
    return node, bank.reshape(-1, channels, channels)


def fold_mixture_norm(model: onnx.ModelProto) -> CpuRewrite:
    """Fold each DFM's output BatchNormalization into its kernel bank (rule 5).

    Returns:
        :class:`CpuRewrite` (a copy); ``replaced`` maps each BN's name to (the bank's
        new initializer, the ``Add`` node) names.
    """
    out = onnx.ModelProto()
    out.CopyFrom(model)
    graph = out.graph
    inits = {i.name: i for i in graph.initializer}
    producer = {o: n for n in graph.node for o in n.output}
    uses = _use_counts(graph)
    replaced: dict[str, tuple[str, str]] = {}
    nodes: list[onnx.NodeProto] = []
    for node in graph.node:
        found = None
        if (node.op_type == "BatchNormalization" and len(node.output) == 1
                and not _attr(node, "training_mode", 0)
                and all(i in inits for i in node.input[1:5])):
            found = _mixture_bank(node, producer, inits, uses)
        if found is None:
            nodes.append(node)
            continue
        reader, bank = found
        index = 0 if reader.op_type == "Reshape" else 1
        gamma, beta, mean, var = (numpy_helper.to_array(inits[i]).astype(np.float64)
                                  for i in node.input[1:5])
        scale = gamma / np.sqrt(var + float(_attr(node, "epsilon", 1e-5)))
        name = node.name or node.output[0]
        shape = numpy_helper.to_array(inits[reader.input[index]]).shape
        folded = f"{reader.input[index]}/norm_folded"
        graph.initializer.append(numpy_helper.from_array(
            (bank * scale[None, :, None]).astype(bank.dtype).reshape(shape), folded))
        reader.input[index] = folded
        bias = f"{name}/bias"
        graph.initializer.append(numpy_helper.from_array(
            (beta - mean * scale).astype(np.float32).reshape(1, -1, 1, 1), bias))
        add = helper.make_node("Add", [node.input[0], bias], [node.output[0]],
                               name=f"{name}/as_add")
        nodes.append(add)
        replaced[node.name] = (folded, add.name)
    if replaced:
        _set_nodes(graph, nodes)
    return CpuRewrite(out, replaced)


def _spatial_mean(node: onnx.NodeProto, inits: dict[str, onnx.TensorProto],
                  shapes: dict[str, tuple[int | None, ...]]) -> bool:
    """Whether ``node`` is a ReduceMean over the two spatial axes of a 4-D tensor that
    keeps its dims (rule 6's pattern); axes from the input (opset >= 18) or the attribute."""
    if node.op_type != "ReduceMean" or len(shapes.get(node.input[0], ())) != 4:
        return False
    if not _attr(node, "keepdims", 1):
        return False
    if len(node.input) > 1 and node.input[1]:
        if node.input[1] not in inits:
            return False
        axes = numpy_helper.to_array(inits[node.input[1]]).tolist()
    else:
        axes = _attr(node, "axes", None)
    return axes is not None and sorted(a % 4 for a in axes) == [2, 3]


def mean_to_global_pool(model: onnx.ModelProto) -> CpuRewrite:
    """Rewrite each ReduceMean over H and W of an (N, C, H, W) tensor as GlobalAveragePool
    (rule 6; exact: the same mean, the same (N, C, 1, 1) output and tensor name).

    Returns:
        :class:`CpuRewrite` (a copy); ``replaced`` maps each ReduceMean's name to (the
        GlobalAveragePool node's name, its output).
    """
    out = onnx.ModelProto()
    out.CopyFrom(model)
    graph = out.graph
    inits = {i.name: i for i in graph.initializer}
    shapes = _static_shapes(out)
    replaced: dict[str, tuple[str, str]] = {}
    nodes: list[onnx.NodeProto] = []
    for node in graph.node:
        if not _spatial_mean(node, inits, shapes):
            nodes.append(node)
            continue
        name = node.name or node.output[0]
        pool = helper.make_node("GlobalAveragePool", [node.input[0]], [node.output[0]],
                                name=f"{name}/global_pool")
        nodes.append(pool)
        replaced[node.name] = (pool.name, node.output[0])
    if replaced:
        _set_nodes(graph, nodes)
    return CpuRewrite(out, replaced)


def pools_after_float(model: onnx.ModelProto, float_nodes: Collection[str]) -> list[str]:
    """MaxPool nodes rule 2 keeps float because a float node feeds them, directly or
    through a Relu (an excluded first convolution: else its uint8 NCHW MaxPool runs
    slowly); names in graph order."""
    kept = set(float_nodes)
    producer = {o: n for n in model.graph.node for o in n.output}
    picked = []
    for node in model.graph.node:
        if node.op_type != "MaxPool" or node.name in kept:
            continue
        source = producer.get(node.input[0])
        if source is not None and source.op_type == "Relu" and source.name not in kept:
            source = producer.get(source.input[0])
        if source is not None and source.name in kept:
            picked.append(node.name)
    return picked


def pools_read_float(model: onnx.ModelProto, pools: Collection[str]) -> list[str]:
    """Rule 2 on a quantised (QDQ) graph, in place: each of ``pools`` that reads
    ``DequantizeLinear(QuantizeLinear(x))`` reads ``x`` itself.

    A MaxPool after a ``Relu`` has the range of its input, so the quantiser gives its
    output the input's scale and zero point, and ORT drops such a DQ / Q pair around a
    MaxPool: the pool kept float by :func:`pools_after_float` would run on uint8 in NCHW
    after all. Reading the float tensor, it runs float (max-pooling commutes with the
    monotone quantisation, so only the rounding point moves). Returns the pools rewired.
    """
    producer = {o: n for n in model.graph.node for o in n.output}
    rewired = []
    for node in model.graph.node:
        if node.op_type != "MaxPool" or node.name not in pools:
            continue
        dq = producer.get(node.input[0])
        q = producer.get(dq.input[0]) if dq is not None and dq.op_type == "DequantizeLinear" \
            else None
        if q is not None and q.op_type == "QuantizeLinear":
            node.input[0] = q.input[0]
            rewired.append(node.name)
    if rewired:
        _set_read_nodes(model.graph, list(model.graph.node))
    return rewired


def _is_init_dq(node: onnx.NodeProto | None, inits: dict[str, onnx.TensorProto]) -> bool:
    """Whether ``node`` is a ``DequantizeLinear`` of initializers only."""
    return (node is not None and node.op_type == "DequantizeLinear"
            and all(not name or name in inits for name in node.input))


def _chunk_count(filter_bytes: int, channels: int, max_bytes: int) -> int:
    """Rule 7's chunks of a filter: the fewest (a power of two) of at most ``max_bytes``
    each, each a multiple of :data:`_CHUNK_ALIGN` channels; 1 where there is no such
    split."""
    chunks = 1
    while filter_bytes > chunks * max_bytes:
        chunks *= 2
        if channels % (chunks * _CHUNK_ALIGN):
            return 1
    return chunks


def wide_filters(model: onnx.ModelProto, max_bytes: int | None = None) -> dict[str, int]:
    """Rule 7's convolutions of a quantised (QDQ) graph: node name (its output's, where it
    has none) -> chunk count.

    Picked: a one-group ``Conv`` whose filter is the ``DequantizeLinear`` (per tensor,
    or per output channel on axis 0) of an int8 initializer of more than ``max_bytes``,
    whose bias, if any, is an initializer or the ``DequantizeLinear`` of one, and whose
    output only a ``QuantizeLinear`` reads (``max_bytes`` None: :data:`WIDE_FILTER_BYTES`).
    Reads the initializers' dims only: ``model`` may be loaded without its external data.
    """
    return {_label(model.graph.node[at]): chunks
            for at, chunks in _wide_filter_positions(model, max_bytes).items()}


def _label(node: onnx.NodeProto) -> str:
    """A node's name, or its first output's where it has none (unique either way)."""
    return node.name or node.output[0]


def _wide_filter_positions(model: onnx.ModelProto, max_bytes: int | None) -> dict[int, int]:
    """:func:`wide_filters` by position in the graph's node list (names may be empty)."""
    limit = WIDE_FILTER_BYTES if max_bytes is None else max_bytes
    graph = model.graph
    inits = {i.name: i for i in graph.initializer}
    producer = {o: n for n in graph.node for o in n.output}
    readers: dict[str, list[onnx.NodeProto]] = {}
    for node in graph.node:
        for name in node.input:
            readers.setdefault(name, []).append(node)
    outputs = {o.name for o in graph.output}
    picked: dict[int, int] = {}
    for at, node in enumerate(graph.node):
        if node.op_type != "Conv" or int(_attr(node, "group", 1)) != 1:
            continue
        weight = producer.get(node.input[1])
        users = readers.get(node.output[0], [])
        bias = node.input[2] if len(node.input) > 2 else ""
        if (not _is_init_dq(weight, inits)
                or inits[weight.input[0]].data_type != onnx.TensorProto.INT8
                or (int(np.prod(inits[weight.input[1]].dims)) > 1     # per channel...
                    and int(_attr(weight, "axis", 1)) != 0)            # ...on another axis
                or node.output[0] in outputs or len(users) != 1
                or users[0].op_type != "QuantizeLinear"
                or (bias and bias not in inits and not _is_init_dq(producer.get(bias),
                                                                    inits))):
            continue
        dims = list(inits[weight.input[0]].dims)
        chunks = _chunk_count(int(np.prod(dims)), dims[0], limit)
        if chunks > 1:
            picked[at] = chunks
    return picked


def _chunk_of(inits: dict[str, onnx.TensorProto], name: str, part: slice, new: str,
              channels: int) -> onnx.TensorProto | None:
    """The output-channel slice ``part`` of initializer ``name``, named ``new``; None for
    a value with no channel axis (a per-tensor scale or zero point: the chunk shares it)."""
    value = numpy_helper.to_array(inits[name])
    if value.ndim == 0 or value.shape[0] != channels:
        return None
    return numpy_helper.from_array(np.ascontiguousarray(value[part]), new)


def _chunk_dq(dq: onnx.NodeProto, inits: dict[str, onnx.TensorProto], part: slice,
              prefix: str, channels: int) -> tuple[onnx.NodeProto, list[onnx.TensorProto]]:
    """``DequantizeLinear`` ``prefix`` of the ``part`` slice of ``dq``'s initializers."""
    names, made = [], []
    for slot, name in enumerate(dq.input):
        piece = _chunk_of(inits, name, part, f"{prefix}/{slot}", channels) if name else None
        names.append(piece.name if piece is not None else name)
        made += [piece] if piece is not None else []
    node = helper.make_node("DequantizeLinear", names, [f"{prefix}/value"], name=prefix)
    node.attribute.extend(dq.attribute)
    return node, made


def split_wide_filters(model: onnx.ModelProto, max_bytes: int | None = None
                       ) -> dict[str, int]:
    """Rule 7 on a quantised (QDQ) graph, in place: each of :func:`wide_filters`'
    convolutions becomes its output-channel chunks joined by a ``Concat``.

    Chunk ``k`` of a ``Conv`` named ``c``: ``c/chunk<k>/weight`` (the ``DequantizeLinear``
    of its slice of the int8 filter and of per-channel scales and zero points), its bias
    likewise (``c/chunk<k>/bias``), ``c/chunk<k>`` (the Conv, same attributes), then a
    ``QuantizeLinear`` / ``DequantizeLinear`` pair with the scale and zero point of the
    ``QuantizeLinear`` that read the whole output. ``c/concat`` (axis 1) writes the
    original output tensor, which that ``QuantizeLinear`` still reads. ORT fuses each
    chunk into a ``QLinearConv`` and the Concat into a ``QLinearConcat`` of equal scales:
    the same uint8 values as the whole convolution. Needs the initializers' values.

    Returns:
        The split convolutions' names -> their chunk counts (empty: nothing changed).
    """
    graph = model.graph
    picked = _wide_filter_positions(model, max_bytes)
    if not picked:
        return {}
    names = {_label(graph.node[at]): chunks for at, chunks in picked.items()}
    inits = {i.name: i for i in graph.initializer}
    producer = {o: n for n in graph.node for o in n.output}
    reader = {name: n for n in graph.node for name in n.input}
    nodes: list[onnx.NodeProto] = []
    for at, node in enumerate(graph.node):
        chunks = picked.get(at)
        if chunks is None:
            nodes.append(node)
            continue
        weight = producer[node.input[1]]
        channels = int(inits[weight.input[0]].dims[0])
        quant = reader[node.output[0]]
        bias = node.input[2] if len(node.input) > 2 else ""
        parts = []
        for k in range(chunks):
            part = slice(k * channels // chunks, (k + 1) * channels // chunks)
            prefix = f"{_label(node)}/chunk{k}"
            w_dq, made = _chunk_dq(weight, inits, part, f"{prefix}/weight", channels)
            nodes.append(w_dq)
            inputs = [node.input[0], w_dq.output[0]]
            if bias in inits:
                made.append(_chunk_of(inits, bias, part, f"{prefix}/bias", channels))
                inputs.append(made[-1].name)
            elif bias:
                b_dq, b_made = _chunk_dq(producer[bias], inits, part, f"{prefix}/bias",
                                         channels)
                nodes.append(b_dq)
                made += b_made
                inputs.append(b_dq.output[0])
            graph.initializer.extend(made)
            conv = helper.make_node("Conv", inputs, [f"{prefix}/output"], name=prefix)
            conv.attribute.extend(node.attribute)
            q = helper.make_node("QuantizeLinear", [conv.output[0], *quant.input[1:]],
                                 [f"{prefix}/quantised"], name=f"{prefix}/quantise")
            dq = helper.make_node("DequantizeLinear", [q.output[0], *quant.input[1:]],
                                  [f"{prefix}/dequantised"], name=f"{prefix}/dequantise")
            q.attribute.extend(quant.attribute)
            dq.attribute.extend(a for a in quant.attribute if a.name == "axis")
            nodes += [conv, q, dq]
            parts.append(dq.output[0])
        nodes.append(helper.make_node("Concat", parts, [node.output[0]], axis=1,
                                      name=f"{_label(node)}/concat"))
    _set_read_nodes(graph, nodes)
    return names


def _per_tensor_params(node: onnx.NodeProto, inits: dict[str, onnx.TensorProto]) -> bool:
    """Whether a Q / DQ node's scale and zero point are one-value initializers, the zero
    point 8-bit."""
    if len(node.input) < 3 or not all(name in inits for name in node.input[1:3]):
        return False
    scale, zero = inits[node.input[1]], inits[node.input[2]]
    return (int(np.prod(scale.dims)) == 1 and int(np.prod(zero.dims)) == 1
            and scale.data_type == onnx.TensorProto.FLOAT and zero.data_type in _EIGHT_BIT)


class _GraphIndex:
    """Rules 8 and 9's view of a graph: its nodes (a list, by position), initializers and
    producers by name, and which single node reads a tensor."""

    def __init__(self, graph: onnx.GraphProto) -> None:
        self.nodes = list(graph.node)
        self.inits = {i.name: i for i in graph.initializer}
        self.producer = {o: n for n in self.nodes for o in n.output}
        self._readers: dict[str, list[int]] = {}
        for k, node in enumerate(self.nodes):
            for name in node.input:
                self._readers.setdefault(name, []).append(k)
        self._outputs = {o.name for o in graph.output}

    def only_reader(self, name: str) -> int | None:
        """The position of the one node that reads ``name``; None where several or none
        do, or ``name`` is a graph output."""
        users = self._readers.get(name, [])
        return users[0] if len(users) == 1 and name not in self._outputs else None


def _rebuild(graph: onnx.GraphProto, replaced: dict[int, onnx.NodeProto],
             dropped: Collection[int], stale: Collection[str]) -> None:
    """Rules 8 and 9's last step: the node at each position of ``replaced`` swapped for its
    replacement, those at ``dropped`` removed, the value_info of the ``stale`` tensors
    dropped, and the ``DequantizeLinear`` nodes nothing reads any more removed
    (:func:`_set_read_nodes`)."""
    nodes = [replaced.get(at, node) for at, node in enumerate(graph.node) if at not in dropped]
    keep = [v for v in graph.value_info if v.name not in stale]
    del graph.value_info[:]
    graph.value_info.extend(keep)
    _set_read_nodes(graph, nodes)


@dataclasses.dataclass(frozen=True)
class _QuantisedDfm:
    """Rule 8's match: the dfm node, its input's DequantizeLinear, the reshapes between
    it and the QuantizeLinear (in order), that QuantizeLinear, and the dfm node's and the
    Q's positions in the graph's node list (names may be empty)."""

    dfm: onnx.NodeProto
    dq: onnx.NodeProto
    reshapes: tuple[onnx.NodeProto, ...]
    q: onnx.NodeProto
    at: int
    q_at: int


def _quantised_dfms(model: onnx.ModelProto) -> list[_QuantisedDfm]:
    """Rule 8's matches in graph order (:func:`qlinear_dfm_nodes`)."""
    from calibration.twin import DFM_DOMAIN, DFM_OP

    index = _GraphIndex(model.graph)
    nodes, inits, producer, only_reader = (index.nodes, index.inits, index.producer,
                                           index.only_reader)
    found = []
    for at, node in enumerate(nodes):
        if node.op_type != DFM_OP or node.domain != DFM_DOMAIN:
            continue
        dq = producer.get(node.input[0])
        if dq is None or dq.op_type != "DequantizeLinear" or not _per_tensor_params(dq, inits):
            continue
        reshapes: list[onnx.NodeProto] = []
        user = only_reader(node.output[0])
        while user is not None and nodes[user].op_type in _RESHAPES and (
                nodes[user].input[0] == (reshapes[-1] if reshapes else node).output[0]):
            reshapes.append(nodes[user])
            user = only_reader(nodes[user].output[0])
        if (user is not None and nodes[user].op_type == "QuantizeLinear"
                and _per_tensor_params(nodes[user], inits)):
            found.append(_QuantisedDfm(node, dq, tuple(reshapes), nodes[user], at, user))
    return found


def qlinear_dfm_nodes(model: onnx.ModelProto) -> list[str]:
    """Rule 8's ``dfm`` nodes of a quantised (QDQ) graph, by name.

    Picked: a ``DynamicChannelwiseConv`` (domain ``dfm``) whose X is a
    ``DequantizeLinear`` and whose output reaches a ``QuantizeLinear`` through nothing but
    :data:`_RESHAPES` (the quantiser puts the Q after the reshape of ``W2 F'``), each
    tensor on the way read by the next node only and no graph output; both Q and DQ with
    one-value initializer scales and 8-bit zero points. Reads the graph only: ``model``
    may be loaded without its external data.
    """
    return [m.dfm.name for m in _quantised_dfms(model)]


def fuse_qlinear_dfm(model: onnx.ModelProto) -> list[str]:
    """Rule 8 on a quantised (QDQ) graph, in place: each of :func:`qlinear_dfm_nodes` with
    its ``QuantizeLinear`` becomes one ``QLinearDynamicChannelwiseConv`` (the dfm node's
    name and attributes) reading the ``DequantizeLinear``'s input, scale and zero point,
    W, and the ``QuantizeLinear``'s scale and zero point. Without reshapes it writes the
    Q's output; otherwise ``<dfm output>/quantised``, and the reshapes (exact on the
    8-bit values: per-tensor parameters) carry it to the Q's output. The
    ``DequantizeLinear`` goes where nothing else reads it; the value_info of the float
    tensors that are now 8-bit or gone is dropped. Graph only: the model may be loaded
    without its external data.

    Returns:
        The rewritten dfm nodes' names (empty: nothing changed).
    """
    from calibration.twin import DFM_DOMAIN

    matches = _quantised_dfms(model)
    if not matches:
        return []
    stale = {t for m in matches for n in (m.dfm, *m.reshapes) for t in n.output}
    replaced = {}
    for m in matches:
        out = f"{m.dfm.output[0]}/quantised" if m.reshapes else m.q.output[0]
        fused = helper.make_node(QLINEAR_DFM_OP,
                                 [*m.dq.input[:3], m.dfm.input[1], *m.q.input[1:3]], [out],
                                 name=m.dfm.name, domain=DFM_DOMAIN)
        fused.attribute.extend(m.dfm.attribute)
        replaced[m.at] = fused
        for k, r in enumerate(m.reshapes):          # the same nodes, now on 8-bit values
            r.input[0] = m.reshapes[k - 1].output[0] if k else out
        if m.reshapes:
            m.reshapes[-1].output[0] = m.q.output[0]
    _rebuild(model.graph, replaced, {m.q_at for m in matches}, stale)
    return [m.dfm.name for m in matches]


@dataclasses.dataclass(frozen=True)
class _QuantisedMixture:
    """Rule 9's match: the MatMul's position, its two DequantizeLinear nodes and the
    QuantizeLinear that reads it (with its position)."""

    at: int
    dq_a: onnx.NodeProto
    dq_b: onnx.NodeProto
    q: onnx.NodeProto
    q_at: int


def _quantised_mixtures(model: onnx.ModelProto) -> list[_QuantisedMixture]:
    """Rule 9's matches in graph order (:func:`qlinear_mixture_nodes`)."""
    from calibration.twin import DFM_DOMAIN

    if not any(o.domain == DFM_DOMAIN for o in model.opset_import):
        return []    # a graph of standard ops only stays one
    index = _GraphIndex(model.graph)
    nodes, inits, producer = index.nodes, index.inits, index.producer
    shapes = _static_shapes(model)

    def dq_of(name: str) -> onnx.NodeProto | None:
        dq = producer.get(name)
        ok = (dq is not None and dq.op_type == "DequantizeLinear"
              and _per_tensor_params(dq, inits))
        return dq if ok else None

    found = []
    for at, node in enumerate(nodes):
        if node.op_type != "MatMul":
            continue
        dq_a, dq_b = dq_of(node.input[0]), dq_of(node.input[1])
        user = index.only_reader(node.output[0])
        if dq_a is None or dq_b is None or user is None:
            continue
        q = nodes[user]
        a, b = (tuple(inits[n].dims) if n in inits else shapes.get(n, ())
                for n in (dq_a.input[0], dq_b.input[0]))
        if (q.op_type == "QuantizeLinear" and _per_tensor_params(q, inits)
                and len(a) == 2 and len(b) == 2 and a[1] is not None and a[1] == b[0]
                and 1 <= a[1] <= MIXTURE_MAX_K):
            found.append(_QuantisedMixture(at, dq_a, dq_b, q, user))
    return found


def qlinear_mixture_nodes(model: onnx.ModelProto) -> list[str]:
    """Rule 9's ``MatMul`` nodes of a quantised (QDQ) graph, by label (name, or output).

    Picked: a ``MatMul`` of two ``DequantizeLinear`` outputs whose 8-bit inputs are 2-D,
    (N, K) and (K, L) with K <= :data:`MIXTURE_MAX_K` (shape inference, or the
    initializer's dims), read by one ``QuantizeLinear`` only and no graph output; every
    Q / DQ with one-value initializer scales and 8-bit zero points (a bank the quantiser
    took for a weight, an initializer the MatMul reads directly, has per-column scales
    and stays); only in a graph that already imports the ``dfm`` domain (it needs the
    native library anyway; a graph of standard ops stays one). In DFM-RTFNet: each DFM's
    ``alpha x bank``. Reads the graph only: ``model`` may be loaded without its external
    data.
    """
    return [_label(model.graph.node[m.at]) for m in _quantised_mixtures(model)]


def fuse_qlinear_mixture(model: onnx.ModelProto) -> list[str]:
    """Rule 9 on a quantised (QDQ) graph, in place: each of :func:`qlinear_mixture_nodes`
    with its ``QuantizeLinear`` becomes one ``QLinearMixture`` node (the MatMul's name)
    reading both ``DequantizeLinear`` nodes' inputs, scales and zero points and the
    ``QuantizeLinear``'s scale and zero point, and writing the Q's output. A
    ``DequantizeLinear`` goes where nothing else reads it; the MatMul's float output's
    value_info is dropped. Graph only: the model may be loaded without its external data.

    Returns:
        The rewritten MatMul nodes' labels (empty: nothing changed).
    """
    from calibration.twin import DFM_DOMAIN

    matches = _quantised_mixtures(model)
    if not matches:
        return []
    nodes = model.graph.node
    labels = [_label(nodes[m.at]) for m in matches]
    stale = {nodes[m.at].output[0] for m in matches}
    replaced = {m.at: helper.make_node(
        QLINEAR_MIXTURE_OP, [*m.dq_a.input[:3], *m.dq_b.input[:3], *m.q.input[1:3]],
        [m.q.output[0]], name=nodes[m.at].name, domain=DFM_DOMAIN) for m in matches}
    _rebuild(model.graph, replaced, {m.q_at for m in matches}, stale)
    return labels
