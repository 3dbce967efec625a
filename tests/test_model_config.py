"""Config loading, overrides and validation (edge/model_config.py, edge/overrides.py)."""

from __future__ import annotations

import pytest

from edge.errors import ConfigError
from edge.model_config import SETUP_NAMES, ModelConfig, load_model_config, resolved_second_norm
from edge.overrides import apply_overrides, parse_set_args


def test_every_named_setup_loads_with_the_paper_structure():
    cfgs = {name: load_model_config(name) for name in SETUP_NAMES}
    assert [cfgs[s].fusion for s in "ABCDEFG"] == \
        ["add", "concat", "dfm", "dfm", "dfm", "depth_aware", "add"]
    assert cfgs["C"].fusion_points == (1,) and cfgs["D"].fusion_points == (5,)
    assert cfgs["E"].fusion_points == (1, 2, 3, 4, 5)
    assert cfgs["G"].depth == 101 and all(cfgs[s].depth == 50 for s in "ABCDEF")
    assert cfgs["fusenet"].family == cfgs["dfm-fusenet"].family == "fusenet"
    assert load_model_config("e") == cfgs["E"]  # case-insensitive letters


def test_set_args_parse_yaml_scalars_and_lists():
    assert parse_set_args(["depth=18", "fusion_points=[1,5]", "da_pool=false",
                           "setup=my run"]) == \
        {"depth": 18, "fusion_points": [1, 5], "da_pool": False, "setup": "my run"}
    with pytest.raises(ConfigError, match="expected key=value"):
        parse_set_args(["depth"])


def test_overrides_apply_in_order_file_then_set(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("setup: E\ndepth: 34\ninput_height: 256\n")
    cfg = load_model_config(path, {"depth": 18})
    assert (cfg.fusion, cfg.depth, cfg.input_height) == ("dfm", 18, 256)


@pytest.mark.parametrize("overrides,match", [
    ({"dept": 18}, "unknown config key 'dept'.*did you mean 'depth'"),
    ({"depth": "eighteen"}, "depth: expected an integer, got 'eighteen'"),
    ({"depth": 20}, "depth: 20 is not a ResNet depth"),
    ({"input_height": 300}, "input_height: 300 is not a positive multiple of 32.*288 or 320"),
    ({"width": 12}, "width: 12 is not a positive multiple of 8"),
    ({"fusion": "mul"}, "fusion: unknown fusion 'mul'"),
    ({"fusion_points": [0, 6]}, "fusion_points"),
    ({"da_pool": "yes"}, "da_pool: expected true or false"),
    ({"second_modality": "lidar"}, "second_modality: unknown modality 'lidar'"),
    ({"second_channels": 3}, "second_channels: 'tdisp' has 1 channel"),
    ({"dfm_kernel_size": 4}, "dfm_kernel_size: must be odd"),
    ({"class_names": ["a", "b"]}, "class_names: 2 names for num_classes=3"),
])
def test_bad_values_name_the_key(overrides, match):
    with pytest.raises(ConfigError, match=match):
        load_model_config("A", overrides)


def test_unknown_setup_and_unreadable_files(tmp_path):
    with pytest.raises(ConfigError, match="unknown setup 'H'"):
        load_model_config("H")
    with pytest.raises(ConfigError, match="cannot read config file"):
        load_model_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("depth: [1,\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_model_config(bad)
    listy = tmp_path / "list.yaml"
    listy.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="must hold a mapping"):
        load_model_config(listy)


def test_fusenet_requires_vgg16_depth():
    with pytest.raises(ConfigError, match="depth must be 16"):
        load_model_config("fusenet", {"depth": 50})
    with pytest.raises(ConfigError, match="width: FuseNet"):
        load_model_config("fusenet", {"width": 32})


def test_width_scales_the_fusion_channels_and_the_groups_must_divide_them():
    from edge.model_config import backbone_name, fusion_channels

    assert fusion_channels("rtfnet", 18) == (64, 64, 128, 256, 512)
    assert fusion_channels("rtfnet", 18, 16) == (16, 16, 32, 64, 128)
    assert fusion_channels("rtfnet", 50, 32) == (32, 128, 256, 512, 1024)
    cfg = load_model_config("E", {"depth": 18, "width": 16})
    assert backbone_name(cfg) == "RTFNet18-w16"
    assert backbone_name(load_model_config("E")) == "RTFNet50"
    with pytest.raises(ConfigError, match="dfm_groups: 32 does not divide.*16"):
        load_model_config("E", {"depth": 18, "width": 16, "dfm_groups": 32})


def test_apply_overrides_leaves_the_original_untouched():
    base = ModelConfig()
    changed = apply_overrides(base, {"depth": 18})
    assert base.depth == 50 and changed.depth == 18


def test_second_norm_defaults_come_from_the_modality_table():
    import kernels

    cfg = load_model_config("A")
    mean, std = resolved_second_norm(cfg)
    want_mean, want_std = kernels.MODALITY_DEFAULT_NORM["tdisp"]
    assert len(mean) == len(std) == 1 and all(s > 0 for s in std)
    assert mean[0] == pytest.approx(float(want_mean if not hasattr(want_mean, "__len__")
                                          else want_mean[0]))
    custom = load_model_config("A", {"second_mean": [1.0], "second_std": [2.0]})
    assert resolved_second_norm(custom) == ((1.0,), (2.0,))


def test_one_depth_override_applies_to_every_rtfnet_setup_and_skips_fusenet():
    from edge.model_config import setup_overrides

    common = {"depth": 50, "width": 16}
    assert setup_overrides("E", common, input_height=64) == {"depth": 50, "width": 16,
                                                             "input_height": 64}
    assert setup_overrides("fusenet", common, input_height=64) == {"width": 16,
                                                                   "input_height": 64}
    assert load_model_config("dfm-fusenet", setup_overrides("dfm-fusenet", {"depth": 50})) \
        .depth == 16
    assert common == {"depth": 50, "width": 16}                    # the caller's dict untouched
    with pytest.raises(ConfigError, match="setup"):
        setup_overrides("Z", common)
