"""Lorentz maths against a 50-digit reference (mpmath) over the whole working range.

c ∈ {0.1, 0.5, 1}, tangent norms up to 20, space norms from 1e-6 to 1e4, float32 and float64,
and pairs of points that nearly coincide (the cancellation cases). Each result must be within a
few ulps × the input's condition of the exact value for the *rounded* inputs:

    |ours − exact| <= K · eps · (|exact| + Σ_k |∂f/∂x_k|·|x_k|)

with the partial derivatives taken by float64 autograd (a sensitivity estimate), and exactly 0
where the exact answer is 0.
"""

from __future__ import annotations

import math

import mpmath
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from hyp2former.hyperbolic import lorentz as L

mpmath.mp.dps = 60
K = 32  # "a few ulps"
DTYPES = {"float32": torch.float32, "float64": torch.float64}
settings.register_profile("h2f-precision", deadline=None, max_examples=80, derandomize=True)


def _mp(v: torch.Tensor) -> list:
    return [mpmath.mpf(float(t)) for t in v.double().tolist()]


def _c(c: float, dtype) -> mpmath.mpf:
    """The curvature as the computation sees it: rounded to ``dtype``."""
    return mpmath.mpf(float(torch.tensor(c, dtype=dtype)))


def _time(x: list, c) -> mpmath.mpf:
    return mpmath.sqrt(1 / c + sum(t * t for t in x))


def ref_dist(x: list, y: list, c) -> mpmath.mpf:
    """Exact distance: ``(2/√c)·asinh(√c·sqrt(L)/2)``, the squared chord ``L`` in 50 digits from
    the exact inputs (``acosh(−c<x, y>_L)`` would lose the small distances to rounding of its
    argument near 1; :func:`test_reference_agrees_with_the_acosh_form` checks both agree)."""
    dd = sum((a - b) ** 2 for a, b in zip(x, y))
    if c == 0:
        return mpmath.sqrt(dd)
    dt = (sum(a * a for a in x) - sum(b * b for b in y)) / (_time(x, c) + _time(y, c))
    chord = max(dd - dt * dt, mpmath.mpf(0))
    return 2 * mpmath.asinh(mpmath.sqrt(c) * mpmath.sqrt(chord) / 2) / mpmath.sqrt(c)


def ref_dist0(x: list, c) -> mpmath.mpf:
    r = mpmath.sqrt(sum(t * t for t in x))
    return r if c == 0 else mpmath.asinh(mpmath.sqrt(c) * r) / mpmath.sqrt(c)


def ref_centroid(points: list[list], w: list, c) -> list:
    if c == 0:
        return [sum(wi * p[k] for wi, p in zip(w, points)) / sum(w) for k in range(len(points[0]))]
    s_t = sum(wi * _time(p, c) for wi, p in zip(w, points))
    s = [sum(wi * p[k] for wi, p in zip(w, points)) for k in range(len(points[0]))]
    norm = mpmath.sqrt(abs(s_t * s_t - sum(t * t for t in s)))
    return [t / (mpmath.sqrt(c) * norm) for t in s]


def _bound(fn, inputs: list[torch.Tensor], exact: float, dtype) -> float:
    """K · eps · (|exact| + Σ |∂f/∂x|·|x|) for a scalar ``fn`` of ``inputs``."""
    xs = [t.detach().double().requires_grad_() for t in inputs]
    out = fn(*xs)
    grads = torch.autograd.grad(out, xs, allow_unused=True)
    cond = sum(float((g.abs() * x.abs()).sum()) for g, x in zip(grads, xs) if g is not None)
    return K * torch.finfo(dtype).eps * (abs(exact) + cond)


@st.composite
def point(draw, n: int = 4) -> torch.Tensor:
    direction = torch.tensor(draw(st.lists(st.floats(-1, 1, allow_nan=False), min_size=n, max_size=n)),
                             dtype=torch.float64)
    if float(direction.norm()) < 1e-3:
        direction = torch.ones(n, dtype=torch.float64)
    return direction / direction.norm() * 10 ** draw(st.floats(-6, 4))


@st.composite
def pair(draw) -> tuple[torch.Tensor, torch.Tensor]:
    """Two points: independent, nearly equal (random offset) or nearly equal along the radius."""
    x = draw(point())
    kind = draw(st.sampled_from(["far", "near", "radial", "same"]))
    if kind == "far":
        return x, draw(point())
    if kind == "same":
        return x, x.clone()
    rel = 10 ** draw(st.floats(-7, -1))
    if kind == "radial":
        return x, x * (1 + rel)
    offset = draw(point())
    return x, x + offset / offset.norm() * x.norm() * rel


C = st.sampled_from([0.1, 0.5, 1.0])


@settings(settings.get_profile("h2f-precision"))
@given(xy=pair(), c=C, dtype=st.sampled_from(list(DTYPES)))
def test_dist_and_pairwise_dist_are_exact_to_the_condition(xy, c, dtype):
    dt = DTYPES[dtype]
    x, y = xy[0].to(dt), xy[1].to(dt)
    exact = float(ref_dist(_mp(x), _mp(y), _c(c, dt)))
    bound = _bound(lambda a, b: L.dist(a, b, c), [x, y], exact, dt)
    got = float(L.dist(x, y, c))
    assert abs(got - exact) <= bound, (got, exact, bound)
    pw = float(L.pairwise_dist(x[None], y[None], c)[0, 0])
    assert abs(pw - exact) <= bound, (pw, exact, bound)
    if torch.equal(x, y):
        assert got == 0.0 and pw == 0.0


