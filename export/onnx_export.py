"""``export_onnx``: a model or setup -> a verified ONNX file with its report.

One call does the whole job, in order: resolve the model (setup, config or
checkpoint), export with torch's dynamo exporter and the form's translation
of the dynamic channel-wise op, write the BRIEF §9 metadata into
``metadata_props``, run ``onnx.checker`` (full check, shape inference),
``check-trt`` for the tensorrt form, verify parity against torch with ONNX
Runtime, time both, and write ``MODEL.json`` beside the model. Everything is
written into a temporary folder and moved into place only when every check
passed; a failed export leaves no model file behind. The model's config is
resolved once (with the export's input size) and everything else reads it;
a model passed in is never modified. Tested by ``tests/export/test_onnx_export.py``.
"""

from __future__ import annotations

import collections
import contextlib
import copy
import dataclasses
import json
import logging
import os
import platform
import shutil
import tempfile
import time
import warnings
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch
from torch import nn

from edge.errors import ConfigError, ExportError
from edge.io import write_json_atomic
from edge.metadata import INPUT_NAMES, LOGITS, OUTPUT_NAMES, RGB, SECOND
from edge.model_config import ModelConfig
from edge.models import build_model, load_checkpoint, model_metadata
from edge.overrides import apply_overrides, config_to_dict
from edge.timing import median_ms
from export.dynamic_channelwise import DOMAIN, register_schema, translation
from export.external_data import save_model
from export.forms import FormSpec, validate_options
from export.tensorrt_check import TrtCheckReport, check_tensorrt
from export.verify import (
    FP16_AGREEMENT,
    FP16_MAX,
    FP32_AGREEMENT,
    FP32_REL_TOL,
    Parity,
    VerifyReport,
    compare_logits,
    max_activation,
    verification_inputs,
    weight_rounding,
)

__all__ = ["ExportResult", "export_onnx", "format_export_summary", "report_path_for"]

@dataclasses.dataclass
class ExportResult:
    """Where the export went and what it measured."""

    path: Path
    report_path: Path
    report: dict[str, Any]


def format_export_summary(result: ExportResult) -> str:
    """What ``edge-export`` prints: the files, their size, the parity and the latency."""
    r = result.report
    lines = [f"wrote {result.path} ({r['file_bytes'] / 1e6:.1f} MB, {r['nodes']} nodes, "
             f"{len(r['custom_nodes'])} custom) and {result.report_path}"]
    ver = r["verification"]
    if ver.get("skipped"):
        lines.append("verification skipped (--no-verify)")
    else:
        lines += [f"  parity {p['inputs']}: rel. error {p['relative_error']:.2e}, "
                  f"argmax agreement {p['agreement']:.4%} "
                  f"(over {p['counted_fraction']:.0%} of pixels)" for p in ver["parity"]]
    lat = r["latency_ms"]
    if lat:
        lines.append(f"  latency: torch {lat['torch_ms']:.1f} ms, onnxruntime "
                     f"{lat['ort_ms']:.1f} ms")
    return "\n".join(lines) + "\n"


def report_path_for(model_path: str | os.PathLike[str]) -> Path:
    """``model.onnx`` -> ``model.json`` (the export report beside the model)."""
    return Path(model_path).with_suffix(".json")


