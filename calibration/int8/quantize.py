"""Ranges on the standard-op twin, carried to the requested form (steps 2-5 of
:mod:`calibration.int8`).

ORT's calibrator cannot load the native ``dfm`` library, so the ranges are
collected on the standard-op twin (:mod:`calibration.twin`: the same
weights and tensor names, every ``DynamicChannelwiseConv`` replaced by its
standard decomposition) with ``create_calibrator`` (MinMax, Entropy or
Percentile) and saved as ORT's calibration cache (``save_tensors_data``).
``quantize_static`` then reads that cache for the requested form: the
custom graph itself with its ``dfm`` nodes kept float, or the twin with the
decomposition nodes kept float; each exclusion level is tried in turn
until the argmax agreement with FP32 on the calibration frames reaches
``min_agreement``. Tested by ``tests/calibration/test_int8.py``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from calibration.int8.frames import FeedReader
from calibration.int8.islands import WorkingGraph, exclusion_nodes
from calibration.int8.options import Int8Options

__all__ = ["Quantised", "agreement", "quantize_on_twin"]

_HISTOGRAM_CHUNK = 4


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """ORT's quantisation logs advice at WARNING on the root logger and its histogram
    calibrators print progress to stdout; keep stderr clean and stdout for ``--json``."""
    root = logging.getLogger()
    old = root.level
    root.setLevel(logging.ERROR)
    try:
        with open(os.devnull, "w") as sink, contextlib.redirect_stdout(sink):
            yield
    finally:
        root.setLevel(old)


def _op_types() -> list[str]:
    from onnxruntime.quantization.registry import QDQRegistry, QLinearOpsRegistry

    return sorted(set(QDQRegistry) | set(QLinearOpsRegistry))


def _method(opts: Int8Options) -> Any:
    from onnxruntime.quantization import CalibrationMethod

    return {"minmax": CalibrationMethod.MinMax, "entropy": CalibrationMethod.Entropy,
            "percentile": CalibrationMethod.Percentile}[opts.method]


def _calibrate(twin_path: Path, feeds: Sequence[dict[str, np.ndarray]], opts: Int8Options,
               workdir: Path, large: bool) -> Any:
    """Collect the ranges on the twin; returns ORT's ``TensorsData``."""
    from onnxruntime.quantization import create_calibrator

    extra: dict[str, Any] = {"symmetric": opts.symmetric_activations}
    if opts.method == "percentile":
        extra["percentile"] = opts.percentile
        extra["symmetric"] = opts.symmetric_activations or opts.activation_type == "int8"
    with _quiet():
        calibrator = create_calibrator(
            twin_path, _op_types(), augmented_model_path=str(workdir / "augmented.onnx"),
            calibrate_method=_method(opts), use_external_data_format=large,
            providers=["CPUExecutionProvider"], extra_options=extra)
        reader = FeedReader(feeds)
        chunk = len(feeds) if opts.method == "minmax" else _HISTOGRAM_CHUNK
        for start in range(0, len(feeds), chunk):
            reader.set_range(start, start + chunk)
            calibrator.collect_data(reader)
        return calibrator.compute_data()