@settings(settings.get_profile("h2f-precision"))
@given(x=point(), c=C, dtype=st.sampled_from(list(DTYPES)))
def test_dist0_is_exact_to_the_condition(x, c, dtype):
    dt = DTYPES[dtype]
    x = x.to(dt)
    exact = float(ref_dist0(_mp(x), _c(c, dt)))
    got = float(L.dist0(x, c))
    assert abs(got - exact) <= _bound(lambda a: L.dist0(a, c), [x], exact, dt)


@settings(settings.get_profile("h2f-precision"))
@given(v=point(), c=C, dtype=st.sampled_from(list(DTYPES)), scale=st.floats(0, 20))
def test_exp_map0_is_exact_for_tangent_norms_up_to_20(v, c, dtype, scale):
    dt = DTYPES[dtype]
    v = (v / v.norm() * scale).to(dt)
    vm, cm = _mp(v), _c(c, dt)
    r = mpmath.sqrt(sum(t * t for t in vm))
    factor = mpmath.sinh(mpmath.sqrt(cm) * r) / (mpmath.sqrt(cm) * r) if r > 0 else mpmath.mpf(1)
    got = L.exp_map0(v, c)
    for k in range(v.numel()):
        exact = float(factor * vm[k])
        b = _bound(lambda a, k=k: L.exp_map0(a, c)[k], [v], exact, dt)
        assert abs(float(got[k]) - exact) <= b + K * torch.finfo(dt).eps * float(got.abs().max())


@settings(settings.get_profile("h2f-precision"))
@given(x=point(), y=point(), c=C, dtype=st.sampled_from(list(DTYPES)), same=st.booleans())
def test_centroid_is_exact_at_every_norm(x, y, c, dtype, same):
    dt = DTYPES[dtype]
    pts = torch.stack([x, x.clone() if same else y]).to(dt)
    w = torch.tensor([[1.0, 2.0]], dtype=dt)
    exact = ref_centroid([_mp(p) for p in pts], [1, 2], _c(c, dt))
    got = L.centroid(pts, w, c)[0]
    scale = max(abs(float(e)) for e in exact)
    for k in range(pts.shape[1]):
        b = _bound(lambda p, k=k: L.centroid(p, w.double(), c)[0, k], [pts], float(exact[k]), dt)
        assert abs(float(got[k]) - float(exact[k])) <= b + K * torch.finfo(dt).eps * scale, k
    if same:  # the centroid of coinciding points is that point
        torch.testing.assert_close(got, pts[0], rtol=8 * torch.finfo(dt).eps, atol=0)


@settings(settings.get_profile("h2f-precision"))
@given(x=point(), y=point(), c=C)
def test_reference_agrees_with_the_acosh_form(x, y, c):
    xm, ym, cm = _mp(x), _mp(y), mpmath.mpf(c)
    inner = _time(xm, cm) * _time(ym, cm) - sum(a * b for a, b in zip(xm, ym))  # −<x, y>_L
    d = ref_dist(xm, ym, cm)
    if d > 1e-6:
        assert abs(mpmath.acosh(cm * inner) / mpmath.sqrt(cm) - d) <= mpmath.mpf(10) ** -30 * (1 + d)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("c", [0.1, 0.5, 1.0])
def test_exact_zeros_and_finite_gradients_at_coinciding_points(dtype, c):
    x = (torch.randn(6, 4, dtype=dtype) * 10 ** torch.linspace(-6, 4, 6, dtype=dtype)[:, None]).requires_grad_()
    d = L.dist(x, x, c)
    pw = L.pairwise_dist(x, x, c)
    d0 = L.dist0(torch.zeros(3, 4, dtype=dtype, requires_grad=True), c)
    assert torch.all(d == 0) and torch.all(pw.diagonal() == 0) and torch.all(d0 == 0)
    (d.sum() + pw.sum()).backward()
    assert torch.isfinite(x.grad).all()


def test_the_cases_of_the_issue():
    """The three reported failures, now within the bound."""
    x = torch.tensor([1.6e3, 0.0, 0.0, 0.0])
    y = x + torch.tensor([0.0, 0.0075, 0.0, 0.0])  # a true distance of about 0.0047 (c = 0.1)
    exact = float(ref_dist(_mp(x), _mp(y), _c(0.1, torch.float32)))
    assert abs(float(L.pairwise_dist(x[None], y[None], 0.1)[0, 0]) - exact) < 1e-3 * exact + 1e-6
    p = torch.tensor([[1e4, 0.0, 0.0], [1e4, 0.0, 0.0]])
    for c in (0.5, 1.0):
        torch.testing.assert_close(L.centroid(p, torch.ones(1, 2), c)[0], p[0], rtol=1e-6, atol=0)
    p3 = torch.tensor([[1e3, 5.0, 0.0], [1e3, 5.0, 0.0]])
    assert math.isclose(float(L.centroid(p3, torch.ones(1, 2), 0.5)[0, 0]), 1e3, rel_tol=1e-6)
