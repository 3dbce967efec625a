"""calibration/int8.py and calibration/twin.py on the smoke-trained DFM setup (``smoke_model``)."""

from __future__ import annotations

import json
import math

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper

from calibration.int8 import Int8Options, exclusion_nodes, quantize_int8
from calibration.twin import DFM_OP, dfm_nodes, standard_twin
from edge.errors import ConfigError, InputError
from edge.runtime import OrtRunner, read_model_header


@pytest.fixture(scope="module")
def custom(smoke_model):
    return onnx.load(str(smoke_model.onnx))


@pytest.fixture(scope="module")
def int8_custom(smoke_model, tmp_path_factory):
    """The default INT8 job on the smoke model: custom form, report on the held-out test
    scenes (those of ``smoke_model.onnx_metrics``)."""
    out = tmp_path_factory.mktemp("int8") / "smoke.int8.onnx"
    opts = Int8Options(frames=24, threads=2, latency_iters=2)
    return quantize_int8(smoke_model.onnx, smoke_model.train_dir, out, opts,
                         eval_data=smoke_model.test_dir, checkpoint=smoke_model.checkpoint)


@pytest.fixture(scope="module")
def int8_full_range(int8_custom, smoke_model, tmp_path_factory):
    """An INT8 job with 8-bit weights, where rule 4 applies: the default job itself where
    this CPU's products do not saturate (VNNI, ARM), else one with ``reduce_range=False``."""
    info = json.loads(read_model_header(int8_custom.path).metadata["quantization"])
    if not info["reduce_range"]:
        return int8_custom
    out = tmp_path_factory.mktemp("int8_full") / "smoke.int8.onnx"
    opts = Int8Options(frames=4, threads=2, latency_iters=0, fp16=False, reduce_range=False)
    return quantize_int8(smoke_model.onnx, smoke_model.train_dir, out, opts)


