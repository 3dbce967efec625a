"""``quantize_int8``: the INT8 job, step by step (see :mod:`calibration.int8`).

Tested by ``tests/calibration/test_int8.py`` and ``tests/cli/test_calibrate.py``.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from calibration.int8.frames import FrameSubset, calibration_feeds, split_frames
from calibration.int8.islands import exclusion_levels, working_graph
from calibration.int8.model import (
    check_for_tensorrt,
    load_model,
    output_form,
    quantization_info,
    set_metadata,
)
from calibration.int8.options import Int8Options, Int8Result
from calibration.int8.quantize import Quantised, quantize_on_twin
from calibration.int8.table import tensor_names, write_table
from calibration.report_paths import report_path
from edge.errors import ConfigError
from edge.io import write_json_atomic
from edge.runtime.session import MODEL_SESSION_CONFIG

__all__ = ["quantize_int8"]

#: Models above this size keep their weights in an external ``.data`` file.
_LARGE_BYTES = 1_500_000_000


def quantize_int8(model: str | os.PathLike[str], data: str | os.PathLike[str],
                  out: str | os.PathLike[str], options: Int8Options | None = None, *,
                  eval_data: str | os.PathLike[str] | None = None,
                  checkpoint: str | os.PathLike[str] | None = None,
                  progress: bool = False) -> Int8Result:
    """Quantise an exported FP32 model to INT8 and compare FP32 / FP16 / INT8.

    Args:
        model: FP32 ``.onnx`` from edge-export (custom, standard or tensorrt form).
        data: dataset folder of the calibration frames.
        out: the INT8 model path (``.onnx``); the table, options and report
            are written beside it.
        options: :class:`Int8Options`.
        eval_data: dataset folder of the evaluation frames (default: the
            frames of ``data`` not used for calibration).
        checkpoint: the checkpoint the model was exported from, for the FP16
            row (default: the one named in the model's export report).
        progress: tqdm bars on stderr.

    Returns:
        :class:`Int8Result`.

    Raises:
        ExportError: a ``tensorrt`` target whose result does not pass ``check-trt``
            (nothing is written).
        InputError: missing / unreadable model or data, a model without the
            ``rgb`` / ``second`` inputs or metadata, an empty dataset, a
            custom form requested of a graph without dfm nodes.
        ConfigError: bad options, an unknown ``exclude`` entry.
    """
    opts = options or Int8Options()
    out_path = Path(out)
    if out_path.suffix != ".onnx":
        raise ConfigError(f"-o {out_path} must end in .onnx")
    proto, meta = load_model(model)
    form = output_form(model, proto, meta, opts)
    graph = working_graph(proto, opts)
    levels = exclusion_levels(graph, opts.exclude)
    calib_frames, eval_frames = split_frames(data, eval_data, opts)
    feeds = calibration_feeds(calib_frames, meta, progress)
    large = os.path.getsize(model) > _LARGE_BYTES
    props = {m.key: m.value for m in proto.metadata_props}

    out_path.parent.mkdir(parents=True, exist_ok=True)
    workdir = Path(tempfile.mkdtemp(prefix=f".{out_path.stem}.", dir=out_path.parent))
    try:
        q = quantize_on_twin(Path(model), graph, form, feeds, levels, opts, workdir, large)
        speedups = {**graph.speedups,
                    **({"split_filters": q.split} if opts.split_filters else {}),
                    **({"qlinear_dfm": q.qlinear_dfm} if opts.qlinear_dfm else {}),
                    **({"qlinear_mixture": q.qlinear_mixture} if opts.qlinear_mixture else {})}
        info = quantization_info(opts, len(feeds), q.exclusion, q.float_nodes, speedups)
        if q.signed:   # keep the int8 MatMul operands int8 in ORT (edge.runtime.session)
            props[MODEL_SESSION_CONFIG] = json.dumps({"session.qdqisint8allowed": "1"})
        (workdir / "out").mkdir()
        staged = workdir / "out" / out_path.name
        trt = opts.target == "tensorrt"
        recorded = set_metadata(q.path, staged, props, form, info,
                                plugins=trt and form == "custom")
        trt_check = check_for_tensorrt(staged, opts) if trt else None
        table = write_table(q.ranges.data, tensor_names(proto), out_path, workdir)
        data_file = staged.with_name(staged.name + ".data")
        if data_file.exists():
            os.replace(data_file, out_path.with_name(data_file.name))
        os.replace(staged, out_path)
        options_path = write_json_atomic(report_path(out_path, "options"), {
            "model": str(model), "data": str(data),
            "eval_data": str(eval_data) if eval_data is not None else None,
            "checkpoint": str(checkpoint) if checkpoint else None, "form": form,
            "options": opts.to_dict(), "quantization": info,
            "calibration_frames": calib_frames.names, "agreement": q.agreement,
            "calibration_table": {k: str(v) for k, v in table.items()},
            "tensorrt_check": trt_check})
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    report, paths = _report(Path(model), out_path, form, eval_frames, q, len(feeds), opts,
                            checkpoint=checkpoint, meta=meta, progress=progress)
    return Int8Result(path=out_path, form=recorded, table=table, options_path=options_path,
                      report_path=paths[0], markdown_path=paths[1], excluded=q.excluded,
                      exclusion=list(q.exclusion), agreement=q.agreement, report=report,
                      tensorrt_check=trt_check)


def _report(fp32: Path, int8: Path, form: str, frames: FrameSubset | None, q: Quantised,
            calibration_frames: int, opts: Int8Options, *,
            checkpoint: str | os.PathLike[str] | None, meta: Any, progress: bool
            ) -> tuple[dict[str, Any], tuple[Path | None, Path | None]]:
    """The FP32 / FP16 / INT8 report on the evaluation frames, and its JSON and Markdown
    files; ``({}, (None, None))`` without evaluation frames."""
    if frames is None:
        return {}, (None, None)
    from calibration.int8.report import compare_precisions, write_report

    report = compare_precisions(fp32=fp32, int8=int8, form=form, frames=frames, options=opts,
                                checkpoint=checkpoint, meta=meta, progress=progress)
    report.update(calibration_frames=calibration_frames, exclusion=list(q.exclusion),
                  float_nodes=len(q.float_nodes), agreement_on_calibration=q.agreement)
    return report, write_report(report, int8)
