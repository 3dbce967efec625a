"""Training samples: the shared frame_inputs, the on-disk cache, augmentation (splits:
``tests/data/test_splits.py``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from edge._kernels import kernels
from edge.data.readers import open_dataset
from edge.errors import InputError
from edge.model_config import load_model_config
from edge.models import model_metadata
from edge.preprocess import frame_inputs, resize_label
from edge.training.dataset import WEAK, Augment, ConcatSamples, SegmentationDataset
from tests.helpers.training_data import TINY_TRAIN_MODEL, write_tiny_dataset


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    return open_dataset(write_tiny_dataset(tmp_path_factory.mktemp("ds") / "d", 4, 7))


@pytest.fixture(scope="module")
def meta():
    return model_metadata(load_model_config("E", TINY_TRAIN_MODEL))


def test_items_are_frame_inputs(frames, meta):
    ds = SegmentationDataset(frames, meta)
    rgb, second, label = ds[2]
    ref = frame_inputs(frames[2], meta)
    np.testing.assert_array_equal(rgb.numpy(), ref.feed["rgb"][0])
    np.testing.assert_array_equal(second.numpy(), ref.feed["second"][0])
    np.testing.assert_array_equal(label.numpy(), ref.label)
    assert rgb.shape == (3, 64, 96) and second.shape == (1, 64, 96) and label.dtype.is_signed


def test_cache_hits_and_keys_follow_the_options(frames, meta, tmp_path):
    ds = SegmentationDataset(frames, meta, cache_dir=tmp_path)
    first = [t.numpy() for t in ds[1]]
    files = list(ds.cache_dir.glob("*.npz"))
    assert len(files) == 1
    again = SegmentationDataset(frames, meta, cache_dir=tmp_path)
    assert again.cache_dir == ds.cache_dir
    for a, b in zip(first, again[1]):
        np.testing.assert_array_equal(a, b.numpy())
    other = SegmentationDataset(frames, meta, cache_dir=tmp_path,
                                options=kernels.DTOptions(delta=20.0))
    assert other.cache_dir != ds.cache_dir
    # delta shifts T-Disp: the cached sample of the other key is really different
    assert not np.array_equal(other[1][1].numpy(), first[1])


def test_flip_mirrors_all_three_and_crop_keeps_values(frames, meta):
    base = SegmentationDataset(frames, meta)
    rgb0, sec0, lab0 = (t.numpy() for t in base[0])
    flips = SegmentationDataset(frames, meta, augment=Augment(crop=0.0, flip=True))
    seen = set()
    for epoch in range(8):
        flips.set_epoch(epoch)
        rgb, sec, lab = (t.numpy() for t in flips[0])
        mirrored = np.array_equal(lab, lab0[:, ::-1])
        seen.add(mirrored)
        ref = (rgb0[..., ::-1], sec0[..., ::-1], lab0[:, ::-1]) if mirrored else (rgb0, sec0, lab0)
        for a, b in zip((rgb, sec, lab), ref):
            np.testing.assert_array_equal(a, b)
    assert seen == {True, False}
    crops = SegmentationDataset(frames, meta, augment=Augment(crop=0.2, flip=False))
    crops.set_epoch(3)
    rgb, sec, lab = (t.numpy() for t in crops[0])
    assert lab.shape == lab0.shape and sec.shape == sec0.shape
    assert set(np.unique(lab)) <= set(np.unique(lab0))          # nearest: no blended ids
    assert set(np.unique(sec)) <= set(np.unique(sec0))          # second modality unchanged
    crops.set_epoch(3)
    np.testing.assert_array_equal(crops[0][2].numpy(), lab)     # seeded by (seed, epoch, i)



def test_several_folders_concatenate_in_order_with_their_own_draws(frames, meta, tmp_path):
    other = open_dataset(write_tiny_dataset(tmp_path / "b", 3, 8))
    a = SegmentationDataset(frames, meta, indices=[0, 2], cache_dir=tmp_path / "c")
    b = SegmentationDataset(other, meta, cache_dir=tmp_path / "c")
    both = ConcatSamples([a, b])
    assert len(both) == 5 and both.meta is meta
    assert both.cache_dirs == [a.cache_dir, b.cache_dir] and a.cache_dir != b.cache_dir
    for k, (part, j) in enumerate([(a, 0), (a, 1), (b, 0), (b, 1), (b, 2)]):
        for x, y in zip(both[k], part[j]):
            np.testing.assert_array_equal(x.numpy(), y.numpy())
    # the same frame in two streams: different crops, each reproducible
    crop = Augment(crop=0.2, flip=False)
    streams = ConcatSamples([SegmentationDataset(frames, meta, augment=crop, stream=s)
                             for s in (0, 1)])
    draws = []
    for epoch in (1, 2):
        streams.set_epoch(epoch)
        assert [p.epoch for p in streams.parts] == [epoch, epoch]
        draws.append((streams[0][0].numpy(), streams[len(frames)][0].numpy()))
    assert any(not np.array_equal(first, second) for first, second in draws)
    streams.set_epoch(1)
    np.testing.assert_array_equal(streams[len(frames)][0].numpy(), draws[0][1])


def test_weak_targets_fill_only_the_ignored_pixels(frames, meta, tmp_path):
    f = frames[1]
    label = f.label.copy()
    label[:20] = 255
    weak = np.full_like(label, 255)
    weak[:10] = 1                                 # under the ignored rows: weak drivable
    weak[30:40] = 0                               # under labelled rows: the label wins
    frame = dataclasses.replace(f, label=label, weak=weak)
    ref = frame_inputs(frame, meta).label
    small = resize_label(weak, *ref.shape)
    want = np.where((ref == 255) & (small != 255), WEAK + small, ref)
    assert (want == WEAK + 1).any() and (want == 255).any() and not (want == WEAK).any()
    # computed, then from the cache entry a run without weak labels wrote, and the reverse
    cache = tmp_path / "c"
    np.testing.assert_array_equal(SegmentationDataset([frame], meta, weak=True)[0][2].numpy(),
                                  want)
    plain = SegmentationDataset([frame], meta, cache_dir=cache)
    np.testing.assert_array_equal(plain[0][2].numpy(), ref)
    cached = SegmentationDataset([frame], meta, cache_dir=cache, weak=True)
    assert cached.cache_dir == plain.cache_dir
    np.testing.assert_array_equal(cached[0][2].numpy(), want)
    np.testing.assert_array_equal(plain[0][2].numpy(), ref)
    with pytest.raises(InputError, match="weak/"):
        SegmentationDataset([f], meta, weak=True)[0]
