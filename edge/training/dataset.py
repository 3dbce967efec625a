"""Training / validation samples: frames -> (RGB, second modality, label) tensors (torch).

Every sample goes through :func:`edge.preprocess.frame_inputs`, the one input
function training, evaluation and the runtime share (BRIEF §9): the second
modality is computed at the source resolution (after the reader's crop,
e.g. GMRP's rows 0:690, columns 180:1100), resized to the network input
(320 x 480 by default: the model config's size) without rescaling values,
and normalised with the model's metadata.

Because the disparity transformation dominates the cost, the inputs of each
frame can be cached on disk as ``.npz`` under a key of everything that
determines them: the dataset (folder, layout, reader options and the
modification times of its folders, which atomic writers such as
``edge-synth`` update), the modality, the ``DTOptions``, the fixed roll,
the input size and the normalisation. A changed option gives a new key,
never a stale sample; replacing files in place without touching their
folders is the one change the key cannot see (delete the cache folder).

Augmentation (training only) follows the official RTFNet code: a random
crop that cuts up to ``crop`` of the height / width from each side and is
resized back (RGB bilinear; second modality and labels nearest, so values
and class ids are never blended), and a horizontal flip with p = 0.5. It is
drawn from a generator seeded by (seed, epoch, index): reproducible with
any number of workers. Several dataset folders (``edge-train --data A --data
B``) train as one :class:`ConcatSamples` of one :class:`SegmentationDataset`
per folder: each folder keeps its own cache key, so a run on drives A and B
reuses the inputs a run on A alone computed, and each folder draws its own
augmentation stream.

With ``weak`` (``TrainConfig.weak_weight`` > 0) a training sample's target also
carries the frame's weak labels (``edge-label``'s ``weak/``, :attr:`Frame.weak`)
where its label is 255: class ``k`` there becomes ``WEAK + k``, which the loss
(:func:`edge.training.epoch.segmentation_loss`) learns at the weak weight.
Validation samples never do: their metrics see 0..K-1 and 255 only.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch.utils.data import ConcatDataset, Dataset

from edge.data.frame import Frame
from edge.errors import InputError
from edge.io import atomic_path, write_json_atomic
from edge.metadata import ModelMetadata
from edge.preprocess import frame_inputs, resize_label
from kernels.cache import content_key

__all__ = [
    "CACHE_VERSION",
    "WEAK",
    "Augment",
    "ConcatSamples",
    "SegmentationDataset",
    "dataset_key",
]

#: Bumped whenever the cached arrays' meaning or values change (2: T-Disp computed in
#: float32 arithmetic, ``kernels/transform/cpu._apply``; values within 4e-6 px of 1's).
CACHE_VERSION = 2

#: Training targets ``WEAK + k`` are weak labels of class ``k`` (learnt at ``weak_weight``).
WEAK = 128


@dataclasses.dataclass(frozen=True)
class Augment:
    """Training augmentation: RTFNet's RandomCrop(crop_rate) and RandomFlip(0.5).

    Attributes:
        crop: largest fraction of the height / width cut from each side (0 = off).
        flip: horizontal flip with probability 0.5.
    """

    crop: float = 0.1
    flip: bool = True

    @property
    def active(self) -> bool:
        return self.crop > 0 or self.flip

    def __call__(self, rgb: np.ndarray, second: np.ndarray, label: np.ndarray,
                 rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Augment one sample: rgb (3, h, w), second (c, h, w) float32, label (h, w) uint8."""
        h, w = label.shape
        if self.crop > 0:
            dy, dx = int(h * self.crop), int(w * self.crop)
            y0, x0 = int(rng.integers(0, dy + 1)), int(rng.integers(0, dx + 1))
            y1, x1 = h - int(rng.integers(0, dy + 1)), w - int(rng.integers(0, dx + 1))
            if (y0, x0, y1, x1) != (0, 0, h, w):
                rgb = _resize_planes(rgb[:, y0:y1, x0:x1], h, w, cv2.INTER_LINEAR)
                second = _resize_planes(second[:, y0:y1, x0:x1], h, w, cv2.INTER_NEAREST)
                label = cv2.resize(np.ascontiguousarray(label[y0:y1, x0:x1]), (w, h),
                                   interpolation=cv2.INTER_NEAREST)
        if self.flip and rng.random() < 0.5:
            rgb, second, label = rgb[..., ::-1], second[..., ::-1], label[..., ::-1]
        return (np.ascontiguousarray(rgb), np.ascontiguousarray(second),
                np.ascontiguousarray(label))


