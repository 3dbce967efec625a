"""Model wrappers the evaluation runs: ``logits(rgb, second) -> (N, K, h, w)`` float32.

:class:`OnnxPredictor` runs an exported model with ONNX Runtime
(:class:`edge.runtime.OrtRunner`) and never imports torch (the board
path); :class:`TorchPredictor` runs a checkpoint and imports torch when it
is built. Both expose the model's BRIEF §9 :class:`ModelMetadata`, so the
same :func:`edge.preprocess.frame_inputs` feeds them.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from edge.errors import InputError
from edge.metadata import ModelMetadata

__all__ = ["OnnxPredictor", "Predictor", "TorchPredictor", "load_predictor"]

_CHECKPOINT_SUFFIXES = (".pt", ".pth", ".ckpt")


class Predictor(Protocol):
    """What the evaluation needs from a model."""

    metadata: ModelMetadata
    #: the batch size the model insists on (a static ONNX batch), or None.
    fixed_batch: int | None
    #: ``{"path", "kind", ...}`` for the metrics file.
    description: dict[str, Any]

    def logits(self, rgb: np.ndarray, second: np.ndarray) -> np.ndarray:
        """rgb (N, 3, h, w), second (N, c, h, w) float32 -> logits (N, K, h, w) float32."""
        ...


class OnnxPredictor:
    """An exported ``.onnx`` model (any form) through ONNX Runtime.

    Args:
        path: model file written by ``edge-export`` (carries the metadata).
        providers: execution providers (short names allowed), default the runtime's order.
        threads: intra-op threads.

    Raises:
        InputError: unreadable model, or a graph without dfm-edge metadata.
        BackendError: the native custom-op library is missing and cannot be built.
    """

    def __init__(self, path: str | os.PathLike[str], *, providers: Sequence[str] | None = None,
                 threads: int | None = None) -> None:
        from edge.runtime import OrtRunner

        self.runner = OrtRunner(path, providers=list(providers) if providers else None,
                                threads=threads or None)
        if self.runner.metadata is None:
            raise InputError(f"{path} has no dfm-edge metadata (setup, modality, "
                             f"normalisation); export it with edge-export")
        self.metadata: ModelMetadata = self.runner.metadata
        dims = {s.name: s.shape for s in self.runner.inputs}
        first = dims.get("rgb", (None,))[0]
        self.fixed_batch = first if isinstance(first, int) else None
        self.output = self.runner.outputs[0].name
        self.description = {"path": str(path), "kind": "onnx", "form": self.metadata.form,
                            "providers": self.runner.providers}

    def logits(self, rgb: np.ndarray, second: np.ndarray) -> np.ndarray:
        out = self.runner.infer({"rgb": rgb, "second": second})
        return np.asarray(out.get("logits", out[self.output]), np.float32)


class TorchPredictor:
    """A checkpoint written by ``edge-train`` (``edge.models.save_checkpoint``), in torch.

    Args:
        path: ``.pt`` checkpoint.
        device: ``auto`` (CUDA when available), ``cpu``, ``cuda`` or ``cuda:N``.
        threads: torch intra-op threads (0 / None = torch's default).

    Raises:
        InputError: unreadable checkpoint, or CUDA requested but unavailable.
    """

    def __init__(self, path: str | os.PathLike[str], *, device: str = "auto",
                 threads: int | None = None) -> None:
        import torch

        from edge.models import load_checkpoint

        if threads:
            torch.set_num_threads(int(threads))
        if device == "auto":
            device = "cuda" if torch.cuda.is_available() else "cpu"
        if device.startswith("cuda") and not torch.cuda.is_available():
            raise InputError(f"--device {device}: CUDA is not available on this machine; "
                             f"use --device cpu")
        self._torch = torch
        self.device = torch.device(device)
        model, ckpt = load_checkpoint(path, map_location="cpu")
        self.model = model.to(self.device).eval()
        self.metadata = ModelMetadata.from_dict(ckpt["metadata"], source=str(path))
        self.fixed_batch = None
        self.description = {"path": str(path), "kind": "checkpoint", "form": "torch",
                            "epoch": int(ckpt["epoch"]), "device": str(self.device)}

    def logits(self, rgb: np.ndarray, second: np.ndarray) -> np.ndarray:
        torch = self._torch
        with torch.inference_mode():
            out = self.model(torch.from_numpy(np.ascontiguousarray(rgb)).to(self.device),
                             torch.from_numpy(np.ascontiguousarray(second)).to(self.device))
        return out.float().cpu().numpy()


def load_predictor(path: str | os.PathLike[str], *, device: str = "auto",
                   providers: Sequence[str] | None = None,
                   threads: int | None = None) -> Predictor:
    """An :class:`OnnxPredictor` for ``.onnx`` files, a :class:`TorchPredictor` for
    checkpoints (``.pt``, ``.pth``, ``.ckpt``).

    Raises:
        InputError: missing file or unknown extension.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"model {p} does not exist; pass a .onnx file (edge-export) or a "
                         f".pt checkpoint (edge-train)")
    suffix = p.suffix.lower()
    if suffix == ".onnx":
        return OnnxPredictor(p, providers=providers, threads=threads)
    if suffix in _CHECKPOINT_SUFFIXES:
        return TorchPredictor(p, device=device, threads=threads)
    raise InputError(f"model {p}: unknown file type {p.suffix!r}; pass a .onnx model or a "
                     f".pt checkpoint")