def _feed(runner: OrtRunner, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {s.name: rng.standard_normal(s.shape).astype(np.float32) for s in runner.inputs}


def test_twin_is_standard_and_computes_the_same_logits(custom, smoke_model, tmp_path):
    twin = standard_twin(custom)
    assert not dfm_nodes(twin.model) and len(twin.replaced) == len(dfm_nodes(custom)) > 0
    assert all(o.domain != "dfm" for o in twin.model.opset_import)
    onnx.checker.check_model(twin.model, full_check=True)
    kept = {n.name for n in custom.graph.node if n.op_type != DFM_OP}
    assert kept <= {n.name for n in twin.model.graph.node}       # names carried over
    path = tmp_path / "twin.onnx"
    onnx.save(twin.model, str(path))
    assert not read_model_header(path).uses_dfm_domain
    ref, got = OrtRunner(smoke_model.onnx), OrtRunner(path)
    for seed in (0, 1):
        feed = _feed(ref, seed)
        a, b = ref.infer(feed)["logits"], got.infer(feed)["logits"]
        assert np.max(np.abs(a - b)) <= 1e-4 * max(1.0, float(np.max(np.abs(a))))


def test_custom_form_keeps_dfm_nodes_between_qdq(int8_custom):
    """The custom form's dfm nodes, each one QLinearDynamicChannelwiseConv (rule 8, the
    cpu target's default): X the quantised F_r (a QuantizeLinear's output), its scale and
    zero point those of that Q; W the float kernels; its 8-bit output reshaped, never
    read as float."""
    model = onnx.load(str(int8_custom.path))
    ops = [n.op_type for n in model.graph.node]
    assert ops.count("QuantizeLinear") > 20 and ops.count("DequantizeLinear") > 20
    assert dfm_nodes(model) == []
    dfm = [n for n in model.graph.node if n.op_type == "QLinearDynamicChannelwiseConv"]
    assert len(dfm) == 5                                  # setup E: all five fusion points
    producer = {o: n for n in model.graph.node for o in n.output}
    users: dict[str, list] = {}
    for n in model.graph.node:
        for i in n.input:
            users.setdefault(i, []).append(n)
    meta = read_model_header(int8_custom.path).metadata
    info = json.loads(meta["quantization"])
    float_nodes = set(info["float_nodes"])
    assert info["cpu_speedups"]["qlinear_dfm"] == [n.name for n in dfm]
    for node in dfm:
        x, w = producer[node.input[0]], producer[node.input[3]]
        assert x.op_type == "QuantizeLinear" and list(x.input[1:3]) == list(node.input[1:3])
        # the kernels W come from the generator's last conv, kept float (CPU rule), whose
        # own input is dequantised, or float where the automatic exclusion kept the whole
        # generator float (which level it picks depends on the trained weights)
        assert w.op_type == "Conv" and w.name in float_nodes
        feeder = producer[w.input[0]]
        assert feeder.op_type == "DequantizeLinear" or (
            "generators" in info["exclusion"] and feeder.name in float_nodes)
        # the 8-bit output is reshaped (W2 F'), then dequantised for the MatMul
        assert {u.op_type for u in users[node.output[0]]} == {"Reshape"}
        reshaped = users[node.output[0]][0].output[0]
        assert {u.op_type for u in users[reshaped]} == {"DequantizeLinear"}
    assert meta["precision"] == "int8" and meta["form"] == "custom"
    assert info["method"] == "minmax" and info["calibrated_on"] == "standard-op twin"
    # rule 5: each DFM's output BN folded into its bank, so none is left between DQ and Q
    assert len(info["cpu_speedups"]["folded_norms"]) == 5
    assert not any(n.op_type == "BatchNormalization" and n.name in
                   info["cpu_speedups"]["folded_norms"] for n in model.graph.node)
    assert int8_custom.form == "custom"


def test_upsampling_runs_as_one_uint8_block_copy_in_ort(int8_custom, custom):
    """calibration.rewrites rule 1 as ORT runs it: the optimised graph has no DepthToSpace,
    and of each upsampling's three Transposes only the block copy is left (the layout
    ones cancelled against those around the NHWC QLinearConv nodes)."""
    from edge.profile.node_profile import optimised_graph

    ops = list(optimised_graph(int8_custom.path, None).node)
    upsampling = sum(n.op_type == "ConvTranspose" for n in custom.graph.node)
    shuffles = [n for n in ops if n.op_type == "Transpose" and list(n.attribute[0].ints)
                == [0, 1, 3, 2, 4, 5]]
    assert upsampling == 10 and len(shuffles) == upsampling
    assert not any(n.op_type in ("DepthToSpace", "ConvTranspose") for n in ops)
    assert not any(n.name.endswith(("/to_nhwc", "/to_nchw")) for n in ops)


def test_router_means_run_as_integer_pools_in_ort(int8_custom):
    """calibration.rewrites rule 6 as ORT runs it: each DFM router's spatial mean is a
    QLinearGlobalAveragePool, no float ReduceMean (behind a DequantizeLinear) is left."""
    from edge.profile.node_profile import optimised_graph

    info = json.loads(read_model_header(int8_custom.path).metadata["quantization"])
    assert len(info["cpu_speedups"]["global_pools"]) == 5
    ops = [n.op_type for n in optimised_graph(int8_custom.path, None).node]
    assert ops.count("QLinearGlobalAveragePool") == 5 and "ReduceMean" not in ops


def _matmul_zero_point_types(graph: onnx.GraphProto, b_index: int) -> list[tuple[int, int]]:
    """(A, B) zero-point dtypes of every (QLinear)MatMul and QLinearMixture: from the
    DequantizeLinear nodes feeding a QDQ MatMul (``b_index`` 1) or the QLinearMatMul's own
    inputs (``b_index`` 5)."""
    inits = {i.name: i.data_type for i in graph.initializer}
    producer = {o: n for n in graph.node for o in n.output}
    out = []
    for n in graph.node:
        if n.op_type == "MatMul":
            a, b = (producer[i] for i in n.input)
            out.append((inits[a.input[2]], inits[b.input[2]]))
        elif n.op_type == "QLinearMatMul":
            out.append((inits[n.input[2]], inits[n.input[b_index]]))
        elif n.op_type == "QLinearMixture":      # rule 9's node: QLinearMatMul's inputs
            out.append((inits[n.input[2]], inits[n.input[5]]))
    return out


def test_matmul_right_operands_are_int8_and_stay_int8_in_ort(int8_full_range, tmp_path):
    """calibration.rewrites rule 4: every MatMul of the DFMs (alpha K and W2 F') gets a
    uint8 left and an int8 right operand, the model asks ORT to keep int8 activations,
    and with that the session's QLinearMatMul nodes are uint8 x int8 (without it ORT's
    x86 optimiser turns the int8 activation operands back into uint8)."""
    from edge.runtime.session import MODEL_SESSION_CONFIG, create_session

    u8, s8 = TensorProto.UINT8, TensorProto.INT8
    qdq = _matmul_zero_point_types(onnx.load(str(int8_full_range.path)).graph, 1)
    assert len(qdq) == 10 and set(qdq) == {(u8, s8)}          # 2 per fusion point
    meta = read_model_header(int8_full_range.path).metadata
    assert json.loads(meta[MODEL_SESSION_CONFIG]) == {"session.qdqisint8allowed": "1"}
    assert create_session(int8_full_range.path).get_session_options().get_session_config_entry(
        "session.qdqisint8allowed") == "1"
    # rule 8's node writes F' as int8 itself and rule 9's reads the bank's int8 values: no
    # Q / DQ pair is left on a right operand for ORT's x86 optimiser to turn into uint8,
    # with the flag or without it (the flag's effect without rules 8 and 9:
    # test_dfm_nodes_run_on_the_quantised_tensors_to_the_same_logits)
    assert _session_matmul_kinds(int8_full_range.path, tmp_path) == {
        "0": [(u8, s8)] * 10, "1": [(u8, s8)] * 10}


def _session_matmul_kinds(path, tmp_path) -> dict[str, list[tuple[int, int]]]:
    """``session.qdqisint8allowed`` flag -> the (A, B) zero-point types of the QLinearMatMul
    nodes of ORT's optimised graph of ``path`` (sorted)."""
    import onnxruntime as ort

    from edge._kernels import kernels

    kinds = {}
    for flag in ("0", "1"):
        so = ort.SessionOptions()
        so.log_severity_level = 3
        so.add_session_config_entry("session.qdqisint8allowed", flag)
        so.optimized_model_filepath = str(tmp_path / f"{path.stem}.opt{flag}.onnx")
        so.register_custom_ops_library(str(kernels.custom_op_library()))
        ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        kinds[flag] = sorted(_matmul_zero_point_types(
            onnx.load(so.optimized_model_filepath).graph, 5))
    return kinds


def test_wide_filters_are_split_after_quantisation_to_the_same_logits(smoke_model, tmp_path,
                                                                      monkeypatch):
    """calibration.rewrites rule 7 in the job: with the limit below the smoke model's
    widest int8 filters (3x3, 128 -> 128: 147,456 bytes) each of them is split in two
    after quantisation, listed in the metadata, run by ORT as QLinearConv chunks and a
    QLinearConcat, and the logits equal those of the same job without the rule."""
    from edge.profile.node_profile import optimised_graph

    opts = dict(frames=4, eval_frames=1, threads=2, latency_iters=0, fp16=False)
    whole = quantize_int8(smoke_model.onnx, smoke_model.train_dir, tmp_path / "whole.onnx",
                          Int8Options(**opts, split_filters=False))
    monkeypatch.setattr("calibration.rewrites.WIDE_FILTER_BYTES", 100_000)
    split = quantize_int8(smoke_model.onnx, smoke_model.train_dir, tmp_path / "split.onnx",
                          Int8Options(**opts))
    info, plain = (json.loads(read_model_header(r.path).metadata["quantization"])
                   for r in (split, whole))
    assert "split_filters" not in plain["cpu_speedups"]
    wide = {n.name for n in onnx.load(str(whole.path)).graph.node if n.op_type == "Conv"
            and n.name in info["cpu_speedups"]["split_filters"]}
    assert len(wide) >= 4 and info["cpu_speedups"]["split_filters"] == dict.fromkeys(wide, 2)
    ops = [n.op_type for n in optimised_graph(split.path, None).node]
    assert ops.count("QLinearConcat") == len(wide)
    assert ops.count("QLinearConv") == len(wide) + [
        n.op_type for n in optimised_graph(whole.path, None).node].count("QLinearConv")
    a, b = OrtRunner(whole.path), OrtRunner(split.path)
    feed = _feed(a, 3)
    assert np.array_equal(a.infer(feed)["logits"], b.infer(feed)["logits"])


def test_dfm_nodes_run_on_the_quantised_tensors_to_the_same_logits(smoke_model, custom,
                                                                  tmp_path):
    """calibration.rewrites rules 8 and 9 in the job: with 8-bit weights (rule 4 then makes
    each F' int8) every dfm node becomes a QLinearDynamicChannelwiseConv reading F_r's uint8
    values and writing F''s int8 ones, and each DFM's alpha x bank a QLinearMixture, both
    listed in the metadata; ORT runs no float dfm node, and the logits equal those of the
    same job without the rules, where F' is quantised by a QuantizeLinear again, which ORT's
    x86 optimiser turns into uint8 unless the model's ``session.qdqisint8allowed`` keeps it
    int8 (rule 4's flag), and alpha x bank is ORT's QLinearMatMul (exact here even where
    its AVX2 kernel sums pairs in int16: the softmax's alphas sum to about 255 steps, so a
    pair with the int8 bank stays within 256 * 127)."""
    from edge.profile.node_profile import optimised_graph

    opts = dict(frames=4, eval_frames=1, threads=2, latency_iters=0, fp16=False,
                reduce_range=False)
    fused = quantize_int8(smoke_model.onnx, smoke_model.train_dir, tmp_path / "fused.onnx",
                          Int8Options(**opts))
    plain = quantize_int8(smoke_model.onnx, smoke_model.train_dir, tmp_path / "plain.onnx",
                          Int8Options(**opts, qlinear_dfm=False, qlinear_mixture=False))
    names = [n.name for n in dfm_nodes(custom)]
    info, off = (json.loads(read_model_header(r.path).metadata["quantization"])
                 for r in (fused, plain))
    assert len(names) >= 2 and info["cpu_speedups"]["qlinear_dfm"] == names
    assert "qlinear_dfm" not in off["cpu_speedups"] and "qlinear_mixture" not in off[
        "cpu_speedups"]
    graph = onnx.load(str(fused.path)).graph
    inits = {i.name: i for i in graph.initializer}
    nodes = [n for n in graph.node if n.op_type == "QLinearDynamicChannelwiseConv"]
    assert [n.name for n in nodes] == names
    assert {(inits[n.input[2]].data_type, inits[n.input[5]].data_type) for n in nodes} == {
        (TensorProto.UINT8, TensorProto.INT8)}
    ops = [n.op_type for n in optimised_graph(fused.path, None).node]
    assert ops.count("QLinearDynamicChannelwiseConv") == len(names) and DFM_OP not in ops
    # the banks quantised per tensor (those reshaped in the graph); one the exporter folded
    # into an (M, C*C) initializer is quantised as a weight, per column, and stays
    mixtures = [n for n in graph.node if n.op_type == "QLinearMixture"]
    assert 2 <= len(mixtures) == ops.count("QLinearMixture")
    assert info["cpu_speedups"]["qlinear_mixture"] == [n.name for n in mixtures]
    assert {(inits[n.input[2]].data_type, inits[n.input[5]].data_type) for n in mixtures} == {
        (TensorProto.UINT8, TensorProto.INT8)}            # alpha uint8, the bank int8 (rule 4)
    assert ops.count("QLinearMatMul") == 2 * len(names) - len(mixtures)
    assert [n.op_type for n in optimised_graph(plain.path, None).node].count(DFM_OP) == len(names)
    u8, s8 = TensorProto.UINT8, TensorProto.INT8
    assert _session_matmul_kinds(plain.path, tmp_path) == {
        "0": [(u8, u8)] * len(names) + [(u8, s8)] * len(names), "1": [(u8, s8)] * 2 * len(names)}
    a, b = OrtRunner(plain.path), OrtRunner(fused.path)
    feed = _feed(a, 4)
    assert np.array_equal(a.infer(feed)["logits"], b.infer(feed)["logits"])


def test_calibration_table_names_graph_tensors_with_positive_ranges(int8_custom, custom):
    table = int8_custom.table
    assert {p.name for p in table.values()} == {
        "smoke.int8.calibration.json", "smoke.int8.calibration.flatbuffers",
        "smoke.int8.calibration.cache"}
    lines = table["cache"].read_text().splitlines()
    ranges = dict(line.rsplit(" ", 1) for line in lines)
    values = np.array([float(v) for v in ranges.values()])
    assert len(ranges) > 100 and np.all(np.isfinite(values)) and np.all(values > 0)
    fp32_tensors = {i.name for i in custom.graph.input} | {
        o for n in custom.graph.node for o in n.output}
    # the table names tensors of the float graph the TensorRT EP runs ...
    assert set(ranges) <= fp32_tensors
    assert {"rgb", "second", "logits"} <= set(ranges)
    # ... and covers what the INT8 graph quantises (except the tensors of its own rewrites:
    # the shuffled phases and the renamed graph output)
    int8 = onnx.load(str(int8_custom.path))
    quantised = {n.input[0] for n in int8.graph.node if n.op_type == "QuantizeLinear"}
    assert all("/phases" in t or t.endswith("_QuantizeLinear_Input")
               for t in quantised - set(ranges))
    assert set(json.loads(table["json"].read_text())) == set(ranges)
    assert table["flatbuffers"].stat().st_size > 0


def test_int8_keeps_the_accuracy_and_reports_all_precisions(int8_custom, smoke_model):
    report = int8_custom.report
    rows = {r["precision"]: r for r in report["rows"]}
    assert set(rows) == {"fp32", "fp16", "int8"}
    assert rows["fp32"]["miou"] == pytest.approx(smoke_model.onnx_metrics["miou"], abs=1e-6)
    # measured: the smoke model 66.30 -> 66.38 (percentile 66.20, entropy 66.09); the INT8
    # loss depends on the trained weights (another width-16 build lost 1.08, the full-width
    # one 0.03)
    assert rows["int8"]["miou"] >= rows["fp32"]["miou"] - 1.0
    assert abs(rows["fp16"]["miou"] - rows["fp32"]["miou"]) < 0.5
    assert report["frames"] == 48 and report["calibration_frames"] == 24
    assert all(r["latency_ms"]["runs"] == 2 for r in rows.values())
    assert rows["int8"]["file_mb"] < rows["fp32"]["file_mb"] / 2
    saved = json.loads(int8_custom.report_path.read_text())
    assert saved["rows"] == json.loads(json.dumps(report["rows"]))
    md = int8_custom.markdown_path.read_text()
    assert "| int8 |" in md and "| fp16 |" in md
    options = json.loads(int8_custom.options_path.read_text())
    assert options["options"]["frames"] == 24 and len(options["calibration_frames"]) == 24
    assert 0.9 < int8_custom.agreement <= 1.0


def test_standard_form_and_float_islands(smoke_model, custom, tmp_path):
    keywords = ("first", "last", "generators")
    out = tmp_path / "std.int8.onnx"
    res = quantize_int8(smoke_model.onnx, smoke_model.train_dir, out,
                        Int8Options(frames=4, eval_frames=2, form="standard", exclude=keywords,
                                    method="percentile", fp16=False, latency_iters=0))
    model = onnx.load(str(out))
    assert not dfm_nodes(model) and res.form == "standard"
    assert not read_model_header(out).uses_dfm_domain
    nodes = {n.name: n for n in model.graph.node}
    inits = {i.name: i for i in model.graph.initializer}
    info = json.loads(read_model_header(out).metadata["quantization"])
    float_nodes = set(info["float_nodes"])
    assert set(res.excluded) <= float_nodes and info["exclusion"] == list(keywords)
    assert info["method"] == "percentile"
    assert set(exclusion_nodes(custom, ["first"])) <= set(res.excluded)
    assert set(exclusion_nodes(custom, ["generators"])) <= float_nodes
    assert any(n.endswith("/phase_conv") for n in res.excluded)   # "last", rewritten
    for name in float_nodes & set(nodes):                   # float islands keep float weights
        node = nodes[name]
        if node.op_type in ("Conv", "ConvTranspose"):
            assert inits[node.input[1]].data_type == TensorProto.FLOAT
    assert res.report["rows"][-1]["precision"] == "int8"
    assert res.report["fp16_skipped"].startswith("not requested")
    # rule 2: the second stream's MaxPool after its float first convolution stays float
    # and reads the float Relu output, no DequantizeLinear (ORT drops a DQ -> MaxPool -> Q
    # of one scale, which minmax ranges give, and runs the pool on uint8 in NCHW)
    producer = {o: n for n in model.graph.node for o in n.output}
    pools = [n for n in model.graph.node if n.op_type == "MaxPool" and n.name in float_nodes]
    assert any(producer[p.input[0]].op_type == "Relu" and producer[
        producer[p.input[0]].input[0]].name in exclusion_nodes(custom, ["first"]) for p in pools)


def test_exclusion_keywords(custom):
    first = exclusion_nodes(custom, ["first"])
    assert len(first) == 2                                 # the two encoders' conv1
    inputs = {"rgb", "second"}
    nodes = {n.name: n for n in custom.graph.node}
    assert all(set(nodes[n].input) & inputs for n in first)
    last = exclusion_nodes(custom, ["last"])
    assert last and all(nodes[n].op_type in ("Conv", "ConvTranspose") for n in last)
    generators = exclusion_nodes(custom, ["generators"])
    assert any(nodes[n].op_type == "Conv" for n in generators)
    cone = set(generators) | {n.name for n in dfm_nodes(custom)}
    for name in generators:                                 # every output stays in the cone
        for out in nodes[name].output:
            assert all(u.name in cone for u in custom.graph.node if out in u.input)
    with pytest.raises(ConfigError, match="neither a keyword"):
        exclusion_nodes(custom, ["conv_that_does_not_exist"])


def test_user_errors(smoke_model, tmp_path):
    graph = helper.make_graph([helper.make_node("Relu", ["x"], ["y"])], "g",
                              [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3])],
                              [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 3])])
    foreign = tmp_path / "foreign.onnx"
    onnx.save(helper.make_model(graph), str(foreign))
    with pytest.raises(InputError, match=r"has inputs \['x'\]; .* inputs 'rgb' and 'second'"):
        quantize_int8(foreign, smoke_model.val_dir, tmp_path / "o.onnx")
    with pytest.raises(InputError, match="does not exist"):
        quantize_int8(tmp_path / "missing.onnx", smoke_model.val_dir, tmp_path / "o.onnx")
    empty = tmp_path / "empty"
    (empty / "rgb").mkdir(parents=True)
    (empty / "depth_u16").mkdir()
    with pytest.raises(InputError, match="no frames"):
        quantize_int8(smoke_model.onnx, empty, tmp_path / "o.onnx")
    with pytest.raises(ConfigError, match="must end in .onnx"):
        quantize_int8(smoke_model.onnx, smoke_model.val_dir, tmp_path / "o.bin")
    with pytest.raises(ConfigError, match="--method"):
        Int8Options(method="kl")
    assert not list(tmp_path.glob("o.*")) and not list(tmp_path.glob(".o.*"))
    assert math.isfinite(Int8Options().percentile)