class _Fp16Net(nn.Module):
    """Casts the float32 inputs to half, runs the half network, returns float32 logits."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, rgb: torch.Tensor, second: torch.Tensor) -> torch.Tensor:
        return self.net(rgb.half(), second.half()).float()


def _resolve_model(model_or_setup: nn.Module | str | os.PathLike[str] | None,
                   checkpoint: str | os.PathLike[str] | None,
                   overrides: Mapping[str, Any] | None, size: Mapping[str, int],
                   seed: int) -> tuple[nn.Module, ModelConfig]:
    """The network and its config at the export size (``size``: ``input_height`` /
    ``input_width`` when given), each resolved once."""
    if isinstance(model_or_setup, nn.Module):
        if not hasattr(model_or_setup, "config"):
            raise ConfigError("the model has no .config; build it with "
                              "edge.models.build_model")
        return model_or_setup, apply_overrides(model_or_setup.config, size,
                                               source="--height/--width")
    extra = {**dict(overrides or {}), **size}
    if checkpoint is not None:
        model, _ = load_checkpoint(checkpoint, overrides=extra)
        cfg: ModelConfig = model.config
        named = str(model_or_setup) if model_or_setup is not None else None
        if named and not Path(named).suffix and named.lower() != cfg.setup.lower():
            raise ConfigError(f"setup {named!r} does not match the checkpoint's setup "
                              f"{cfg.setup!r}; omit the setup or pass the right one")
        return model, cfg
    if model_or_setup is None:
        raise ConfigError("name a setup (A-G, fusenet, dfm-fusenet), a config file or "
                          "pass --checkpoint")
    torch.manual_seed(seed)
    model = build_model(model_or_setup, **extra)
    return model, model.config


def _dynamic_shapes(dynamic: str) -> dict[str, dict[int, Any]] | None:
    if dynamic == "none":
        return None
    dims: dict[int, Any] = {}
    if dynamic in ("batch", "all"):
        dims[0] = torch.export.Dim("batch", min=1, max=64)
    if dynamic in ("hw", "all"):
        # H and W stay multiples of 32 (five stride-2 stages).
        dims[2] = 32 * torch.export.Dim("h32", min=1, max=128)
        dims[3] = 32 * torch.export.Dim("w32", min=1, max=128)
    return {RGB: dims, SECOND: dict(dims)}


@contextlib.contextmanager
def _quiet_exporter():
    """Silence torch.onnx's progress prints and its torchvision warnings."""
    loggers = [logging.getLogger(n) for n in ("torch.onnx", "torch.export", "onnxscript")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.ERROR)
    with warnings.catch_warnings(), contextlib.redirect_stdout(open(os.devnull, "w")) as sink:
        warnings.simplefilter("ignore")
        try:
            yield
        finally:
            sink.close()
            for lg, level in zip(loggers, levels):
                lg.setLevel(level)


def _torch_export(net: nn.Module, example: tuple[torch.Tensor, torch.Tensor], *, form: str,
                  opset: int, dynamic: str) -> onnx.ModelProto:
    try:
        with _quiet_exporter():
            program = torch.onnx.export(
                net, example, dynamo=True, opset_version=opset,
                input_names=list(INPUT_NAMES), output_names=list(OUTPUT_NAMES),
                dynamic_shapes=_dynamic_shapes(dynamic),
                custom_translation_table=translation(form),
                optimize=True, verify=False, report=False, verbose=False)
    except Exception as exc:  # noqa: BLE001 - exporter failures are export failures
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ExportError(f"torch.onnx.export failed: {first}") from exc
    return program.model_proto


def _export_proto(model: nn.Module, cfg: ModelConfig, *, form: str, opset: int, dynamic: str,
                  batch: int, fp16: bool, seed: int) -> tuple[onnx.ModelProto, float]:
    """The exported graph with its BRIEF §9 metadata, and the export's wall time (s)."""
    net: nn.Module = _Fp16Net(copy.deepcopy(model).half()).eval() if fp16 else model
    h, w = cfg.input_height, cfg.input_width
    gen = torch.Generator().manual_seed(seed)
    example = (torch.randn(batch, 3, h, w, generator=gen),
               torch.randn(batch, cfg.second_channels, h, w, generator=gen))
    t0 = time.perf_counter()
    proto = _torch_export(net, example, form=form, opset=opset, dynamic=dynamic)
    export_s = time.perf_counter() - t0
    meta = model_metadata(cfg, form, precision="fp16" if fp16 else "fp32",
                          dynamic=dynamic, config=json.dumps(config_to_dict(cfg)))
    onnx.helper.set_model_props(proto, meta.to_props())
    proto.producer_name = "dfm-edge"
    proto.doc_string = f"{cfg.setup}: {cfg.description} ({form} form)"
    return proto, export_s


