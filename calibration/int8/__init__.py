"""Static INT8 quantisation (QDQ) of an exported model, calibrated on its standard-op twin.

The route, step by step:

1. **Frames.** The calibration frames are ``frames`` frames spread evenly
   over the ``data`` dataset (a GMRP / KITTI road / edge-synth folder), fed
   through :func:`edge.preprocess.frame_inputs` with the model's metadata:
   the one input function of training, evaluation and the runtime. The
   evaluation frames are ``eval_data``'s, or else (also when ``eval_data``
   is the ``data`` folder itself) the frames of ``data`` left over:
   disjoint from the calibration frames by construction.
2. **Twin.** ORT's calibrator cannot load the native ``dfm`` library, so the
   ranges are collected on the standard-op twin (:mod:`calibration.twin`):
   the same weights and tensor names, every ``DynamicChannelwiseConv``
   replaced by its standard decomposition.
3. **Ranges.** ``onnxruntime.quantization.create_calibrator`` with MinMax,
   Entropy or Percentile (``method``) on the twin; the ranges are saved as
   ORT's calibration cache (``save_tensors_data``).
4. **Quantise the requested form** with ``quantize_static`` reading that
   cache: QDQ format, per-channel int8 weights (symmetric), activations
   ``uint8`` asymmetric by default (ORT's choice for x86 with VNNI;
   ``activation_type="int8"`` + ``symmetric_activations`` for ARM / GPU
   back ends). ``form="custom"`` quantises the custom graph itself: its
   ``dfm`` nodes are excluded and stay float (their inputs are
   ``DequantizeLinear`` outputs or float nodes, their outputs feed
   ``QuantizeLinear`` or float nodes) and run with the native kernel.
   ``form="standard"`` quantises the twin, with the decomposition nodes
   likewise kept float. ``target="tensorrt"`` makes every zero point 0
   (TensorRT takes only symmetric int8 Q/DQ): int8 symmetric activations,
   per-channel symmetric int8 weights, float biases, no CPU rewrites; the
   dfm nodes get TensorRT's plugin attributes and the result must pass
   ``check-trt`` (:func:`calibration.int8.model.check_for_tensorrt`). With
   ``cpu_speedups`` (the cpu target's default)
   the graph first gets the exact rewrites and float rules of
   :mod:`calibration.rewrites` that make ORT's CPU kernels fast, and the
   quantised graph its wide filters split by output channels (rule 7,
   ``split_filters``), each ``DequantizeLinear -> dfm -> QuantizeLinear`` one
   ``QLinearDynamicChannelwiseConv`` node (rule 8, ``qlinear_dfm``) and each DFM's
   quantised kernel mixture one ``QLinearMixture`` node (rule 9, ``qlinear_mixture``).
5. **Float islands** (``exclude``): node names, and the keywords ``first``
   (the convolutions reading the network inputs), ``last`` (the
   (transposed) convolutions nearest the logits) and ``generators`` (each
   DFM's kernel-generating branch: the nodes whose only use is the ``dfm``
   node's kernel input ``W``; found on the input graph's dfm nodes, so a
   standard-form input has none). ``exclude=("auto",)`` tries none, then
   ``first`` + ``last``, then also ``generators``, and keeps the first whose
   argmax agreement with FP32 on the calibration frames reaches
   ``min_agreement``: no evaluation frame is used for the choice.
6. **TensorRT table.** ``onnxruntime.quantization.write_calibration_table``
   on the ranges of the tensors of the input FP32 graph (the float model
   the TensorRT EP is given: that model, or its tensorrt-form export, which
   has the same tensor names): ``calibration.json``,
   ``calibration.flatbuffers`` and ``calibration.cache`` (renamed
   ``<out stem>.calibration.*``). This is the table **ONNX Runtime's
   TensorRT execution provider** reads (``trt_int8_calibration_table_name``)
   with the float model, not a native TensorRT calibration cache
   (``trtexec --calib`` / ``IInt8Calibrator`` files differ). Each entry is
   the symmetric range ``max(|lowest|, |highest|)`` (TensorRT's dynamic
   ranges are symmetric), floored at ``1e-6``.

The INT8 model carries the input model's metadata with ``precision:
int8`` and the quantisation options (``quantization``, JSON).

Modules, one job each: :mod:`~calibration.int8.options` (options, result,
choices), :mod:`~calibration.int8.frames` (step 1),
:mod:`~calibration.int8.quantize` (steps 2-4 and the level search of 5),
:mod:`~calibration.int8.islands` (step 5), :mod:`~calibration.int8.table`
(step 6), :mod:`~calibration.int8.model` (the input checks and the
metadata), :mod:`~calibration.int8.job` (:func:`quantize_int8`) and
:mod:`~calibration.int8.report` (the FP32 / FP16 / INT8 comparison). Names
resolve lazily. Tested by ``tests/calibration/test_int8.py`` and
``tests/cli/test_calibrate.py``.
"""

from __future__ import annotations

from kernels.lazy import lazy_exports

_LAZY: dict[str, str] = {
    "ACTIVATION_TYPES": "calibration.int8.options",
    "AUTO_LEVELS": "calibration.int8.options",
    "EXCLUDE_KEYWORDS": "calibration.int8.options",
    "FORMS": "calibration.int8.options",
    "METHODS": "calibration.int8.options",
    "TARGETS": "calibration.int8.options",
    "Int8Options": "calibration.int8.options",
    "Int8Result": "calibration.int8.options",
    "FeedReader": "calibration.int8.frames",
    "exclusion_nodes": "calibration.int8.islands",
    "calibration_table_paths": "calibration.int8.table",
    "quantize_int8": "calibration.int8.job",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
