"""Lorentz (hyperboloid) model of hyperbolic space with curvature ``-c``.

Points are stored by their *space* components ``x̃ ∈ R^n``; the time component is
``x_t = sqrt(1/c + |x̃|²)`` (DESIGN §2). ``c = 0`` is the Euclidean limit: distance becomes the
Euclidean distance, the exponential map the identity and the centroid the weighted mean, so the
paper's ``R, c=0`` ablation is one config value away.

Numerics (every op runs in float32 with autocast disabled, whatever the caller's precision):

* distance uses ``d = (2/√c)·asinh(√c·‖x − y‖_L / 2)`` with ``‖x − y‖_L² = |x̃ − ỹ|² − (x_t − y_t)²``.
  On the hyperboloid this equals the textbook ``acosh(−c<x,y>_L)/√c`` (because
  ``c‖x − y‖_L² = 2(−c<x,y>_L − 1)``) but keeps full precision for nearby points, is exactly 0 at
  ``x = y`` and has finite gradients there; ``x_t − y_t`` is computed as
  ``(|x̃|² − |ỹ|²)/(x_t + y_t)`` to avoid cancellation;
* the ``sinh`` argument of the exponential map is clamped to ``asinh(2**15)`` (points stay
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
MAX_SINH_ARG = math.asinh(2.0**15)  # sinh(·) stays below 2**15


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


def _asinh(z: Tensor, z2: Tensor) -> Tensor:
    """``asinh(z)`` for ``z >= 0`` given ``z2 = z²``, as ``log1p(z + z²/(1 + sqrt(1 + z²)))``: as
    accurate as ``torch.asinh`` in float32 (1.6e-7 relative over 1e-8 … 1e4) and about 3x faster
    on CPU, where ``torch.asinh`` is not vectorised."""
    return torch.log1p(z + z2 / (1.0 + torch.sqrt(1.0 + z2)))


def _dist_from_sq(sq: Tensor, c: float | Tensor) -> Tensor:
    """Distance from the squared Lorentzian (or Euclidean, c = 0) chord length."""
    sq = sq.clamp(EPS, SQ_MAX)
    if _is_euclidean(c):
        return sq.sqrt()
    sc = _sqrt_c(c, sq)
    z2 = sq * (sc * sc / 4.0)  # z = √c·‖x − y‖_L / 2
    return _asinh(z2.sqrt(), z2) * (2.0 / sc)


@_fp32
def dist(x: Tensor, y: Tensor, c: float | Tensor) -> Tensor:
    """Geodesic distance of ``[..., n]`` points (broadcast) -> ``[...]``."""
    diff = ((x - y) ** 2).sum(-1)
    if _is_euclidean(c):
        return _dist_from_sq(diff, c)
    xx, yy = (x * x).sum(-1), (y * y).sum(-1)
    dt = (xx - yy) / (time_component(x, c) + time_component(y, c))
    return _dist_from_sq(diff - dt * dt, c)


@_fp32
def pairwise_dist(x: Tensor, y: Tensor, c: float | Tensor) -> Tensor:
    """All distances between ``x`` ``[..., N, n]`` and ``y`` ``[..., M, n]`` -> ``[..., N, M]``.

    Uses one matrix product (memory ``O(NM)``, not ``O(NMn)``) and few ``[N, M]`` ops.
    """
    xx = (x * x).sum(-1)
    yy = (y * y).sum(-1)
    sq = (xx[..., :, None] + yy[..., None, :]).sub_(x @ y.transpose(-1, -2), alpha=2.0)  # |x̃ − ỹ|²
    if _is_euclidean(c):
        return _dist_from_sq(sq, c)
    inv_c = 1.0 / torch.as_tensor(c, dtype=x.dtype, device=x.device)
    tx, ty = torch.sqrt(inv_c + xx), torch.sqrt(inv_c + yy)  # [..., N], [..., M]
    dt = (xx[..., :, None] - yy[..., None, :]).div_(tx[..., :, None] + ty[..., None, :])  # x_t − y_t
    return _dist_from_sq(sq.addcmul_(dt, dt, value=-1.0), c)


@_fp32
def dist0(x: Tensor, c: float | Tensor) -> Tensor:
    """Distance to the origin: ``asinh(√c|x̃|)/√c`` -> ``[...]``."""
    sq = (x * x).sum(-1).clamp(EPS, SQ_MAX)
    norm = sq.sqrt()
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
    s_space = weights @ x  # [..., M, n]
    s_time = weights @ time_component(x, c)[..., None]  # [..., M, 1]
    sq = (s_time * s_time - (s_space * s_space).sum(-1, keepdim=True)).clamp_min(EPS)
    return s_space / (_sqrt_c(c, x) * sq.sqrt())