def _check(proto: onnx.ModelProto, saved: Path, spec: FormSpec) -> TrtCheckReport | None:
    """``onnx.checker`` (full) and, for the tensorrt form, check-trt; its report or None."""
    try:
        onnx.checker.check_model(str(saved), full_check=True)
    except Exception as exc:  # noqa: BLE001 - checker raises several types
        raise ExportError(f"onnx.checker rejected the export: "
                          f"{str(exc).splitlines()[0]}") from None
    trt = check_tensorrt(proto) if spec.tensorrt_checked else None
    if trt is not None and not trt.ok:
        first = trt.offending[0]
        raise ExportError(f"tensorrt form fails check-trt: {len(trt.offending)} offending "
                          f"node(s), first {first.node} ({first.op_type}): {first.reason}")
    return trt


@contextlib.contextmanager
def _staging(out_path: Path) -> Iterator[Path]:
    """A temporary model path beside ``out_path``; moved into place (with its external
    data) when the block completes, removed in every case."""
    tmpdir = Path(tempfile.mkdtemp(prefix=f".{out_path.stem}.", dir=out_path.parent
                                   if out_path.parent.exists() else None))
    try:
        tmp_model = tmpdir / out_path.name
        yield tmp_model
        out_path.parent.mkdir(parents=True, exist_ok=True)
        data = tmpdir / (out_path.name + ".data")
        if data.exists():
            os.replace(data, out_path.parent / data.name)
        os.replace(tmp_model, out_path)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)


def _ort_logits(session, feed: Mapping[str, np.ndarray]) -> np.ndarray:
    return session.run([LOGITS], dict(feed))[0]


def _torch_logits(model: nn.Module, feed: Mapping[str, np.ndarray]) -> np.ndarray:
    with torch.no_grad():
        return model(torch.from_numpy(feed[RGB]), torch.from_numpy(feed[SECOND])).numpy()


def _check_output_path(out_path: Path) -> None:
    """Before the export: ``-o`` (and its ``.json`` report) can be written as files.

    Raises:
        ConfigError: ``-o`` or its report is a folder, or lies under a file.
    """
    for p in (out_path, out_path.with_suffix(".json")):
        if p.is_dir():
            raise ConfigError(f"-o {out_path}: {p} is a folder; pass a file path such as "
                              f"{out_path / 'model.onnx'}, or another name")
    parent = out_path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ConfigError(f"-o {out_path}: {parent} is a file, so the folder cannot be made")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"-o {out_path}: {parent} is not writable; choose another path")


