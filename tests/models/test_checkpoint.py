"""Checkpoint format (BRIEF §9) round trips and errors."""

from __future__ import annotations

import pytest
import torch

from edge.errors import InputError
from edge.metadata import METADATA_KEYS, ModelMetadata
from edge.models import build_model, load_checkpoint, read_checkpoint, save_checkpoint


def test_round_trip_restores_the_same_network(tmp_path):
    torch.manual_seed(0)
    model = build_model("E", depth=18, input_height=64, input_width=96).eval()
    path = save_checkpoint(tmp_path / "e.pt", model, epoch=3, metrics={"miou": 12.5})
    ckpt = read_checkpoint(path)
    assert set(ckpt) >= {"model", "config", "metadata", "epoch", "metrics"}
    assert ckpt["epoch"] == 3 and ckpt["metrics"] == {"miou": 12.5}
    assert ckpt["config"]["dfm_groups"] == model.config.dfm_groups
    meta = ModelMetadata.from_dict(ckpt["metadata"])
    assert all(k in ckpt["metadata"] for k in METADATA_KEYS)
    assert (meta.setup, meta.form, meta.input_height, meta.num_classes) == ("E", "torch", 64, 3)
    loaded, _ = load_checkpoint(path)
    x, s = torch.randn(1, 3, 64, 96), torch.randn(1, 1, 64, 96)
    with torch.no_grad():
        torch.testing.assert_close(loaded(x, s), model(x, s))
    assert not list(tmp_path.glob(".*tmp*"))  # atomic write left no temp file


def test_metadata_survives_the_onnx_string_form():
    model = build_model("A", depth=18)
    from edge.models import model_metadata

    meta = model_metadata(model.config, "custom", precision="fp32")
    props = meta.to_props()
    assert all(isinstance(v, str) for v in props.values())
    assert ModelMetadata.from_props(props) == meta


def test_unreadable_and_foreign_files_are_user_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        read_checkpoint(tmp_path / "none.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a torch file")
    with pytest.raises(InputError, match="cannot read checkpoint"):
        read_checkpoint(junk)
    bare = tmp_path / "bare.pt"
    torch.save({"encoder_rgb_conv1.weight": torch.zeros(1)}, bare)
    with pytest.raises(InputError, match="not a dfm-edge checkpoint"):
        read_checkpoint(bare)
    with pytest.raises(InputError, match="lacks the metadata key"):
        ModelMetadata.from_dict({"setup": "A"})