def _quantize(model_path: Path, out_path: Path, cache: Path, opts: Int8Options,
              exclude: Sequence[str], signed: Sequence[str], large: bool,
              float_pools: Sequence[str] = ()) -> None:
    """``quantize_static`` of ``model_path`` with ``exclude`` kept float and the ``signed``
    tensors symmetric int8 (rule 4 of :mod:`calibration.rewrites`; uint8 activations only);
    the ``float_pools`` (among ``exclude``) then read their float input (rule 2)."""
    import onnx
    from onnxruntime.quantization import QuantFormat, QuantType, quantize_static

    from calibration.rewrites import pools_read_float
    from export.dynamic_channelwise import register_schema

    register_schema()
    act = QuantType.QUInt8 if opts.activation_type == "uint8" else QuantType.QInt8
    overrides = {name: [{"quant_type": QuantType.QInt8, "symmetric": True}] for name in signed}
    with _quiet():
        quantize_static(
            str(model_path), str(out_path), None, quant_format=QuantFormat.QDQ,
            op_types_to_quantize=_op_types(), per_channel=opts.per_channel,
            reduce_range=opts.reduce_range, activation_type=act, weight_type=QuantType.QInt8,
            nodes_to_exclude=list(exclude), use_external_data_format=large,
            calibrate_method=_method(opts), calibration_cache_path=str(cache),
            extra_options={"ActivationSymmetric": opts.symmetric_activations,
                           "WeightSymmetric": True,
                           # TensorRT has no int32 DequantizeLinear: biases stay float
                           "QuantizeBias": opts.target != "tensorrt",
                           "TensorQuantOverrides": overrides})
    if float_pools:
        quantised = onnx.load(str(out_path), load_external_data=False)  # data file stays
        if pools_read_float(quantised, float_pools):
            onnx.save(quantised, str(out_path))


def agreement(reference: Path, candidate: Path, feeds: Sequence[dict[str, np.ndarray]],
              threads: int | None) -> float:
    """Argmax agreement of two models over the feeds (fraction of pixels)."""
    from edge.runtime import OrtRunner

    a, b = OrtRunner(reference, threads=threads), OrtRunner(candidate, threads=threads)
    same = total = 0
    for feed in feeds:
        la = next(iter(a.infer(feed).values()))
        lb = next(iter(b.infer(feed).values()))
        same += int(np.count_nonzero(la.argmax(1) == lb.argmax(1)))
        total += la.shape[0] * la.shape[2] * la.shape[3]
    return same / max(total, 1)


@dataclasses.dataclass
class Quantised:
    """The INT8 candidate of :func:`quantize_on_twin` and how it was made.

    Attributes:
        path: the INT8 model in the work folder (without its final metadata).
        ranges: ORT's ``TensorsData`` of the twin's tensors.
        exclusion: the level kept (keywords / names).
        always: the nodes every level keeps float (dfm or decomposition nodes, CPU rules).
        excluded: the further nodes the kept level made float.
        signed: the tensors quantised as symmetric int8 (rule 4 of
            :mod:`calibration.rewrites`; empty for int8 activations and with
            ``reduce_range``).
        agreement: its argmax agreement with FP32 on the calibration frames.
        split: the convolutions split by output channels -> their chunk counts (rule 7
            of :mod:`calibration.rewrites`, after the level was chosen: exact).
        qlinear_dfm: the dfm nodes that read and write the quantised tensors (rule 8,
            likewise).
        qlinear_mixture: the MatMul nodes made ``QLinearMixture`` (rule 9, likewise).
    """

    path: Path
    ranges: Any
    exclusion: tuple[str, ...]
    always: list[str]
    excluded: list[str]
    agreement: float
    signed: list[str] = dataclasses.field(default_factory=list)
    split: dict[str, int] = dataclasses.field(default_factory=dict)
    qlinear_dfm: list[str] = dataclasses.field(default_factory=list)
    qlinear_mixture: list[str] = dataclasses.field(default_factory=list)

    @property
    def float_nodes(self) -> list[str]:
        return self.always + self.excluded