def export_onnx(model_or_setup: nn.Module | str | os.PathLike[str] | None,
                path: str | os.PathLike[str], *, form: str = "custom",
                height: int | None = None, width: int | None = None, batch: int = 1,
                dynamic: str = "none", fp16: bool = False, opset: int = 18,
                checkpoint: str | os.PathLike[str] | None = None,
                overrides: Mapping[str, Any] | None = None, verify: bool = True,
                latency_iters: int = 3, threads: int | None = None, seed: int = 0,
                dynamic_check_sizes: Sequence[tuple[int, int]] = ()) -> ExportResult:
    """Export a model to ONNX, check it, verify it against torch, write its report.

    Args:
        model_or_setup: a network from ``build_model`` (not modified), a setup
            name or config path (random weights, seeded), or None with ``checkpoint``.
        path: output ``.onnx`` path; the report goes to ``path`` with ``.json``.
        form: ``custom``, ``standard`` or ``tensorrt`` (see ``export.forms``).
        height, width: input size (default: the config's); multiples of 32.
        batch: batch size of the export (and of the verification feeds).
        dynamic: ``none``, ``batch``, ``hw`` or ``all`` symbolic input dims.
        fp16: export a half-precision network (inputs and logits stay float32).
        opset: default-domain opset.
        checkpoint: a checkpoint to export (its config defines the model).
        overrides: config overrides (``{"depth": 18}``).
        verify: run the parity checks (skipping them is recorded in the report).
        latency_iters: timed runs of torch and ONNX Runtime for the report (0: skip).
        threads: torch and ONNX Runtime threads for verification and timing.
        seed: seed of the random weights and random verification inputs.
        dynamic_check_sizes: extra (H, W) sizes a ``hw``/``all`` export is run at.

    Returns:
        :class:`ExportResult` with the model path, report path and report dict.

    Raises:
        ConfigError: bad options or config.
        ExportError: export, checker, check-trt or parity failure (nothing written).
    """
    from edge.runtime import create_session

    spec = validate_options(form=form, dynamic=dynamic, batch=batch, opset=opset)
    out_path = Path(path)
    if out_path.suffix != ".onnx":
        raise ConfigError(f"output {out_path} must end in .onnx")
    _check_output_path(out_path)
    size = {k: v for k, v in (("input_height", height), ("input_width", width)) if v}
    model, cfg = _resolve_model(model_or_setup, checkpoint, overrides, size, seed)
    model.eval()
    if threads:
        torch.set_num_threads(threads)
    register_schema()
    proto, export_s = _export_proto(model, cfg, form=form, opset=opset, dynamic=dynamic,
                                    batch=batch, fp16=fp16, seed=seed)
    with _staging(out_path) as tmp_model:
        save_model(proto, tmp_model)   # big weights: aligned external data (memory-mapped)
        trt = _check(proto, tmp_model, spec)
        session = create_session(tmp_model, providers=["CPUExecutionProvider"], threads=threads,
                                 build=True)    # a development machine: build on first use
        feeds = _feeds(cfg, batch=batch, seed=seed)
        verify_report = None
        if verify:
            sizes = list(dynamic_check_sizes) if dynamic in ("hw", "all") else []
            verify_report = _verify(model, cfg, session, feeds, batch=batch, seed=seed,
                                    fp16=fp16, other_sizes=sizes)
            if not verify_report.passed:
                raise ExportError(f"parity check failed: {'; '.join(verify_report.failures)}")
        latency = _latency(model, session, feeds[0][1], latency_iters)
        report = _report(proto, tmp_model, model, cfg, form=form, fp16=fp16, batch=batch,
                         dynamic=dynamic, opset=opset, export_s=export_s, trt=trt,
                         verify_report=verify_report, latency=latency, checkpoint=checkpoint)
    report_path = write_json_atomic(report_path_for(out_path), report)
    return ExportResult(out_path, report_path, report)


def _feeds(cfg: ModelConfig, *, batch: int, seed: int) -> list[tuple[str, dict[str, np.ndarray]]]:
    """The verification feeds at the export size: seeded random and a synthetic scene."""
    from edge.preprocess import synthetic_feed

    h, w = cfg.input_height, cfg.input_width
    scene = synthetic_feed(model_metadata(cfg), height=h, width=w, seed=0)
    return verification_inputs(cfg.second_channels, batch=batch, height=h, width=w,
                               seed=seed, synthetic=[scene])


def _verify(model: nn.Module, cfg: ModelConfig, session, feeds, *, batch: int, seed: int,
            fp16: bool, other_sizes: Sequence[tuple[int, int]]) -> VerifyReport:
    """Parity of the session against the torch model on ``feeds`` and, for a dynamic-size
    export, on seeded random feeds at ``other_sizes``; fp16 range checks."""
    parities = [compare_logits(_torch_logits(model, feed), _ort_logits(session, feed), name)
                for name, feed in feeds]
    for h, w in other_sizes:
        if (h, w) == (cfg.input_height, cfg.input_width):   # the export size: its own feeds
            sized = [(name, feed, name) for name, feed in feeds]
        else:
            sized = [(name, feed, f"{name}@{h}x{w}") for name, feed in verification_inputs(
                cfg.second_channels, batch=batch, height=h, width=w, seed=seed + 1)]
        parities += [compare_logits(_torch_logits(model, feed), _ort_logits(session, feed),
                                    label) for _, feed, label in sized]
    fp16_info = None
    failures: list[str] = []
    if fp16:
        fp16_info = weight_rounding(model)
        fp16_info["max_activation"] = max_activation(model, [f for _, f in feeds])
        if fp16_info["overflowing_weights"]:
            failures.append(f"{fp16_info['overflowing_weights']} weight(s) overflow fp16")
        if fp16_info["max_activation"] >= FP16_MAX:
            failures.append(f"an activation reaches {fp16_info['max_activation']:.4g}, "
                            f"beyond fp16's {FP16_MAX:g}")
    failures += [f for p in parities for f in _parity_failures(p, fp16)]
    return VerifyReport("fp16" if fp16 else "fp32", parities, not failures, failures,
                        fp16_info)


