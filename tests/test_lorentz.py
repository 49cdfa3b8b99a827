"""Lorentz maths: properties (hypothesis), geoopt as an oracle, extremes, c -> 0."""

import math

import geoopt
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from hyp2former.hyperbolic import lorentz as L

CURVATURES = st.sampled_from([0.1, 0.5, 1.0, 2.0])
settings.register_profile("h2f", deadline=None, max_examples=60)
settings.load_profile("h2f")


def vectors(n=4, scale=3.0):
    return st.lists(st.floats(-scale, scale, allow_nan=False, width=32), min_size=n, max_size=n).map(
        lambda v: torch.tensor(v, dtype=torch.float32)
    )


def full(x, c):
    """(time, space) vector for geoopt (time first, <x,x> = -k with k = 1/c)."""
    return torch.cat([L.time_component(x, c)[..., None], x], -1)


@given(v=vectors(), c=CURVATURES)
def test_exp_map_lands_on_the_manifold(v, c):
    x = L.exp_map0(v.double(), c).double()
    xt = torch.sqrt(1 / c + (x * x).sum())
    inner = (x * x).sum() - xt * xt
    assert inner.item() == pytest.approx(-1 / c, rel=1e-4, abs=1e-4)


@given(v=vectors(), c=CURVATURES)
def test_distance_to_origin_is_the_tangent_norm(v, c):
    x = L.exp_map0(v, c)
    assert L.dist0(x, c).item() == pytest.approx(v.norm().item(), abs=2e-3, rel=1e-3)
    assert L.dist(torch.zeros_like(x), x, c).item() == pytest.approx(v.norm().item(), abs=2e-3, rel=1e-3)


@given(a=vectors(), b=vectors(), c=CURVATURES)
def test_identity_and_symmetry(a, b, c):
    assert L.dist(a, a, c).item() == pytest.approx(0.0, abs=1e-3)
    assert L.dist(a, b, c).item() == pytest.approx(L.dist(b, a, c).item(), rel=1e-5, abs=1e-5)
    assert L.dist(a, b, c).item() >= 0


@given(a=vectors(), b=vectors(), e=vectors(), c=CURVATURES)
def test_triangle_inequality(a, b, e, c):
    ab, be, ae = L.dist(a, b, c), L.dist(b, e, c), L.dist(a, e, c)
    assert ae.item() <= ab.item() + be.item() + 1e-3


@given(a=vectors(), b=vectors(), c=CURVATURES)
def test_stable_distance_equals_the_acosh_formula(a, b, c):
    a, b = a.double(), b.double()
    ref = torch.acosh((-c * L.lorentz_inner(a, b, c).double()).clamp(min=1.0)) / math.sqrt(c)
    assert L.dist(a, b, c).item() == pytest.approx(ref.item(), abs=2e-3, rel=1e-3)


@given(v=vectors(), c=CURVATURES)
def test_log_map_inverts_exp_map(v, c):
    torch.testing.assert_close(L.log_map0(L.exp_map0(v, c), c), v, atol=1e-3, rtol=1e-3)


@pytest.mark.parametrize("c", [0.1, 0.5, 1.0])
def test_matches_geoopt(c):
    torch.manual_seed(0)
    man = geoopt.Lorentz(k=1.0 / c)
    v = torch.randn(50, 6, dtype=torch.float64)
    ours = L.exp_map0(v, c).double()
    theirs = man.expmap0(torch.cat([torch.zeros(50, 1, dtype=torch.float64), v], -1))
    torch.testing.assert_close(full(ours, c), theirs, rtol=1e-4, atol=1e-4)
    a, b = torch.randn(40, 6) * 2, torch.randn(30, 6) * 2
    d_geo = man.dist(full(a.double(), c)[:, None], full(b.double(), c)[None]).float()
    torch.testing.assert_close(L.pairwise_dist(a, b, c), d_geo, rtol=1e-4, atol=1e-3)
    torch.testing.assert_close(L.dist(a[:, None], b[None], c), d_geo, rtol=1e-4, atol=1e-3)