def _resize_planes(x: np.ndarray, h: int, w: int, interpolation: int) -> np.ndarray:
    return np.stack([cv2.resize(np.ascontiguousarray(p), (w, h), interpolation=interpolation)
                     for p in x]).astype(np.float32, copy=False)


def _folder_stamp(root: Path) -> list[tuple[str, int]]:
    """Modification times (ns) of a dataset folder and its sub-folders (two levels)."""
    out = []
    for path in [root, *sorted(p for p in root.iterdir() if p.is_dir())]:
        out.append((path.name, path.stat().st_mtime_ns))
        if path != root:
            out += [(f"{path.name}/{q.name}", q.stat().st_mtime_ns)
                    for q in sorted(path.iterdir()) if q.is_dir()]
    return out


def dataset_key(frames: Any, meta: ModelMetadata, *, options: Any, roll: float | None,
                height: int, width: int) -> tuple[str, dict[str, Any]]:
    """The cache key of a dataset's network inputs, and the description it hashes
    (:func:`kernels.cache.content_key`).

    Args:
        frames: a reader from ``edge.data.readers.open_dataset`` (``root``,
            ``layout``, ``names``; reader options such as ``crop`` are read
            from its attributes when present).
        meta: the model metadata (modality and normalisation).
        options: the ``kernels.DTOptions`` in use.
        roll: fixed-rig roll, radians, or None.
        height, width: network input size, pixels.
    """
    root = Path(getattr(frames, "root", ".")).resolve()
    reader = {k: getattr(frames, k) for k in ("crop", "focal", "baseline", "max_depth_mm",
                                               "principal_point", "max_disparity")
              if hasattr(frames, k)}
    desc = {
        "version": CACHE_VERSION,
        "root": str(root),
        "layout": getattr(frames, "layout", type(frames).__name__),
        "reader": {k: list(v) if isinstance(v, tuple) else v for k, v in reader.items()},
        "stamp": _folder_stamp(root) if root.is_dir() else [],
        "frames": len(frames),
        "modality": meta.second_modality,
        "channels": meta.second_channels,
        "dt_options": dataclasses.asdict(options),
        "roll": roll,
        "size": [int(height), int(width)],
        "rgb_norm": [list(meta.rgb_mean), list(meta.rgb_std)],
        "second_norm": [list(meta.second_mean), list(meta.second_std)],
    }
    return content_key(desc), desc


