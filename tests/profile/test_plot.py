"""eta.png is a real PNG: signature, IHDR with a sane size and a valid CRC, IEND."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

from edge.profile.plot import Panel, plot_panels


def png_size(path: Path) -> tuple[int, int]:
    """Width and height from the IHDR chunk, checking the signature, CRC and IEND."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    length, ctype = struct.unpack(">I4s", data[8:16])
    assert ctype == b"IHDR" and length == 13
    body = data[16:16 + length]
    (crc,) = struct.unpack(">I", data[16 + length:20 + length])
    assert zlib.crc32(ctype + body) == crc
    assert data[-8:-4] == b"IEND"
    width, height, depth, colour = struct.unpack(">IIBB", body[:10])
    assert depth == 8 and colour in (2, 6)  # 8-bit RGB / RGBA
    return width, height


def test_plot_panels_writes_a_valid_png(tmp_path):
    here = Panel("torch here", ["A", "B", "E"], [1000.0, 1100.0, 1130.0], [89.3, 88.6, 92.6],
                 "A", "reference mIoU (%)")
    paper = Panel("paper", ["A", "B", "E", "X"], [24.7, 25.3, 28.1, 30.0],
                  [89.3, 88.6, 92.6, None], "A", "reference mIoU (%)")
    path = plot_panels([here, paper], tmp_path / "eta.png")
    w, h = png_size(path)
    assert 400 <= w <= 4000 and 200 <= h <= 2000 and w > h
    assert paper.labels == ["A", "B", "E"]  # setups without mIoU are left out