@given(pts=st.lists(vectors(3, 2.0), min_size=2, max_size=5), c=CURVATURES, seed=st.integers(0, 1000))
def test_centroid_on_manifold_and_minimises_squared_lorentz_distance(pts, c, seed):
    x = torch.stack(pts).double()
    g = torch.Generator().manual_seed(seed)
    w = torch.rand(1, len(pts), generator=g, dtype=torch.float64) + 0.1
    mu = L.centroid(x, w, c).double()  # [1, 3]
    # On the manifold: the normalised full vector's time part equals sqrt(1/c + |mu|^2).
    s_t = (w @ L.time_component(x, c).double()[:, None])[0, 0]
    s_x = (w @ x)[0]
    norm = torch.sqrt(s_t**2 - (s_x**2).sum())
    assert (s_t / (math.sqrt(c) * norm)).item() == pytest.approx(
        torch.sqrt(1 / c + (mu**2).sum()).item(), rel=1e-6)

    def objective(m):  # sum_i w_i ||x_i - m||_L^2 = sum_i w_i (-2/c - 2 <x_i, m>_L)
        return (w[0] * (-2 / c - 2 * L.lorentz_inner(x, m.expand_as(x), c).double())).sum()

    best = objective(mu)
    for _ in range(10):
        pert = mu + 0.05 * torch.randn(mu.shape, generator=g, dtype=torch.float64)
        assert objective(pert).item() >= best.item() - 1e-9


@given(a=vectors(), b=vectors())
def test_c_to_zero_matches_euclidean(a, b):
    eu = (a - b).norm().item()
    assert L.dist(a, b, 0.0).item() == pytest.approx(eu, abs=1e-3)
    assert L.dist(a, b, 1e-6).item() == pytest.approx(eu, rel=1e-2, abs=2e-3)
    torch.testing.assert_close(L.exp_map0(a, 0.0), a)
    x = torch.stack([a, b])
    w = torch.tensor([[1.0, 3.0]])
    torch.testing.assert_close(L.centroid(x, w, 0.0)[0], (a + 3 * b) / 4)
    torch.testing.assert_close(L.centroid(x, w, 1e-7)[0], (a + 3 * b) / 4, atol=1e-2, rtol=1e-2)


@pytest.mark.parametrize("c", [0.0, 0.1, 1.0])
@pytest.mark.parametrize("scale", [0.0, 1e-6, 1.0, 1e2, 1e4])
def test_finite_values_and_gradients_at_extremes(c, scale):
    torch.manual_seed(0)
    v = (torch.randn(8, 5) * scale).requires_grad_()
    x = L.exp_map0(v, c)
    p = L.exp_map0(torch.randn(3, 5), c)
    d = L.pairwise_dist(x, p, c)
    dd = L.dist(x, x.detach(), c)
    total = d.sum() + dd.sum() + L.dist0(x, c).sum() + L.centroid(x, torch.ones(1, 8), c).sum()
    assert torch.isfinite(x).all() and torch.isfinite(d).all() and torch.isfinite(total)
    total.backward()
    assert torch.isfinite(v.grad).all()


def test_nan_and_inf_inputs_do_not_pass_silently():
    x = torch.tensor([[float("nan"), 0.0], [float("inf"), 0.0]])
    assert not torch.isfinite(L.exp_map0(x, 0.1)).all()
    with pytest.raises(ValueError, match="curvature"):
        L.dist(x, x, -1.0)
    with pytest.raises(ValueError, match="weights"):
        L.centroid(torch.zeros(2, 2), torch.tensor([[1.0, -1.0]]), 0.1)


def test_fp32_island_under_bf16_autocast():
    torch.manual_seed(0)
    a, b = torch.randn(6, 8), torch.randn(5, 8)
    ref = L.pairwise_dist(L.exp_map0(a, 0.1), b, 0.1)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = L.pairwise_dist(L.exp_map0(a.bfloat16(), 0.1), b.bfloat16(), 0.1)
    assert out.dtype == torch.float32
    torch.testing.assert_close(out, ref, atol=5e-2, rtol=2e-2)