class SegmentationDataset(Dataset):
    """Samples of a frame dataset for a model, optionally cached and augmented.

    Args:
        frames: a sized, indexable sequence of :class:`Frame` (``open_dataset``).
        meta: the model's metadata (modality, normalisation, input size).
        indices: the frames to use (default all).
        options: ``kernels.DTOptions`` of the disparity transformation.
        roll: fixed-rig roll, radians (None = fitted per frame).
        cache_dir: folder for cached inputs (None = compute on the fly).
        augment: training augmentation, or None.
        seed: seeds the augmentation (with the epoch, index and stream).
        stream: the folder's place among several training folders, so frame
            ``i`` of two folders draws different crops and flips.
        weak: the targets carry the frames' weak labels (``WEAK + k`` where the
            label is 255); every frame needs them.

    ``dataset[i]`` is ``(rgb, second, label)``: (3, h, w) and (c, h, w)
    float32 tensors, normalised, and an (h, w) int64 tensor of class ids
    (255 = void; ``WEAK + k`` with ``weak``).
    """

    def __init__(self, frames: Sequence[Frame], meta: ModelMetadata, *,
                 indices: Sequence[int] | None = None, options: Any = None,
                 roll: float | None = None, cache_dir: str | os.PathLike[str] | None = None,
                 augment: Augment | None = None, seed: int = 0, stream: int = 0,
                 weak: bool = False) -> None:
        from edge._kernels import kernels

        self.frames = frames
        self.meta = meta
        self.indices = list(range(len(frames))) if indices is None else list(indices)
        self.options = options if options is not None else kernels.DTOptions()
        self.roll = roll
        self.height, self.width = meta.input_height, meta.input_width
        self.augment = augment if augment is not None and augment.active else None
        self.seed = int(seed)
        self.stream = int(stream)
        self.epoch = 0
        self.weak = bool(weak)
        self.cache_dir: Path | None = None
        if cache_dir is not None:
            key, desc = dataset_key(frames, meta, options=self.options, roll=roll,
                                    height=self.height, width=self.width)
            self.cache_dir = Path(cache_dir) / key
            self.cache_dir.mkdir(parents=True, exist_ok=True)
            if not (self.cache_dir / "key.json").exists():
                write_json_atomic(self.cache_dir / "key.json", desc)

    def set_epoch(self, epoch: int) -> None:
        """Select the augmentation draws of an epoch (call before iterating)."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.indices)

    def _names(self, i: int) -> str:
        names = getattr(self.frames, "names", None)
        return str(names[i]) if names is not None else f"frame{i:06d}"

    def sample(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The un-augmented arrays of dataset frame ``i`` (an index into ``frames``):
        rgb (3, h, w), second (c, h, w) float32 and the target (h, w) uint8.

        A cache entry holds the label and, when the frame has them, its weak labels
        (both at the network size), so a run with and one without ``weak`` share it.
        """
        path = self.cache_dir / f"{self._names(i)}.npz" if self.cache_dir else None
        if path is not None and path.exists():
            try:
                with np.load(path) as z:
                    if not self.weak:
                        return z["rgb"], z["second"], z["label"]
                    if "weak" in z:
                        return z["rgb"], z["second"], _with_weak(z["label"], z["weak"])
            except (OSError, ValueError, KeyError):
                path.unlink(missing_ok=True)           # a damaged entry: recompute it
        frame = self.frames[i]
        if frame.label is None:
            raise InputError(f"frame {frame.name!r} has no label; training and validation "
                             f"need label/ images (0 background, 1 drivable, 2 anomaly)")
        if self.weak and frame.weak is None:
            raise InputError(f"frame {frame.name!r} has no weak label (weak/); weak_weight > 0 "
                             f"needs the weak/ folder edge-label writes: label the data "
                             f"again, or set weak_weight=0")
        bundle = frame_inputs(frame, self.meta, height=self.height, width=self.width,
                              roll=self.roll, options=self.options)
        rgb, second = bundle.feed["rgb"][0], bundle.feed["second"][0]
        label = np.ascontiguousarray(bundle.label, dtype=np.uint8)
        arrays = {"rgb": rgb, "second": second, "label": label}
        if frame.weak is not None:
            arrays["weak"] = resize_label(frame.weak, *label.shape)
        if path is not None:
            with atomic_path(path) as tmp:
                with open(tmp, "wb") as fh:
                    np.savez(fh, **arrays)
        return rgb, second, _with_weak(label, arrays["weak"]) if self.weak else label

    def __getitem__(self, k: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        i = self.indices[k]
        rgb, second, label = self.sample(i)
        if self.augment is not None:
            rng = np.random.default_rng([self.seed, self.epoch, i, self.stream])
            rgb, second, label = self.augment(rgb, second, label, rng)
        return (torch.from_numpy(np.ascontiguousarray(rgb, dtype=np.float32)),
                torch.from_numpy(np.ascontiguousarray(second, dtype=np.float32)),
                torch.from_numpy(label.astype(np.int64)))


def _with_weak(label: np.ndarray, weak: np.ndarray) -> np.ndarray:
    """(h, w) uint8 target: the label, and ``WEAK + k`` where it is 255 and the weak
    label is class ``k`` (both (h, w) uint8 at the network size)."""
    return np.where((label == 255) & (weak != 255), WEAK + weak, label).astype(np.uint8)


class ConcatSamples(ConcatDataset):
    """The samples of one or more :class:`SegmentationDataset` parts (one per dataset
    folder) as one dataset, in part order.

    Attributes:
        parts: the parts; meta: the first part's metadata (all parts share one model).
    """

    def __init__(self, parts: Sequence[SegmentationDataset]) -> None:
        if not parts:
            raise ValueError("ConcatSamples needs at least one part")
        super().__init__(parts)
        self.parts = list(parts)
        self.meta = self.parts[0].meta

    def set_epoch(self, epoch: int) -> None:
        """Select the augmentation draws of an epoch in every part."""
        for part in self.parts:
            part.set_epoch(epoch)

    @property
    def cache_dirs(self) -> list[Path]:
        """The parts' cache folders (one per dataset folder and key), in order."""
        return list(dict.fromkeys(p.cache_dir for p in self.parts if p.cache_dir is not None))
