"""Lorentz (hyperboloid) model of hyperbolic space with curvature ``-c``.

Points are stored by their *space* components ``x̃ ∈ R^n``; the time component is
``x_t = sqrt(1/c + |x̃|²)`` (DESIGN §2). ``c = 0`` is the Euclidean limit: distance becomes the
Euclidean distance, the exponential map the identity and the centroid the weighted mean, so the
paper's ``R, c=0`` ablation is one config value away.

Numerics (every op runs in float32 with autocast disabled, whatever the caller's precision):

* distance uses ``d = (2/√c)·asinh(√c·‖x − y‖_L / 2)`` with the squared chord
  ``L = ‖x − y‖_L² = |x̃ − ỹ|² − (x_t − y_t)²``. On the hyperboloid this equals the textbook
  ``acosh(−c<x,y>_L)/√c`` (because ``c·L = 2(−c<x,y>_L − 1)``) but keeps full precision for
  nearby points, is exactly 0 at ``x = y`` (no clamp: a safe square root with gradient 0 there);
  ``L`` itself comes from an identity with non-negative terms only (:func:`_chord_sq`), so
  nothing cancels at any norm; ``pairwise_dist`` uses one matrix product and recomputes
  element-wise just the pairs where that product would cancel;
* the centroid's normaliser ``−<s, s>_L`` is a sum of non-negative terms (the squared chords
  between the points), exact for coinciding points at any norm;
* the ``sinh`` argument of the exponential map is clamped to ``asinh(2**30)`` (points stay
  finite in float32) and ``|v|`` is clamped away from 0.
"""

from __future__ import annotations

import functools
import math
from typing import Callable

import torch
from torch import Tensor

__all__ = [
    "EPS",
    "FAR",
    "MAX_SINH_ARG",
    "MIN_NORM",
    "time_component",
    "lorentz_inner",
    "dist",
    "pairwise_dist",
    "dist0",
    "exp_map0",
    "log_map0",
    "centroid",
]

EPS = 1e-8  # floor of squared norms under a square root
MIN_NORM = 1e-12  # |v| below this counts as the origin in the exp/log maps
MAX_SINH_ARG = math.asinh(2.0**30)  # sinh(·) stays below 2**30: tangent norms up to 20 stay exact for c <= 1


def _up(a):
    """Half-precision tensors -> float32; float32/float64 and non-tensors unchanged."""
    return a.float() if isinstance(a, Tensor) and a.dtype in (torch.float16, torch.bfloat16) else a


