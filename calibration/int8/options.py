"""The options of :func:`calibration.int8.quantize_int8`, what it returns, and their choices.

Tested by ``tests/calibration/test_int8.py`` and ``tests/cli/test_calibrate.py``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from edge.errors import ConfigError

__all__ = [
    "ACTIVATION_TYPES",
    "TARGETS",
    "AUTO_LEVELS",
    "EXCLUDE_KEYWORDS",
    "FORMS",
    "METHODS",
    "Int8Options",
    "Int8Result",
]

METHODS = ("minmax", "entropy", "percentile")
FORMS = ("custom", "standard")
ACTIVATION_TYPES = ("uint8", "int8")
#: What the INT8 model is for: ORT's CPU provider, or TensorRT (ORT's TensorRT EP / trtexec).
TARGETS = ("cpu", "tensorrt")
EXCLUDE_KEYWORDS = ("first", "last", "generators")
#: The exclusion levels ``exclude=("auto",)`` tries, in order.
AUTO_LEVELS: tuple[tuple[str, ...], ...] = ((), ("first", "last"),
                                            ("first", "last", "generators"))


@dataclasses.dataclass(frozen=True)
class Int8Options:
    """Options of :func:`quantize_int8` (the resolved set is saved beside the model).

    Attributes:
        target: ``cpu`` (ONNX Runtime's CPU provider; today's defaults) or
            ``tensorrt``: TensorRT takes only symmetric int8 Q/DQ, so every
            zero point is 0 -- int8 symmetric activations, per-channel
            symmetric int8 weights, float biases (no int32 DQ), no CPU
            rewrites; the dfm nodes stay float between DQ and Q and carry
            ``plugin_version`` / ``plugin_namespace`` (TensorRT's plugin
            lookup), and the result must pass ``check-trt``.
        method: calibration method, ``minmax`` | ``entropy`` | ``percentile``.
        frames: calibration frames (spread evenly over the data set).
        eval_frames: evaluation frames at most (0 = all of the evaluation split).
        form: output form, ``custom`` (keeps the dfm nodes) or ``standard``;
            None = the input's (``custom`` for a ``tensorrt``-form input).
        per_channel: per-output-channel weight scales.
        activation_type: ``uint8`` (asymmetric; x86) or ``int8``; None = the
            target's (cpu: uint8, tensorrt: int8).
        symmetric_activations: symmetric activation ranges (zero point 0); None
            = the target's (cpu: False, tensorrt: True).
        reduce_range: 7-bit weights; None = on where this CPU's uint8 x int8
            products can saturate (x86 without VNNI,
            :func:`edge.profile.environment.int8_pairs_saturate`) for the cpu
            target, off elsewhere. Calibrate on the CPU the model will run on,
            or set it for that CPU.
        percentile: the percentile of the ``percentile`` method.
        exclude: node names and keywords (``first``, ``last``,
            ``generators``) kept float, or ``("auto",)``.
        min_agreement: argmax agreement with FP32 on the calibration frames
            that ``auto`` accepts.
        cpu_speedups: the ONNX Runtime CPU measures of :mod:`calibration.rewrites`
            (ConvTranspose k2 s2 as 1x1 Conv + pixel shuffle, float MaxPool after
            non-conv ops, float DFM kernel convs); None = the target's (cpu:
            True, tensorrt: False).
        signed_matmul: rule 4 of :mod:`calibration.rewrites`: each MatMul's
            right operand that is no weight quantised as symmetric int8 (ORT's
            VNNI uint8 x int8 kernel instead of uint8 x uint8); None =
            ``cpu_speedups``. Only with uint8 activations and without
            ``reduce_range``.
        split_filters: rule 7 of :mod:`calibration.rewrites`: after quantisation, a
            convolution whose int8 filter exceeds ``WIDE_FILTER_BYTES`` (16 MiB) split
            into output-channel chunks (exact); None = ``cpu_speedups``.
        qlinear_dfm: rule 8 of :mod:`calibration.rewrites`: after quantisation, each
            ``DequantizeLinear -> dfm -> QuantizeLinear`` one
            ``QLinearDynamicChannelwiseConv`` node (exact); None = ``cpu_speedups``.
        qlinear_mixture: rule 9 of :mod:`calibration.rewrites`: after quantisation,
            each quantised MatMul with an inner dimension of at most 64 (the DFM's
            kernel mixture) one ``QLinearMixture`` node (exact); None = ``cpu_speedups``.
        trt_version: the TensorRT version ``check-trt`` checks a tensorrt
            target against (None: the installed one, else 10.3).
        fp16: also export and measure an FP16 model (needs the checkpoint).
        threads: ONNX Runtime intra-op threads of every session (None = default).
        latency_iters: timed round-robin runs per model (0 = no timing).
    """

    target: str = "cpu"
    method: str = "minmax"
    frames: int = 32
    eval_frames: int = 0
    form: str | None = None
    per_channel: bool = True
    activation_type: str | None = None
    symmetric_activations: bool | None = None
    reduce_range: bool | None = None
    percentile: float = 99.999
    exclude: tuple[str, ...] = ("auto",)
    min_agreement: float = 0.98
    cpu_speedups: bool | None = None
    signed_matmul: bool | None = None
    split_filters: bool | None = None
    qlinear_dfm: bool | None = None
    qlinear_mixture: bool | None = None
    trt_version: str | None = None
    fp16: bool = True
    threads: int | None = None
    latency_iters: int = 10

    def __post_init__(self) -> None:
        if self.target not in TARGETS:
            raise ConfigError(f"--target {self.target!r}: choose cpu or tensorrt")
        trt = self.target == "tensorrt"
        for name, value in (("activation_type", "int8" if trt else "uint8"),
                            ("symmetric_activations", trt), ("cpu_speedups", not trt)):
            if getattr(self, name) is None:
                object.__setattr__(self, name, value)
        if self.reduce_range is None:
            from edge.profile.environment import int8_pairs_saturate

            object.__setattr__(self, "reduce_range", not trt and int8_pairs_saturate())
        for name in ("signed_matmul", "split_filters", "qlinear_dfm", "qlinear_mixture"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, self.cpu_speedups)
        if trt and (self.activation_type != "int8" or not self.symmetric_activations
                    or self.reduce_range or not self.per_channel or self.cpu_speedups):
            raise ConfigError("--target tensorrt needs int8 symmetric activations and "
                              "per-channel 8-bit weights (TensorRT takes zero points of 0 "
                              "only); drop --activation-type uint8 / --reduce-range / "
                              "--per-tensor, or use --target cpu")
        if self.method not in METHODS:
            raise ConfigError(f"--method {self.method!r}: choose one of {', '.join(METHODS)}")
        if self.form is not None and self.form not in FORMS:
            raise ConfigError(f"--form {self.form!r}: choose custom or standard (the INT8 "
                              f"model of a tensorrt-form input keeps its nodes: custom)")
        if self.activation_type not in ACTIVATION_TYPES:
            raise ConfigError(f"--activation-type {self.activation_type!r}: choose uint8 or "
                              f"int8")
        if self.frames < 1:
            raise ConfigError(f"--frames {self.frames} must be >= 1 calibration frame")
        if self.eval_frames < 0 or self.latency_iters < 0:
            raise ConfigError("--eval-frames and --latency-iters must be >= 0")
        if not 50.0 < self.percentile <= 100.0:
            raise ConfigError(f"--percentile {self.percentile}: use a value in (50, 100], "
                              f"e.g. 99.999")
        if not 0.0 <= self.min_agreement <= 1.0:
            raise ConfigError(f"min_agreement={self.min_agreement} must be in [0, 1]")
        if self.threads is not None and self.threads < 1:
            raise ConfigError(f"--threads {self.threads} must be >= 1")
        if "auto" in self.exclude and len(self.exclude) > 1:
            raise ConfigError("--exclude auto cannot be combined with other entries; list the "
                              "nodes / keywords yourself or use auto alone")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["exclude"] = list(self.exclude)
        return d


@dataclasses.dataclass
class Int8Result:
    """Where the INT8 model went and what was measured.

    Attributes:
        path: the INT8 model.
        form: its form (``custom`` or ``standard``).
        table: the TensorRT-EP calibration table files (json, flatbuffers, cache).
        options_path: the resolved options (``<stem>.options.json``).
        report_path, markdown_path: the comparison report, or None without
            evaluation frames.
        excluded: the nodes kept float (besides the dfm / decomposition nodes).
        exclusion: the keywords / names that chose them (the level auto kept).
        agreement: argmax agreement with FP32 on the calibration frames.
        report: the report dict (FP32 / FP16 / INT8 rows).
        tensorrt_check: the ``check-trt`` report of a tensorrt target (with
            ``zero_points``: the Q/DQ zero points, all int8 0), else None.
    """

    path: Path
    form: str
    table: dict[str, Path]
    options_path: Path
    report_path: Path | None
    markdown_path: Path | None
    excluded: list[str]
    exclusion: list[str]
    agreement: float
    report: dict[str, Any]
    tensorrt_check: dict[str, Any] | None = None

    def summary(self) -> dict[str, Any]:
        """The machine-readable summary (``edge-calibrate int8 --json``): paths, the
        exclusion level, the agreement and, with a report, its rows."""
        return {"int8": str(self.path), "form": self.form,
                "calibration_table": {k: str(v) for k, v in self.table.items()},
                "options": str(self.options_path),
                "report": str(self.report_path) if self.report_path else None,
                "exclusion": self.exclusion, "agreement": self.agreement,
                "tensorrt_check": self.tensorrt_check,
                **({"rows": self.report["rows"]} if self.report else {})}

    def lines(self) -> list[str]:
        """Human-readable summary lines (what ``edge-calibrate int8`` prints)."""
        out = [f"wrote {self.path} ({self.form} form), {self.table['cache'].name} "
               f"(+ .json, .flatbuffers) and {self.options_path.name}",
               f"  float islands: {', '.join(self.exclusion) or 'none'}; argmax agreement "
               f"with FP32 on the calibration frames {100 * self.agreement:.2f} %"]
        if self.tensorrt_check is not None:
            c = self.tensorrt_check
            out.append(f"  check-trt: ok against TensorRT {c['tensorrt_version']} "
                       f"({c['nodes']} nodes, {c['zero_points']} zero points all int8 0; "
                       f"plugins: {', '.join(c['plugins']) or 'none'})")
        if self.markdown_path is None:
            return [*out, "  no evaluation frames left (all of --data calibrated): pass "
                          "--eval-data for the accuracy report"]
        out.append(f"  report: {self.report_path} and {self.markdown_path.name}")
        for row in self.report["rows"]:
            lat = row["latency_ms"]
            timing = (f", {lat['median']:.1f} ms ({row['speedup']:.2f}x)" if lat else "")
            miou = "-" if row["miou"] is None else f"{row['miou']:.2f}"
            out.append(f"  {row['precision']:>4}: mIoU {miou} %{timing}")
        if self.report.get("fp16_skipped"):
            out.append(f"  fp16 skipped: {self.report['fp16_skipped']}")
        return out