def quantize_on_twin(model: Path, graph: WorkingGraph, form: str,
                     feeds: Sequence[dict[str, np.ndarray]],
                     levels: Sequence[tuple[str, ...]], opts: Int8Options, workdir: Path,
                     large: bool) -> Quantised:
    """Calibrate the twin of ``graph`` and quantise ``form``, level by level (module docstring).

    Args:
        model: the input FP32 model (the reference of the agreement).
        graph: the (rewritten) input graph.
        form: ``custom`` (quantise ``graph`` itself) or ``standard`` (its twin).
        feeds: the calibration feeds.
        levels: the exclusion levels to try, in order.
        opts: the options; workdir: a scratch folder; large: external data (> 1.5 GB).
    """
    import onnx
    from onnxruntime.quantization.calibrate import save_tensors_data

    from calibration.rewrites import pools_after_float
    from calibration.twin import dfm_nodes, standard_twin

    work, source = graph.model, model
    if graph.rewritten:
        source = workdir / "fp32.onnx"
        onnx.save(work, str(source), save_as_external_data=large)
    twin = standard_twin(work)
    twin_path = workdir / "twin.onnx"
    onnx.save(twin.model, str(twin_path), save_as_external_data=large)
    ranges = _calibrate(twin_path, feeds, opts, workdir, large)
    cache = workdir / "ranges.json"
    save_tensors_data(ranges, cache)
    target = source if form == "custom" else twin_path
    always = ([n.name for n in dfm_nodes(work)] if form == "custom"
              else twin.decomposition_nodes) + graph.float_nodes
    target_model = work if form == "custom" else twin.model
    present = {t for n in target_model.graph.node for t in n.output}
    # int8 activations are signed already; reduce_range is for CPUs without VNNI, whose
    # u8 x s8 pair sums saturate int16 (ORT takes no 7-bit range for an activation)
    signed = ([t for t in graph.signed_operands if t in present]
              if opts.activation_type == "uint8" and not opts.reduce_range else [])
    chosen: tuple[str, ...] = ()
    excluded: list[str] = []
    agreed = float("nan")
    candidate = workdir / "int8.onnx"
    for level in levels:
        # on the (rewritten) input graph: its non-dfm node names are the twin's, and only
        # it has the dfm nodes the generators keyword starts from
        excluded = [n for n in exclusion_nodes(work, level) if n not in always]
        # rule 2: a MaxPool after a float convolution stays float too
        pools = pools_after_float(work, always + excluded) if opts.cpu_speedups else []
        excluded += [n for n in pools if n not in excluded]
        _quantize(target, candidate, cache, opts, always + excluded, signed, large, pools)
        agreed = agreement(model, candidate, feeds, opts.threads)
        chosen = level
        if agreed >= opts.min_agreement:
            break
    candidate, split, fused, mixed = _exact_rewrites(candidate, large, opts)
    return Quantised(candidate, ranges, chosen, always, excluded, agreed, signed, split, fused,
                     mixed)


def _exact_rewrites(path: Path, large: bool, opts: Int8Options
                    ) -> tuple[Path, dict[str, int], list[str], list[str]]:
    """Rules 7, 8 and 9 of :mod:`calibration.rewrites` (as ``opts`` asks) on the quantised
    model at ``path``: (the model to keep, the split convolutions -> chunk counts, the dfm
    nodes made QLinear, the MatMul nodes made QLinearMixture). All are exact, so they
    follow the level's choice. The model is loaded whole only where one applies; the
    result goes to a new file beside ``path``."""
    import onnx

    from calibration.rewrites import (
        fuse_qlinear_dfm,
        fuse_qlinear_mixture,
        qlinear_dfm_nodes,
        qlinear_mixture_nodes,
        split_wide_filters,
        wide_filters,
    )

    head = onnx.load(str(path), load_external_data=False)
    if not ((opts.split_filters and wide_filters(head))
            or (opts.qlinear_dfm and qlinear_dfm_nodes(head))
            or (opts.qlinear_mixture and qlinear_mixture_nodes(head))):
        return path, {}, [], []
    model = onnx.load(str(path))
    split = split_wide_filters(model) if opts.split_filters else {}
    fused = fuse_qlinear_dfm(model) if opts.qlinear_dfm else []
    mixed = fuse_qlinear_mixture(model) if opts.qlinear_mixture else []
    out = path.with_name(f"{path.stem}.rewritten.onnx")
    if large:
        onnx.save(model, str(out), save_as_external_data=True, location=f"{out.name}.data")
    else:
        onnx.save(model, str(out))
    return out, split, fused, mixed