def test_tensorrt_target_has_only_int8_zero_points_of_0_and_passes_check_trt(
        tiny_exports, tmp_path):
    """--target tensorrt on the tiny custom-form export (random weights; fast): every Q/DQ
    zero point an int8 0, no int32 bias DQ, the dfm nodes float with TensorRT plugin
    attributes, check-trt clean against 10.3 and 10.15, the table beside it."""
    from export.tensorrt_check import check_tensorrt
    from tests.helpers.training_data import write_tiny_dataset

    data = write_tiny_dataset(tmp_path / "data", 5, seed=3)
    out = tmp_path / "tiny.int8.onnx"
    opts = Int8Options(target="tensorrt", frames=3, exclude=(), fp16=False, latency_iters=0)
    assert (opts.activation_type, opts.symmetric_activations, opts.cpu_speedups) == \
        ("int8", True, False)
    res = quantize_int8(tiny_exports["custom"].path, data, out, opts)
    model = onnx.load(str(out))
    inits = {t.name: t for t in model.graph.initializer}
    qdq = [n for n in model.graph.node if n.op_type in ("QuantizeLinear", "DequantizeLinear")]
    assert len(qdq) > 100
    for node in qdq:
        zp = inits[node.input[2]]
        assert zp.data_type == TensorProto.INT8, node.name
        assert not np.any(onnx.numpy_helper.to_array(zp)), node.name
    producers = {o: n for n in model.graph.node for o in n.output}
    for node in qdq:
        if node.op_type == "DequantizeLinear" and node.input[0] in inits:
            assert inits[node.input[0]].data_type == TensorProto.INT8   # no int32 biases
    dfm = dfm_nodes(model)
    assert len(dfm) == len(dfm_nodes(onnx.load(str(tiny_exports["custom"].path))))
    for node in dfm:
        assert {"plugin_version", "plugin_namespace"} <= {a.name for a in node.attribute}
        assert all(producers[i].op_type != "QuantizeLinear" for i in node.input)  # float in
    for version in ("10.3", "10.15"):
        assert check_tensorrt(out, trt_version=version).ok
    assert res.form == "tensorrt" and res.tensorrt_check["ok"]
    assert res.tensorrt_check["zero_points"] == len(qdq)
    assert read_model_header(out).uses_dfm_domain and res.table["cache"].is_file()
    assert res.agreement > 0.9
    # the cpu target keeps today's defaults; tensorrt refuses asymmetric activations
    from edge.profile.environment import int8_pairs_saturate

    assert Int8Options().reduce_range is int8_pairs_saturate()
    cpu = Int8Options()
    assert (cpu.target, cpu.activation_type, cpu.symmetric_activations, cpu.cpu_speedups) == \
        ("cpu", "uint8", False, True)
    with pytest.raises(ConfigError, match="--target tensorrt needs int8 symmetric"):
        Int8Options(target="tensorrt", activation_type="uint8")


