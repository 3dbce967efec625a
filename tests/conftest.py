"""Session-scoped fixtures shared across the test tree (each costs seconds to build)."""

from __future__ import annotations

import pytest

from tests.helpers.tiny import TINY, H, W


@pytest.fixture(scope="session")
def tiny_exports(tmp_path_factory):
    """Setup E (tiny, random seeded weights) exported in each form: form -> ExportResult."""
    from export import export_onnx

    out = tmp_path_factory.mktemp("exports")
    return {form: export_onnx("E", out / f"e_{form}.onnx", form=form, height=H, width=W,
                              overrides=TINY, latency_iters=1)
            for form in ("custom", "standard", "tensorrt")}
