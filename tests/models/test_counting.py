"""MAC / byte counting and the model table."""

from __future__ import annotations

import json

import torch

import kernels
from edge.cli.models import main as models_main
from edge.models import build_model
from edge.models.counting import count_forward
from edge.models.summary import summarise


def test_conv_and_dynamic_op_macs_equal_their_formulas():
    conv = torch.nn.Conv2d(4, 6, 3, padding=1, bias=False)
    c = count_forward(conv, (torch.zeros(1, 4, 10, 12),), parts={}).total
    assert c.macs == 6 * 4 * 9 * 10 * 12

    class Op(torch.nn.Module):
        def forward(self, x, w):
            return kernels.dynamic_channelwise_conv(x, w, 5, 1)

    c = count_forward(Op(), (torch.zeros(2, 4, 7, 8), torch.zeros(2, 2 * 25, 7, 8)), {}).total
    assert c.macs == 2 * 4 * 7 * 8 * 25
    assert c.bytes_read == 4 * (2 * 4 * 7 * 8 + 2 * 50 * 7 * 8)
    assert c.bytes_written == 4 * 2 * 4 * 7 * 8


def test_rtfnet50_costs_match_the_brief():
    """BRIEF §3: A is 99.1 GMAC at 320x480; concat's five 1x1 convs add ~5.3 GMAC."""
    x, s = torch.zeros(1, 3, 320, 480), torch.zeros(1, 1, 320, 480)
    a = count_forward(build_model("A").eval(), (x, s))
    assert abs(a.total.macs / 1e9 - 99.1) < 0.05
    b = count_forward(build_model("B").eval(), (x, s))
    extra = sum(b.parts[f"fusion{p}"].macs for p in range(1, 6))
    assert abs(extra / 1e9 - 5.3) < 0.1


def test_summary_rows_and_json_cli(capsys):
    rows = summarise(["A", "E"], height=64, width=96, overrides={"depth": 18}, latency=False)
    assert [r.setup for r in rows] == ["A", "E"]
    a, e = rows
    assert e.params > a.params and e.macs > a.macs
    part_params = {p.name: p.params for p in e.parts}
    assert sum(part_params.values()) == e.params
    assert part_params["fusion1"] > 0 and {p.name: p.params for p in a.parts}["fusion1"] == 0
    assert models_main(["--setups", "fusenet", "--set", "depth=18", "--height", "32",
                        "--width", "32", "--no-latency", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [d["setup"] for d in data] == ["fusenet"]
    assert data[0]["backbone"] == "FuseNet" and data[0]["macs"] > 0


def test_cli_bad_setup_is_a_one_line_error(capsys):
    assert models_main(["--setups", "Z", "--no-latency"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown setup 'Z'" in err[0]