def test_reduce_range_defaults_to_the_cpus_saturation(monkeypatch):
    """7-bit weights by default exactly where uint8 x int8 products can saturate (x86
    without VNNI); never for TensorRT; an explicit choice stands."""
    import edge.profile.environment as env

    assert env.int8_pairs_saturate("x86_64", ["avx2"])
    assert not env.int8_pairs_saturate("x86_64", ["avx2", "avx512f", "avx512_vnni"])
    assert not env.int8_pairs_saturate("x86_64", ["avx2", "avx_vnni"])
    assert not env.int8_pairs_saturate("aarch64", [])
    assert not env.int8_pairs_saturate("x86_64", [])          # flags unknown (not Linux)
    for saturates in (True, False):
        monkeypatch.setattr(env, "int8_pairs_saturate", lambda s=saturates: s)
        assert Int8Options().reduce_range is saturates
        assert Int8Options(reduce_range=not saturates).reduce_range is (not saturates)
        assert Int8Options(target="tensorrt").reduce_range is False


def test_session_warns_where_8bit_weights_can_saturate(int8_full_range, monkeypatch, caplog):
    """An INT8 model with 8-bit weights on a CPU without VNNI gets one warning naming the
    fix; on a CPU whose products do not saturate, none."""
    import logging

    import edge.profile.environment as env
    from edge.runtime.session import create_session

    for saturates in (True, False):
        monkeypatch.setattr(env, "int8_pairs_saturate", lambda s=saturates: s)
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="edge.runtime.session"):
            create_session(int8_full_range.path, providers=["cpu"])
        warned = [r.getMessage() for r in caplog.records if "can saturate" in r.getMessage()]
        assert len(warned) == int(saturates)
        assert all("--reduce-range" in w for w in warned)
