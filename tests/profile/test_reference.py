"""The built-in reference table is the paper's Tab. I, number for number."""

from __future__ import annotations

import pytest

from edge.profile import paper_reference

# The paper's Tab. I (GTX 1080 Ti, 320x480, T-Disp): setup -> (backbone, mIoU %, runtime
# ms, eta %/ms as printed), typed in from paper/dfm-rtfnet.tex.
PAPER_TAB1 = {
    "A": ("RTFNet50", 89.3, 24.7, None),
    "B": ("RTFNet50", 88.6, 25.3, -1.17),
    "C": ("RTFNet50", 89.7, 25.9, 0.33),
    "D": ("RTFNet50", 90.2, 26.4, 0.53),
    "E": ("RTFNet50", 92.6, 28.1, 0.97),
    "F": ("RTFNet50", 90.8, 27.6, 0.52),
    "G": ("RTFNet101", 91.3, 31.2, 0.31),
}


def test_reference_table_equals_the_paper_exactly():
    table = paper_reference()
    assert sorted(table.rows) == sorted(PAPER_TAB1)
    for setup, (backbone, miou, runtime, eta) in PAPER_TAB1.items():
        row = table.rows[setup]
        assert (row.backbone, row.miou, row.runtime_ms, row.eta) == (backbone, miou, runtime,
                                                                     eta)
    assert table.hardware == "NVIDIA GeForce GTX 1080 Ti"
    assert table.input_size == (320, 480)
    assert "Tab. I" in table.source


@pytest.mark.parametrize("setup", ["B", "C", "D", "E", "F", "G"])
def test_printed_eta_is_the_formula_rounded(setup):
    """eta_i = (mIoU_i - mIoU_A) / (t_i - t_A), printed to two decimals."""
    _, m_a, t_a, _ = PAPER_TAB1["A"]
    _, m, t, printed = PAPER_TAB1[setup]
    assert round((m - m_a) / (t - t_a), 2) == pytest.approx(printed, abs=1e-9)


def test_lookup_is_case_insensitive_and_none_outside_the_table():
    table = paper_reference()
    assert table.get("e") is table.rows["E"]
    assert table.get("fusenet") is None
