"""What ``edge-profile`` measures (:class:`ProfileOptions`) and the checks made before any work.

:func:`validate` checks the option values, :func:`resolve_configs` every
setup's config at the profiled size, :func:`check_device` that the CUDA
libraries the chosen backends need are there; all raise
:class:`~edge.errors.ConfigError` with a one-line message naming the option.
Tested by ``tests/profile/test_profiler.py`` and ``tests/cli/test_profile.py``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from edge.errors import ConfigError
from edge.model_config import ModelConfig, load_model_config, setup_overrides

__all__ = [
    "BACKENDS",
    "BASELINE",
    "DEVICES",
    "FORMS",
    "PAPER_SETUPS",
    "ProfileOptions",
    "check_device",
    "resolve_configs",
    "validate",
]

#: Backend names; :data:`edge.profile.backends.RUNNERS` builds a runner for each.
BACKENDS: tuple[str, ...] = ("torch", "ort")
DEVICES: tuple[str, ...] = ("cpu", "cuda")
#: The setups of the paper's Tab. I, the default selection.
PAPER_SETUPS: tuple[str, ...] = ("A", "B", "C", "D", "E", "F", "G")
#: ONNX graph forms the ONNX Runtime backend can time.
FORMS: tuple[str, ...] = ("custom", "standard")
#: The setup ratios and eta are taken against.
BASELINE = "A"


@dataclasses.dataclass(frozen=True)
class ProfileOptions:
    """What to measure and how.

    Attributes:
        setups: setup names (``A``..``G``, ``fusenet``, ``dfm-fusenet``) or YAML configs.
        backends: ``torch`` and/or ``ort``.
        device: ``cpu`` or ``cuda`` (torch CUDA, ONNX Runtime's CUDA provider).
        height, width: input size in pixels (multiples of 32).
        threads: torch intra-op threads and ONNX Runtime intra-op threads
            (None: each library's default).
        warmup: untimed forwards per setup and backend before timing.
        iters: timed round-robin rounds per repeat.
        repeat: whole timing passes; their medians give the run-to-run spread.
        part_iters: hooked torch forwards per setup for the per-part times (0: none).
        overrides: config overrides for every setup (``{"depth": 18}``;
            FuseNet setups ignore ``depth``).
        form: ONNX graph form, ``custom`` (native dfm op; on CUDA the CUDA build of
            the library, ``edge-kernels build-op --cuda``) or ``standard``; None
            picks ``custom`` on CPU and ``standard`` on CUDA (the CUDA kernel has
            not run on a GPU in this project's CI).
        seed: seed of the weights and the input.
        spread_threshold: spread (a fraction) above which the report warns.
        keep_onnx: keep the exports in ``onnx_dir`` and reuse them on later
            runs whose config, form, seed and model code are the same.
        onnx_dir: where kept exports go (required with ``keep_onnx``).
        fp16: torch on CUDA runs in float16 (``--fp16``; CUDA only); for ONNX
            Runtime it is TensorRT's ``trt_fp16_enable``.
        channels_last: torch weights and inputs in channels-last memory format.
        providers: ONNX Runtime providers (None: CUDA on ``cuda``, CPU on ``cpu``).
        provider_options: ``resolve_providers`` keyword arguments besides
            ``fp16`` (``engine_cache``, ``timing_cache``, ``int8_table``, ``device_id``).
    """

    setups: tuple[str, ...] = PAPER_SETUPS
    backends: tuple[str, ...] = ("torch",)
    device: str = "cpu"
    height: int = 320
    width: int = 480
    threads: int | None = None
    warmup: int = 10
    iters: int = 50
    repeat: int = 1
    part_iters: int = 5
    overrides: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    form: str | None = None
    seed: int = 0
    spread_threshold: float = 0.05
    keep_onnx: bool = False
    onnx_dir: Path | None = None
    fp16: bool = False
    channels_last: bool = False
    providers: tuple[str, ...] | None = None
    provider_options: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def resolved_form(self) -> str:
        return self.form or ("custom" if self.device == "cpu" else "standard")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["setups"], d["backends"] = list(self.setups), list(self.backends)
        d["overrides"] = dict(self.overrides)
        d["form"] = self.resolved_form
        d["onnx_dir"] = str(self.onnx_dir) if self.onnx_dir else None
        d["providers"] = list(self.providers) if self.providers else None
        d["provider_options"] = {k: str(v) for k, v in self.provider_options.items()}
        return d


def validate(options: ProfileOptions) -> None:
    """Raise ConfigError for the first bad option value (before any work)."""
    if not options.setups:
        raise ConfigError("--setups is empty; name at least one setup, e.g. --setups A,E")
    bad = [b for b in options.backends if b not in BACKENDS]
    if bad or not options.backends:
        raise ConfigError(f"--backend {','.join(options.backends) or '(none)'}: use torch, "
                          f"ort or both")
    if options.device not in DEVICES:
        raise ConfigError(f"--device {options.device!r}: use cpu or cuda")
    if options.form is not None and options.form not in FORMS:
        raise ConfigError(f"--form {options.form!r}: use custom or standard")
    if options.fp16 and "torch" in options.backends and options.device != "cuda":
        raise ConfigError("--fp16 with the torch backend needs --device cuda (float16 "
                          "eager on the CPU is not the paper's setting); drop --fp16")
    if options.iters < 1:
        raise ConfigError(f"--iters {options.iters}: need at least 1 timed round")
    for name, value in (("--warmup", options.warmup), ("--part-iters", options.part_iters)):
        if value < 0:
            raise ConfigError(f"{name} {value}: must be >= 0")
    if options.repeat < 1:
        raise ConfigError(f"--repeat {options.repeat}: must be >= 1")
    if options.threads is not None and options.threads < 1:
        raise ConfigError(f"--threads {options.threads}: must be >= 1")
    if not 0 < options.spread_threshold < 1:
        raise ConfigError(f"--spread-threshold {options.spread_threshold}: use a fraction "
                          f"in (0, 1), e.g. 0.05")
    if options.keep_onnx and options.onnx_dir is None:
        raise ConfigError("keep_onnx needs onnx_dir (the CLI uses OUT/onnx)")


def resolve_configs(options: ProfileOptions) -> list[ModelConfig]:
    """Every setup's config at ``height`` x ``width`` with the overrides; each setup once."""
    configs, seen = [], set()
    for name in options.setups:
        cfg = load_model_config(name, setup_overrides(name, options.overrides,
                                                      input_height=options.height,
                                                      input_width=options.width))
        if cfg.setup in seen:
            raise ConfigError(f"--setups names {cfg.setup!r} twice; name each setup once")
        seen.add(cfg.setup)
        configs.append(cfg)
    return configs


def check_device(options: ProfileOptions) -> None:
    """With ``--device cuda``, ConfigError naming every library that lacks CUDA."""
    if options.device != "cuda":
        return
    import torch

    missing, fixes = [], []
    if "torch" in options.backends and not torch.cuda.is_available():
        missing.append(f"torch {torch.__version__} has no usable CUDA device "
                       f"(torch.cuda.is_available() is False)")
        fixes.append("a CUDA build of torch")
    if "ort" in options.backends:
        from edge.runtime import available_providers

        have = available_providers()
        if "CUDAExecutionProvider" not in have:
            import onnxruntime

            missing.append(f"onnxruntime {onnxruntime.__version__} has no "
                           f"CUDAExecutionProvider (available: {', '.join(have)})")
            fixes.append("onnxruntime-gpu in place of onnxruntime")
    if missing:
        raise ConfigError("--device cuda: " + " and ".join(missing) + "; on a GPU machine "
                          "install " + " and ".join(fixes) + ", or use --device cpu")