def _fp32(fn: Callable) -> Callable:
    """Run ``fn`` with autocast off and half-precision inputs upcast to float32 (an fp32
    island); float64 inputs stay float64."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        args = [_up(a) for a in args]
        kwargs = {k: _up(v) for k, v in kwargs.items()}
        device = next((a.device.type for a in args if isinstance(a, Tensor)), "cpu")
        with torch.autocast(device_type=device, enabled=False):
            return fn(*args, **kwargs)

    return wrapper


def _is_euclidean(c: float | Tensor) -> bool:
    """``c`` is a Python number (validated) or a positive scalar tensor (a learnable curvature,
    not inspected: reading its value would synchronise the device)."""
    if isinstance(c, Tensor):
        if c.numel() != 1:
            raise ValueError(f"curvature must be a scalar, got shape {tuple(c.shape)}")
        return False
    if c < 0 or math.isnan(c):
        raise ValueError(f"curvature c must be >= 0 (space of curvature -c), got {c}")
    return c == 0


def _sqrt_c(c: float | Tensor, like: Tensor) -> Tensor:
    return torch.as_tensor(c, dtype=like.dtype, device=like.device).sqrt()


@_fp32
def time_component(x: Tensor, c: float | Tensor) -> Tensor:
    """``x``: ``[..., n]`` space components -> ``x_t`` ``[...]`` (``c > 0``)."""
    if _is_euclidean(c):
        raise ValueError("the time component is undefined for c = 0 (Euclidean limit)")
    c = torch.as_tensor(c, dtype=x.dtype, device=x.device)
    return torch.sqrt(1.0 / c + (x * x).sum(-1))


@_fp32
def lorentz_inner(x: Tensor, y: Tensor, c: float | Tensor) -> Tensor:
    """``<x, y>_L = x̃·ỹ − x_t·y_t`` for ``[..., n]`` inputs (broadcast) -> ``[...]``."""
    return (x * y).sum(-1) - time_component(x, c) * time_component(y, c)


SQ_MAX = 1e36  # ceiling of squared norms (norm <= 1e18): squares of asinh's argument stay finite
# pairwise_dist's matrix-product path is exact enough where the squared chord is at least
# FAR · (|x̃|² + |ỹ|²); other pairs take the element-wise formula.
FAR = 1.0 / 64.0


def _safe_sqrt(sq: Tensor) -> Tensor:
    """``sqrt`` of ``sq`` in ``[0, SQ_MAX]``: exactly 0 at 0, with gradient 0 there (the plain
    ``sqrt`` when no gradient is needed)."""
    if not sq.requires_grad:
        return sq.sqrt()
    pos = sq > 0
    return torch.where(pos, torch.where(pos, sq, 1.0).sqrt(), 0.0)


def _asinh(z: Tensor, z2: Tensor) -> Tensor:
    """``asinh(z)`` for ``z >= 0`` given ``z2 = z²``, as ``log1p(z + z²/(1 + sqrt(1 + z²)))``: as
    accurate as ``torch.asinh`` in float32 (1.6e-7 relative over 1e-8 … 1e4) and about 3x faster
    on CPU, where ``torch.asinh`` is not vectorised."""
    return torch.log1p(z + z2 / (1.0 + torch.sqrt(1.0 + z2)))


def _dist_from_sq(sq: Tensor, c: float | Tensor) -> Tensor:
    """Distance from the squared Lorentzian (or Euclidean, c = 0) chord length ``sq >= 0``."""
    sq = sq.clamp(0.0, SQ_MAX)
    if _is_euclidean(c):
        return _safe_sqrt(sq)
    sc = _sqrt_c(c, sq)
    z2 = sq.mul_(sc * sc / 4.0) if not sq.requires_grad else sq * (sc * sc / 4.0)  # z = √c·‖x − y‖_L / 2
    return _asinh(_safe_sqrt(z2), z2).mul_(2.0 / sc)


def _chord_sq(x: Tensor, y: Tensor, c: float | Tensor) -> Tensor:
    """Squared Lorentzian chord ``L = ‖x − y‖_L² = |x̃ − ỹ|² − (x_t − y_t)²`` of ``[..., n]``
    points (broadcast) -> ``[...]``, without cancellation at any scale.

    With ``δ = x̃ − ỹ``, ``σ = x̃ + ỹ`` and ``G = |σ|²·|δ_⊥|²`` (``δ_⊥``: ``δ`` without its
    component along ``σ``), the identity ``L·(τ² − |δ|²) = 4|δ|²/c + G``, ``τ = x_t + y_t``, has
    only non-negative terms; ``τ² − |δ|² = 2/c + 2(x_t y_t + x̃·ỹ)`` is a sum of positives, or,
    when ``x̃·ỹ < 0``, ``2/c + 2((x_t y_t)² − (x̃·ỹ)²)/(x_t y_t − x̃·ỹ)`` with
    ``(x_t y_t)² − (x̃·ỹ)² = G/4 + (|x̃|² + |ỹ|²)/c + 1/c²``. ``c = 0``: ``|δ|²``.
    """
    delta = x - y
    dd = (delta * delta).sum(-1)
    if _is_euclidean(c):
        return dd
    inv_c = 1.0 / torch.as_tensor(c, dtype=x.dtype, device=x.device)
    sigma = x + y
    ss = (sigma * sigma).sum(-1)
    proj = (delta * sigma).sum(-1) / torch.where(ss > 0, ss, 1.0)
    perp = delta - proj[..., None] * sigma
    pp = (perp * perp).sum(-1)  # |δ_⊥|²; G = |σ|²·|δ_⊥|²
    xx, yy = (x * x).sum(-1), (y * y).sum(-1)
    xy = (ss - dd) / 4.0  # x̃·ỹ
    txty = torch.sqrt(inv_c + xx) * torch.sqrt(inv_c + yy)
    same_side = xy >= 0
    # x_t y_t + x̃·ỹ (the unused branch gets a safe denominator, so its gradient stays finite);
    # (x_t y_t)² − (x̃·ỹ)² = G/4 + (|x̃|² + |ỹ|²)/c + 1/c², divided term by term (no overflow).
    far_den = torch.where(same_side, 1.0, txty - xy)
    plus = torch.where(same_side, txty + xy,
                       (ss / far_den) * pp / 4.0 + ((xx + yy) * inv_c + inv_c * inv_c) / far_den)
    den = 2.0 * inv_c + 2.0 * plus
    return 4.0 * dd * inv_c / den + (ss / den) * pp


@_fp32
def dist(x: Tensor, y: Tensor, c: float | Tensor) -> Tensor:
    """Geodesic distance of ``[..., n]`` points (broadcast) -> ``[...]``; exactly 0 at ``x = y``."""
    return _dist_from_sq(_chord_sq(x, y, c), c)


def _pairwise_chord_sq(x: Tensor, y: Tensor, c: float | Tensor, dense: bool = False) -> Tensor:
    """``L`` for all pairs of ``x`` ``[..., N, n]`` and ``y`` ``[..., M, n]`` -> ``[..., N, M]``.

    One matrix product gives every pair (memory ``O(NM)``); the pairs where it would cancel
    (near each other relative to their norms, or with a Lorentzian chord much shorter than the
    Euclidean one) are recomputed element-wise with :func:`_chord_sq`. ``dense``: the same
    values at fixed shapes, without a data-dependent branch (for export): the element-wise
    formula of every pair (memory ``O(NMn)``), taken where the product would cancel.
    """
    xx = (x * x).sum(-1)
    yy = (y * y).sum(-1)
    norms = xx[..., :, None] + yy[..., None, :]
    chord = (x @ y.transpose(-1, -2)).mul_(-2.0).add_(norms)  # |x̃ − ỹ|²
    if not _is_euclidean(c):
        inv_c = 1.0 / torch.as_tensor(c, dtype=x.dtype, device=x.device)
        tx, ty = torch.sqrt(inv_c + xx), torch.sqrt(inv_c + yy)  # [..., N], [..., M]
        dt = (xx[..., :, None] - yy[..., None, :]).div_(tx[..., :, None] + ty[..., None, :])  # x_t − y_t
        chord.addcmul_(dt, dt, value=-1.0)
    # Both subtractions err by about eps · (|x̃|² + |ỹ|²): exact enough where the chord is larger.
    if dense:
        exact = _chord_sq(x[..., :, None, :], y[..., None, :, :], c)
        return torch.where(chord < norms * FAR, exact, chord)
    # One reduction settles the common case where every pair is far enough.
    if chord.numel() == 0 or float(chord.detach().amin()) >= FAR * float((xx.amax() + yy.amax()).detach()):
        return chord
    bad = chord < norms.mul_(FAR)
    idx = bad.nonzero(as_tuple=True)
    if idx[0].numel() == 0:
        return chord
    batch = torch.broadcast_shapes(x.shape[:-2], y.shape[:-2])
    xb = x.expand(*batch, *x.shape[-2:])
    yb = y.expand(*batch, *y.shape[-2:])
    lead, i, j = idx[:-2], idx[-2], idx[-1]
    exact = _chord_sq(xb[(*lead, i)], yb[(*lead, j)], c)
    return chord.expand(*batch, *chord.shape[-2:]).index_put(idx, exact)


@_fp32
def pairwise_dist(x: Tensor, y: Tensor, c: float | Tensor, dense: bool = False) -> Tensor:
    """All distances between ``x`` ``[..., N, n]`` and ``y`` ``[..., M, n]`` -> ``[..., N, M]``,
    as accurate as :func:`dist` (exactly 0 for equal points). ``dense``: without data-dependent
    control flow, for export (:func:`_pairwise_chord_sq`)."""
    return _dist_from_sq(_pairwise_chord_sq(x, y, c, dense), c)


@_fp32
def dist0(x: Tensor, c: float | Tensor) -> Tensor:
    """Distance to the origin: ``asinh(√c|x̃|)/√c`` -> ``[...]``; exactly 0 at the origin."""
    sq = (x * x).sum(-1).clamp(0.0, SQ_MAX)
    norm = _safe_sqrt(sq)  # exactly 0 at the origin
    if _is_euclidean(c):
        return norm
    sc = _sqrt_c(c, x)
    return _asinh(norm * sc, sq * (sc * sc)) / sc


@_fp32
def exp_map0(v: Tensor, c: float | Tensor) -> Tensor:
    """Exponential map at the origin: tangent ``v`` ``[..., n]`` -> space components ``[..., n]``.

    ``x̃ = sinh(√c|v|)/(√c|v|)·v`` (identity for ``c = 0``).
    """
    if _is_euclidean(c):
        return v
    sc = _sqrt_c(c, v)
    norm = v.norm(dim=-1, keepdim=True).clamp_min(MIN_NORM)
    arg = (sc * norm).clamp(max=MAX_SINH_ARG)
    return torch.sinh(arg) / (sc * norm) * v


@_fp32
def log_map0(x: Tensor, c: float | Tensor) -> Tensor:
    """Inverse of :func:`exp_map0`: ``v = asinh(√c|x̃|)/(√c|x̃|)·x̃``."""
    if _is_euclidean(c):
        return x
    sc = _sqrt_c(c, x)
    norm = x.norm(dim=-1, keepdim=True).clamp_min(MIN_NORM)
    return torch.asinh(sc * norm) / (sc * norm) * x


@_fp32
def centroid(x: Tensor, weights: Tensor, c: float | Tensor) -> Tensor:
    """Weighted Lorentzian centroid (Law et al. 2019) for curvature ``-c``.

    Args:
        x: ``[..., N, n]`` points (space components).
        weights: ``[..., M, N]`` non-negative; row ``m`` defines centroid ``m``.

    Returns:
        ``[..., M, n]``: ``μ = s / (√c·sqrt(|<s, s>_L|))`` with ``s = Σ w_i x_i`` over the full
        (time, space) vectors; for ``c = 0`` the weighted arithmetic mean.

    Raises:
        ValueError: a weight is negative or a row sums to 0.
    """
    if bool((weights < 0).any()):
        raise ValueError("centroid weights must be >= 0")
    total = weights.sum(-1, keepdim=True)
    if bool((total <= 0).any()):
        raise ValueError("every centroid needs a positive total weight")
    if _is_euclidean(c):
        return (weights @ x) / total
    # −<s, s>_L = Σ_ij w_i w_j (−<x_i, x_j>_L) = (Σ w)²/c + ½ Σ_ij w_i w_j L_ij with L_ij >= 0 the
    # squared chords: no cancellation, however large the points.
    inv_c = 1.0 / torch.as_tensor(c, dtype=x.dtype, device=x.device)
    chords = _pairwise_chord_sq(x, x, c)  # [..., N, N]
    spread = ((weights @ chords) * weights).sum(-1, keepdim=True)  # [..., M, 1]
    minus_ss = total * total * inv_c + 0.5 * spread
    return (weights @ x) / (_sqrt_c(c, x) * minus_ss.sqrt())
