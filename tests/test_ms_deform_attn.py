import pytest
import torch

from hyp2former.modeling.pixel_decoder.ms_deform_attn import (
    MSDeformAttn,
    available_backends,
    ms_deform_attn_pytorch,
    ms_deform_attn_reference,
)

SHAPES = torch.tensor([[6, 5], [3, 4], [2, 1]])


def _inputs(dtype=torch.float32, b=2, lq=7, heads=3, dh=4, points=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    s = int((SHAPES[:, 0] * SHAPES[:, 1]).sum())
    value = torch.randn(b, s, heads, dh, generator=g, dtype=dtype)
    # Locations partly outside [0, 1] exercise the zero padding.
    loc = torch.rand(b, lq, heads, len(SHAPES), points, 2, generator=g, dtype=dtype) * 1.4 - 0.2
    w = torch.rand(b, lq, heads, len(SHAPES) * points, generator=g, dtype=dtype).softmax(-1)
    return value, loc, w.view(b, lq, heads, len(SHAPES), points)


def test_vectorised_equals_naive_loop():
    value, loc, w = _inputs()
    fast = ms_deform_attn_pytorch(value, SHAPES, loc, w)
    ref = ms_deform_attn_reference(value, SHAPES, loc, w)
    assert fast.shape == (2, 7, 12)
    torch.testing.assert_close(fast, ref, atol=1e-5, rtol=1e-5)


def test_gradcheck_float64():
    value, loc, w = _inputs(torch.float64, b=1, lq=3, heads=2, dh=2, points=2, seed=1)
    value.requires_grad_()
    loc.requires_grad_()
    w.requires_grad_()
    assert torch.autograd.gradcheck(
        lambda v, loc_, a: ms_deform_attn_pytorch(v, SHAPES, loc_, a), (value, loc, w), eps=1e-6, atol=1e-4
    )


def test_mismatched_shapes_rejected():
    value, loc, w = _inputs()
    with pytest.raises(ValueError, match="spatial_shapes"):
        ms_deform_attn_pytorch(value[:, :-1], SHAPES, loc, w)


def test_unknown_backend_names_the_option():
    assert "pytorch" in available_backends()
    with pytest.raises(NotImplementedError, match="DEFORMABLE_ATTENTION_BACKEND"):
        MSDeformAttn(16, 3, 4, 2, backend="cuda_kernel")


def test_module_forward_shape_and_grad():
    m = MSDeformAttn(16, 3, 4, 2)
    s = int((SHAPES[:, 0] * SHAPES[:, 1]).sum())
    q = torch.randn(2, 5, 16)
    ref = torch.rand(2, 5, 3, 2)
    v = torch.randn(2, s, 16, requires_grad=True)
    out = m(q, ref, v, SHAPES)
    assert out.shape == (2, 5, 16)
    out.sum().backward()
    assert v.grad is not None and torch.isfinite(v.grad).all()
