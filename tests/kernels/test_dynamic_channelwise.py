"""The torch op torch.ops.dfm.dynamic_channelwise_conv against independent references."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch

import kernels
from tests.helpers.dcconv_reference import (
    dynamic_channelwise_conv_ref,
    dynamic_channelwise_conv_unfold,
)

CASES = [  # (N, C, H, W, K, dilation, G)
    (2, 6, 7, 9, 3, 1, 6),
    (1, 6, 7, 9, 3, 1, 1),
    (2, 8, 6, 5, 3, 2, 4),
    (1, 4, 9, 8, 5, 1, 2),
    (1, 4, 5, 5, 5, 2, 4),
    (1, 3, 4, 4, 1, 1, 3),
    (1, 4, 2, 3, 3, 3, 4),  # image smaller than the padding
]


def _inputs(n, c, h, w, k, g, dtype=torch.float64, seed=0):
    gen = torch.Generator().manual_seed(seed)
    return (torch.randn(n, c, h, w, generator=gen, dtype=dtype),
            torch.randn(n, g * k * k, h, w, generator=gen, dtype=dtype))


@pytest.mark.parametrize("n,c,h,w,k,d,g", CASES)
def test_matches_unfold_and_numpy_references_in_float64(n, c, h, w, k, d, g):
    x, wt = _inputs(n, c, h, w, k, g)
    out = kernels.dynamic_channelwise_conv(x, wt, k, d)
    assert out.shape == x.shape and out.dtype == torch.float64
    assert (out - dynamic_channelwise_conv_unfold(x, wt, k, d)).abs().max().item() <= 1e-10
    ref = dynamic_channelwise_conv_ref(x.numpy(), wt.numpy(), k, d)
    assert np.abs(out.numpy() - ref).max() <= 1e-10


def test_is_registered_under_the_dfm_namespace():
    x, wt = _inputs(1, 4, 5, 6, 3, 2)
    direct = torch.ops.dfm.dynamic_channelwise_conv(x, wt, 3, 1)
    assert torch.equal(direct, kernels.dynamic_channelwise_conv(x, wt))


@pytest.mark.parametrize("n,c,h,w,k,d,g", [CASES[0], CASES[2], CASES[3], CASES[6]])
def test_gradcheck(n, c, h, w, k, d, g):
    x, wt = _inputs(n, c, h, w, k, g, seed=1)
    x.requires_grad_(True)
    wt.requires_grad_(True)
    assert torch.autograd.gradcheck(
        lambda a, b: kernels.dynamic_channelwise_conv(a, b, k, d), (x, wt))


def test_gradients_equal_unfold_autograd_in_float32():
    x, wt = _inputs(2, 8, 10, 12, 3, 4, dtype=torch.float32, seed=2)
    g_out = torch.randn(2, 8, 10, 12)
    grads = []
    for fn in (kernels.dynamic_channelwise_conv, dynamic_channelwise_conv_unfold):
        a, b = x.clone().requires_grad_(True), wt.clone().requires_grad_(True)
        (fn(a, b, 3, 2) * g_out).sum().backward()
        grads.append((a.grad, b.grad))
    torch.testing.assert_close(grads[0][0], grads[1][0], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(grads[0][1], grads[1][1], rtol=1e-5, atol=1e-5)


def test_torch_export_and_compile_keep_the_op():
    class Net(torch.nn.Module):
        def forward(self, x, w):
            return kernels.dynamic_channelwise_conv(x, w, 3, 1) * 2

    x, wt = _inputs(1, 4, 6, 7, 3, 2, dtype=torch.float32)
    ep = torch.export.export(Net(), (x, wt))
    targets = {str(n.target) for n in ep.graph.nodes if n.op == "call_function"}
    assert "dfm.dynamic_channelwise_conv.default" in targets
    torch.testing.assert_close(ep.module()(x, wt), Net()(x, wt))
    compiled = torch.compile(Net(), backend="aot_eager", fullgraph=True)
    a = x.clone().requires_grad_(True)
    compiled(a, wt).sum().backward()
    b = x.clone().requires_grad_(True)
    Net()(b, wt).sum().backward()
    torch.testing.assert_close(a.grad, b.grad)


@pytest.mark.parametrize("x_shape,w_shape,k,d,match", [
    ((1, 6, 5, 5), (1, 4 * 9, 5, 5), 3, 1, "not divisible"),
    ((1, 6, 5, 5), (1, 10, 5, 5), 3, 1, "multiple of kernel_size"),
    ((1, 6, 5, 5), (1, 6 * 9, 5, 4), 3, 1, "must match"),
    ((2, 6, 5, 5), (1, 6 * 9, 5, 5), 3, 1, "must match"),
    ((1, 6, 5, 5), (1, 6 * 4, 5, 5), 2, 1, "odd"),
    ((1, 6, 5, 5), (1, 6 * 9, 5, 5), 3, 0, "dilation"),
    ((6, 5, 5), (6 * 9, 5, 5), 3, 1, "4-D"),
])
def test_bad_shapes_and_attributes_name_the_problem(x_shape, w_shape, k, d, match):
    with pytest.raises(ValueError, match=match):
        kernels.dynamic_channelwise_conv(torch.zeros(x_shape), torch.zeros(w_shape), k, d)


def test_dtype_mismatch_is_a_type_error():
    with pytest.raises(TypeError, match="dtype"):
        kernels.dynamic_channelwise_conv(torch.zeros(1, 2, 3, 3),
                                         torch.zeros(1, 18, 3, 3, dtype=torch.float64))


def test_importing_kernels_does_not_import_torch_or_numba():
    code = ("import sys, kernels; assert kernels.__dfm_edge__; "
            "bad = [m for m in ('torch', 'numba') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)