def _parity_failures(p: Parity, fp16: bool) -> list[str]:
    """What one parity figure fails (the module doc of :mod:`export.verify`)."""
    if fp16:
        return ([f"{p.inputs}: fp16 argmax agreement {p.agreement:.4%} < "
                 f"{FP16_AGREEMENT:.1%}"] if p.agreement < FP16_AGREEMENT else [])
    failures = []
    if p.relative_error > FP32_REL_TOL:
        failures.append(f"{p.inputs}: relative error {p.relative_error:.3g} > "
                        f"{FP32_REL_TOL:g}")
    if p.agreement < FP32_AGREEMENT:
        failures.append(f"{p.inputs}: argmax agreement {p.agreement:.4%} < "
                        f"{FP32_AGREEMENT:.2%}")
    return failures


def _latency(model: nn.Module, session, feed: Mapping[str, np.ndarray],
             iters: int) -> dict[str, float]:
    """Median torch and ONNX Runtime ms over ``iters`` runs (empty for 0)."""
    if iters <= 0:
        return {}
    x = (torch.from_numpy(feed[RGB]), torch.from_numpy(feed[SECOND]))
    with torch.inference_mode():
        torch_ms = median_ms(lambda: model(*x), iters)
    return {"torch_ms": torch_ms, "ort_ms": median_ms(lambda: _ort_logits(session, feed), iters)}


def _report(proto: onnx.ModelProto, path: Path, model: nn.Module, cfg: ModelConfig, *, form: str,
            fp16: bool, batch: int, dynamic: str, opset: int, export_s: float, trt,
            verify_report: VerifyReport | None, latency: dict[str, float],
            checkpoint: str | os.PathLike[str] | None) -> dict[str, Any]:
    counts = collections.Counter(n.op_type for n in proto.graph.node)
    custom = [{"name": n.name, "op_type": n.op_type, "domain": n.domain,
               "attributes": {a.name: onnx.helper.get_attribute_value(a) if a.type != a.STRING
                              else onnx.helper.get_attribute_value(a).decode()
                              for a in n.attribute}}
              for n in proto.graph.node if n.domain not in ("", "ai.onnx")]
    size = path.stat().st_size
    data = path.with_name(path.name + ".data")
    if data.exists():
        size += data.stat().st_size
    import onnxruntime

    return {
        "model": path.name,
        "setup": cfg.setup,
        "form": form,
        "precision": "fp16" if fp16 else "fp32",
        "opset": opset,
        "batch": batch,
        "dynamic": dynamic,
        "input_size": [cfg.input_height, cfg.input_width],
        "custom_domain": DOMAIN if custom else None,
        "node_counts": dict(sorted(counts.items())),
        "nodes": sum(counts.values()),
        "custom_nodes": custom,
        "parameters": sum(p.numel() for p in model.parameters()),
        "file_bytes": size,
        "external_data": data.exists(),
        "checkpoint": str(checkpoint) if checkpoint else None,
        "export_seconds": round(export_s, 2),
        "tensorrt_check": trt.to_dict() if trt is not None else None,
        "verification": verify_report.to_dict() if verify_report is not None else
        {"skipped": True},
        "latency_ms": latency,
        "config": config_to_dict(cfg),
        "environment": {"python": platform.python_version(), "torch": torch.__version__,
                        "onnx": onnx.__version__, "onnxruntime": onnxruntime.__version__,
                        "machine": platform.machine(),
                        "threads": torch.get_num_threads()},
    }
