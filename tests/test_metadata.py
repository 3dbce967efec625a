"""edge/metadata.py: the BRIEF §9 metadata keys, their ONNX string form and the tensor names."""

from __future__ import annotations

import pytest

from edge.errors import InputError
from edge.metadata import (
    INPUT_NAMES,
    LOGITS,
    METADATA_KEYS,
    OUTPUT_NAMES,
    ModelMetadata,
    logits_of,
    model_feed,
)
from edge.model_config import load_model_config


def _meta(**changes) -> ModelMetadata:
    cfg = load_model_config("E", {"depth": 18, "setup": "1", **changes})
    return ModelMetadata.from_config(cfg, form="custom", op_version=1, extra={"precision": "fp32"})


def test_onnx_props_round_trip_every_key_and_keep_text_keys_text():
    meta = _meta()
    props = meta.to_props()
    assert set(METADATA_KEYS) <= set(props) and all(isinstance(v, str) for v in props.values())
    back = ModelMetadata.from_props(props)
    assert back == meta and back.setup == "1"          # a numeric-looking setup stays text
    assert back.extra == {"precision": "fp32"} and back.num_classes == 3
    assert ModelMetadata.from_dict(meta.to_dict()) == meta


def test_missing_and_malformed_keys_are_named():
    props = _meta().to_props()
    del props["input_width"]
    with pytest.raises(InputError, match="lacks the metadata key\\(s\\) input_width"):
        ModelMetadata.from_props(props, source="m.onnx")
    props = {**_meta().to_props(), "depth": '"deep"'}
    with pytest.raises(InputError, match="m.onnx has a malformed metadata value"):
        ModelMetadata.from_props(props, source="m.onnx")


def test_tensor_names_are_brief_9s():
    assert INPUT_NAMES == ("rgb", "second") and OUTPUT_NAMES == ("logits",)
    assert model_feed(1, 2) == {"rgb": 1, "second": 2}
    assert logits_of({LOGITS: 5}) == 5
    with pytest.raises(InputError, match="x.onnx has outputs \\['out'\\], not 'logits'"):
        logits_of({"out": 5}, "x.onnx")


def test_the_operating_point_travels_from_the_config_through_onnx_props():
    from edge.errors import ConfigError
    from edge.metadata import decision_point

    meta = _meta(anomaly_prob=0.35)
    back = ModelMetadata.from_props(meta.to_props())
    assert back.extra["anomaly_prob"] == 0.35 and back.operating_point == (2, 0.35)
    assert _meta().operating_point is None and "anomaly_prob" not in _meta().extra
    assert decision_point(back) == (2, 0.35) and decision_point(back, "argmax") is None
    assert decision_point(_meta(), "0.8") == (2, 0.8) and decision_point(_meta()) is None
    for bad in ("maybe", "1.5", "0"):
        with pytest.raises(ConfigError, match="'model', 'argmax' or an anomaly probability"):
            decision_point(back, bad)
    with pytest.raises(ConfigError, match="anomaly_prob: the anomaly probability threshold"):
        load_model_config("E", {"anomaly_prob": 1.0})
    with pytest.raises(ConfigError, match="no anomaly class"):
        load_model_config("E", {"anomaly_prob": 0.5, "num_classes": 2,
                                "class_names": ["background", "road"]})
    with pytest.raises(InputError, match="anomaly_prob=2 is not a probability"):
        _ = ModelMetadata.from_props({**meta.to_props(), "anomaly_prob": "2"}).operating_point


def test_the_outline_point_travels_and_decides_where_outlines_are_cut_by_colour():
    from edge.errors import ConfigError
    from edge.metadata import decision_outline

    both = ModelMetadata.from_props(_meta(anomaly_prob=0.7, outline_prob=0.6).to_props())
    plain = _meta(anomaly_prob=0.7)
    assert both.outline_point == (2, 0.6) and plain.outline_point is None
    # outline=model: the cut where the model was tuned for it, at its own threshold
    assert decision_outline(both) == ((2, 0.6), True)
    assert decision_outline(plain) == ((2, 0.7), False)
    assert decision_outline(both, outline="none") == ((2, 0.7), False)
    assert decision_outline(plain, outline="colour") == ((2, 0.7), True)
    assert decision_outline(both, "0.5") == ((2, 0.5), True)
    assert decision_outline(both, "argmax") == (None, True)
    with pytest.raises(ConfigError, match="outline: 'crf' is not one of model, colour, none"):
        decision_outline(both, outline="crf")
    two = ModelMetadata.from_config(load_model_config("E", {
        "num_classes": 2, "class_names": ["background", "road"]}), form="custom", op_version=1)
    with pytest.raises(ConfigError, match="outline=colour cuts anomalies"):
        decision_outline(two, outline="colour")
    assert decision_outline(two) == (None, False)
    with pytest.raises(ConfigError, match="outline_prob: the anomaly probability threshold"):
        load_model_config("E", {"outline_prob": 0.0})
