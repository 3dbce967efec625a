"""edge/data/stereo.py: SGBM wrapper input checks (matching quality: test_synthetic.py)."""

from __future__ import annotations

import numpy as np
import pytest

from edge.data.stereo import match_stereo
from edge.errors import InputError


def test_shifted_random_texture_gives_its_shift():
    rng = np.random.default_rng(0)
    base = (rng.random((60, 200)) * 255).astype(np.uint8)
    base = np.repeat(np.repeat(base, 2, axis=0), 2, axis=1)[:80, :240]
    left = np.repeat(base[..., None], 3, axis=2)
    right = np.roll(left, -12, axis=1)
    d = match_stereo(left, right, max_disparity=32)
    assert d.dtype == np.float32 and d.shape == (80, 240)
    inner = d[10:-10, 60:-20]
    assert np.median(inner[inner > 0]) == pytest.approx(12.0, abs=0.1)


def test_bad_inputs():
    img = np.zeros((20, 30, 3), np.uint8)
    with pytest.raises(InputError, match="differ in size"):
        match_stereo(img, img[:10])
    with pytest.raises(InputError, match="uint8"):
        match_stereo(img.astype(np.float32), img)
    with pytest.raises(InputError, match="block_size"):
        match_stereo(img, img, block_size=4)
