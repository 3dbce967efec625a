"""Model metadata (BRIEF §9): the keys a runtime needs to feed and read a model.

The same keys live in ONNX ``metadata_props`` (string values: scalars as
text, lists as JSON) and in checkpoints (native values). This module imports
neither torch nor onnx, so the runtime on a board can use it.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from typing import Any

from edge.errors import InputError

__all__ = [
    "INPUT_NAMES",
    "LOGITS",
    "METADATA_KEYS",
    "OUTPUT_NAMES",
    "RGB",
    "SECOND",
    "OUTLINES",
    "ModelMetadata",
    "decision_outline",
    "decision_point",
    "logits_of",
    "model_feed",
    "parse_decision",
    "parse_outline",
]

#: The network's tensor names (BRIEF §9): inputs ``rgb`` (N, 3, H, W) and ``second``
#: (N, c, H, W), output ``logits`` (N, n_class, H, W). The exporter names the graph's
#: tensors with these, and every consumer reads them from here.
RGB, SECOND, LOGITS = "rgb", "second", "logits"
INPUT_NAMES: tuple[str, ...] = (RGB, SECOND)
OUTPUT_NAMES: tuple[str, ...] = (LOGITS,)

#: The required keys, in BRIEF §9's order.
METADATA_KEYS: tuple[str, ...] = (
    "setup", "depth", "second_modality", "second_channels", "input_height", "input_width",
    "class_names", "rgb_mean", "rgb_std", "second_mean", "second_std", "form",
    "dfm_op_version",
)

# string-valued keys stored verbatim (a setup named "1" must stay a string)
_TEXT_KEYS = frozenset({"setup", "second_modality", "form"})


@dataclasses.dataclass(frozen=True)
class ModelMetadata:
    """What a consumer of a model file needs to know about it.

    Attributes:
        setup: setup name (``A``..``G``, ``fusenet``, ``dfm-fusenet``, or a label).
        depth: encoder depth (ResNet depth; 16 for FuseNet's VGG16).
        second_modality: name of the second input (BRIEF §9).
        second_channels: channels of the second input.
        input_height, input_width: the input size the model was built or
            exported for (pixels); a dynamic-size ONNX export accepts others
            that are multiples of 32.
        class_names: one per output channel of ``logits``.
        rgb_mean, rgb_std: normalisation of RGB values in [0, 1].
        second_mean, second_std: per-channel normalisation of the second input.
        form: ``torch`` (checkpoint) or the ONNX form ``custom`` /
            ``standard`` / ``tensorrt``.
        dfm_op_version: version of the dynamic channel-wise op contract.
        extra: optional keys (``precision``, ``config`` ...) kept verbatim;
            ``anomaly_prob`` is the model's operating point (:attr:`operating_point`).
    """

    setup: str
    depth: int
    second_modality: str
    second_channels: int
    input_height: int
    input_width: int
    class_names: tuple[str, ...]
    rgb_mean: tuple[float, ...]
    rgb_std: tuple[float, ...]
    second_mean: tuple[float, ...]
    second_std: tuple[float, ...]
    form: str
    dfm_op_version: int
    extra: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def num_classes(self) -> int:
        return len(self.class_names)

    @property
    def anomaly_index(self) -> int | None:
        """The output channel of the road anomaly class (by name, else GMRP's id 2:
        :func:`edge.metrics.segmentation.benchmark_class_indices`), or None."""
        from edge.metrics.segmentation import benchmark_class_indices

        return benchmark_class_indices(self.class_names).get("anomaly")

    @property
    def operating_point(self) -> tuple[int, float] | None:
        """``(anomaly class index, probability threshold)`` of the optional key
        ``anomaly_prob`` (:attr:`edge.model_config.ModelConfig.anomaly_prob`), for
        :func:`edge.postprocess.class_map`; None (argmax) without the key.

        Raises:
            InputError: the key is not a probability in (0, 1), or the model has no
                anomaly class.
        """
        return self._threshold("anomaly_prob")

    @property
    def outline_point(self) -> tuple[int, float] | None:
        """``(anomaly class index, threshold)`` of the optional key ``outline_prob``
        (:attr:`edge.model_config.ModelConfig.outline_prob`: the operating point with
        the colour outline), None without it. Raises as :attr:`operating_point`."""
        return self._threshold("outline_prob")

    def _threshold(self, key: str) -> tuple[int, float] | None:
        value = self.extra.get(key)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < 1:
            raise InputError(f"the model's metadata {key}={value!r} is not a "
                             f"probability in (0, 1); re-export the model with edge-export")
        if self.anomaly_index is None:
            raise InputError(f"the model's metadata has {key} but no anomaly class "
                             f"({', '.join(self.class_names)}); re-export it with edge-export")
        return self.anomaly_index, float(value)

    # ------------------------------------------------------------------ native dicts
    def to_dict(self) -> dict[str, Any]:
        """Native-typed dict of the required keys plus ``extra`` (checkpoint form)."""
        out: dict[str, Any] = {}
        for key in METADATA_KEYS:
            value = getattr(self, key)
            out[key] = list(value) if isinstance(value, tuple) else value
        out.update(self.extra)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "metadata") -> ModelMetadata:
        """Build from a native dict; InputError naming missing or malformed keys."""
        missing = [k for k in METADATA_KEYS if k not in data]
        if missing:
            raise InputError(f"{source} lacks the metadata key(s) {', '.join(missing)}; "
                             f"re-export the model with edge-export")
        try:
            return cls(
                setup=str(data["setup"]), depth=int(data["depth"]),
                second_modality=str(data["second_modality"]),
                second_channels=int(data["second_channels"]),
                input_height=int(data["input_height"]), input_width=int(data["input_width"]),
                class_names=tuple(str(v) for v in data["class_names"]),
                rgb_mean=tuple(float(v) for v in data["rgb_mean"]),
                rgb_std=tuple(float(v) for v in data["rgb_std"]),
                second_mean=tuple(float(v) for v in data["second_mean"]),
                second_std=tuple(float(v) for v in data["second_std"]),
                form=str(data["form"]), dfm_op_version=int(data["dfm_op_version"]),
                extra={k: v for k, v in data.items() if k not in METADATA_KEYS},
            )
        except (TypeError, ValueError) as exc:
            raise InputError(f"{source} has a malformed metadata value ({exc}); re-export "
                             f"the model with edge-export") from None

    # ------------------------------------------------------------------ ONNX strings
    def to_props(self) -> dict[str, str]:
        """String-valued dict for ONNX ``metadata_props``."""
        return {k: v if isinstance(v, str) else json.dumps(v) for k, v in self.to_dict().items()}

    @classmethod
    def from_props(cls, props: Mapping[str, str], *, source: str = "model") -> ModelMetadata:
        """Parse ONNX ``metadata_props`` written by :meth:`to_props`."""
        data: dict[str, Any] = {}
        for key, text in props.items():
            if key in _TEXT_KEYS:
                data[key] = text
                continue
            try:
                data[key] = json.loads(text)
            except (TypeError, ValueError):
                data[key] = text
        return cls.from_dict(data, source=source)

    @classmethod
    def from_config(cls, cfg: Any, *, form: str, op_version: int,
                    extra: Mapping[str, Any] | None = None) -> ModelMetadata:
        """Metadata of a :class:`edge.model_config.ModelConfig` (torch-free import).

        ``op_version`` is ``kernels.DFM_OP_VERSION`` (passed in, so this module
        does not import the torch op).
        """
        from edge.model_config import resolved_second_norm

        mean, std = resolved_second_norm(cfg)
        extra = dict(extra or {})
        for key in ("anomaly_prob", "outline_prob"):
            if getattr(cfg, key, None) is not None:
                extra[key] = float(getattr(cfg, key))
        return cls(
            setup=cfg.setup, depth=cfg.depth, second_modality=cfg.second_modality,
            second_channels=cfg.second_channels, input_height=cfg.input_height,
            input_width=cfg.input_width, class_names=tuple(cfg.class_names),
            rgb_mean=tuple(cfg.rgb_mean), rgb_std=tuple(cfg.rgb_std),
            second_mean=mean, second_std=std, form=form, dfm_op_version=op_version,
            extra=extra,
        )


def parse_decision(decision: Any) -> str | float:
    """``model``, ``argmax`` or an anomaly probability threshold in (0, 1) (from a number
    or its text); ConfigError naming the choices otherwise."""
    from edge.errors import ConfigError

    text = str(decision).strip().lower()
    if text in ("model", "argmax"):
        return text
    try:
        t = float(text)
    except ValueError:
        t = float("nan")
    if not 0 < t < 1:
        raise ConfigError(f"decision: {decision!r} is not 'model', 'argmax' or an anomaly "
                          f"probability in (0, 1), e.g. 0.8")
    return t


def decision_point(meta: ModelMetadata, decision: Any = "model") -> tuple[int, float] | None:
    """The operating point a consumer applies (``edge-eval`` and ``edge-run --set
    decision=``): ``model`` (the model's own, argmax without one), ``argmax``, or an
    anomaly probability threshold in (0, 1) (:func:`parse_decision`).

    Returns:
        ``(anomaly class index, threshold)`` for :func:`edge.postprocess.class_map`, or None.

    Raises:
        ConfigError: ``decision`` is none of those, or a threshold for a model with no
            ``anomaly`` class.
    """
    from edge.errors import ConfigError

    choice = parse_decision(decision)
    if choice == "model":
        return meta.operating_point
    if choice == "argmax":
        return None
    if meta.anomaly_index is None:
        raise ConfigError(f"decision: {decision!r} needs an anomaly class; the model has "
                          f"{', '.join(meta.class_names)}")
    return meta.anomaly_index, float(choice)


#: How a model's anomaly outlines are drawn (``--set outline=``): ``model`` (by colour
#: where the model has ``outline_prob``), ``colour`` (always), ``none`` (never).
OUTLINES = ("model", "colour", "none")


def parse_outline(outline: Any) -> str:
    """One of :data:`OUTLINES` (from its text); ConfigError naming them otherwise."""
    from edge.errors import ConfigError

    text = str(outline).strip().lower()
    if text not in OUTLINES:
        raise ConfigError(f"outline: {outline!r} is not one of {', '.join(OUTLINES)}")
    return text


def decision_outline(meta: ModelMetadata, decision: Any = "model", outline: Any = "model"
                     ) -> tuple[tuple[int, float] | None, bool]:
    """The operating point a consumer applies and whether it cuts the anomalies' outlines
    by colour (:func:`edge.postprocess.colour_outline`).

    ``outline``: ``model`` cuts where the model has ``outline_prob``, ``colour``
    always, ``none`` never. With the cut and ``decision=model`` the point is the
    model's ``outline_prob`` (its ``anomaly_prob`` without one); otherwise it is
    :func:`decision_point`'s.

    Raises:
        ConfigError: an unknown ``decision`` or ``outline``, or a cut for a model with
            no anomaly class.
    """
    from edge.errors import ConfigError

    choice = parse_outline(outline)
    cut = meta.outline_point is not None if choice == "model" else choice == "colour"
    if cut and meta.anomaly_index is None:
        raise ConfigError(f"outline=colour cuts anomalies; the model has "
                          f"{', '.join(meta.class_names)}")
    if cut and parse_decision(decision) == "model" and meta.outline_point is not None:
        return meta.outline_point, True
    return decision_point(meta, decision), cut


def model_feed(rgb: Any, second: Any) -> dict[str, Any]:
    """The feed of a model: ``{"rgb": rgb, "second": second}`` (arrays or tensors)."""
    return {RGB: rgb, SECOND: second}


def logits_of(outputs: Mapping[str, Any], where: str = "the model") -> Any:
    """The ``logits`` of a runner's outputs.

    Raises:
        InputError: the outputs have no ``logits`` (a graph not written by edge-export).
    """
    try:
        return outputs[LOGITS]
    except KeyError:
        raise InputError(f"{where} has outputs {sorted(outputs)}, not {LOGITS!r} (BRIEF §9); "
                         f"re-export it with edge-export") from None
