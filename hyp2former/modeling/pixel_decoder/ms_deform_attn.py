"""Multi-scale deformable attention (Deformable DETR), pure PyTorch.

The core op samples every level of a multi-scale value map at learned locations with
``grid_sample`` and sums the samples with learned weights. It is vectorised over levels,
heads, queries and points: the levels are scattered into one zero-padded canvas (exact,
because ``grid_sample`` pads with zeros too) and sampled by a single ``grid_sample`` call.

Backends are chosen explicitly by name (``MODEL.SEM_SEG_HEAD.DEFORMABLE_ATTENTION_BACKEND``):
``"pytorch"`` is the default and always importable. A compiled kernel can be added to
``_BACKENDS`` later; asking for a backend that is not available raises ``NotImplementedError``
naming the option, never a silent fallback.
"""

from __future__ import annotations

import functools
import logging
import math
from typing import Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = [
    "MSDeformAttn",
    "ms_deform_attn_pytorch",
    "ms_deform_attn_reference",
    "available_backends",
]

logger = logging.getLogger(__name__)


@functools.lru_cache(maxsize=64)
def _canvas_index_cached(shapes: tuple[tuple[int, int], ...], device: torch.device) -> Tensor:
    max_h = max(h for h, _ in shapes)
    max_w = max(w for _, w in shapes)
    idx = []
    for lvl, (h, w) in enumerate(shapes):
        ys = torch.arange(h, device=device)
        xs = torch.arange(w, device=device)
        idx.append((lvl * max_h * max_w + ys[:, None] * max_w + xs[None, :]).reshape(-1))
    return torch.cat(idx)


def _canvas_index(spatial_shapes: Tensor) -> Tensor:
    """Flat positions in an ``[L, max_h, max_w]`` canvas of every value token ``[sum HW]``
    (cached per level shapes and device: the same shapes recur every iteration)."""
    shapes = tuple((int(h), int(w)) for h, w in spatial_shapes.tolist())
    return _canvas_index_cached(shapes, spatial_shapes.device)


def ms_deform_attn_pytorch(
    value: Tensor,
    spatial_shapes: Tensor,
    sampling_locations: Tensor,
    attention_weights: Tensor,
) -> Tensor:
    """Multi-scale deformable attention core.

    Args:
        value: ``[B, S, H, Dh]`` values of all levels, flattened level by level
            (``S = sum_l H_l * W_l``).
        spatial_shapes: ``[L, 2]`` (long) ``(H_l, W_l)`` of each level.
        sampling_locations: ``[B, Lq, H, L, P, 2]`` in ``[0, 1]`` (x, y) per level.
        attention_weights: ``[B, Lq, H, L, P]``, softmax-normalised over ``L * P``.

    Returns:
        ``[B, Lq, H * Dh]``.
    """
    b, s, n_heads, dh = value.shape
    _, lq, _, n_levels, n_points, _ = sampling_locations.shape
    shapes = spatial_shapes.to(torch.long)
    if int((shapes[:, 0] * shapes[:, 1]).sum()) != s:
        raise ValueError(f"value has {s} tokens but spatial_shapes {shapes.tolist()} sum differs")
    max_h = int(shapes[:, 0].max())
    max_w = int(shapes[:, 1].max())

    # Scatter every level into a zero canvas [B*H, Dh, L*maxH*maxW] with one index_copy.
    v = value.permute(0, 2, 3, 1).reshape(b * n_heads, dh, s)
    canvas = v.new_zeros(b * n_heads, dh, n_levels * max_h * max_w)
    canvas.index_copy_(2, _canvas_index(shapes), v)
    canvas = canvas.view(b * n_heads, dh, n_levels, max_h, max_w)
    canvas = canvas.transpose(1, 2).reshape(b * n_heads * n_levels, dh, max_h, max_w)

    # Rescale [0,1] level coordinates to the canvas: pixel = loc * W_l - 0.5 in both frames.
    scale = torch.stack([shapes[:, 1] / max_w, shapes[:, 0] / max_h], dim=-1)  # [L, 2] (x, y)
    loc = sampling_locations * scale.to(sampling_locations)[None, None, None, :, None, :]
    grid = 2.0 * loc - 1.0  # [B, Lq, H, L, P, 2]
    grid = grid.permute(0, 2, 3, 1, 4, 5).reshape(b * n_heads * n_levels, lq, n_points, 2)
    sampled = F.grid_sample(
        canvas, grid, mode="bilinear", padding_mode="zeros", align_corners=False
    )  # [B*H*L, Dh, Lq, P]
    sampled = sampled.view(b, n_heads, n_levels, dh, lq, n_points)
    weights = attention_weights.permute(0, 2, 3, 1, 4)  # [B, H, L, Lq, P]
    out = torch.einsum("bhldqp,bhlqp->bqhd", sampled, weights)
    return out.reshape(b, lq, n_heads * dh)


def ms_deform_attn_reference(
    value: Tensor,
    spatial_shapes: Tensor,
    sampling_locations: Tensor,
    attention_weights: Tensor,
) -> Tensor:
    """Naive loop over batch, heads, levels and points (tests only). Same contract as above."""
    b, _, n_heads, dh = value.shape
    _, lq, _, n_levels, n_points, _ = sampling_locations.shape
    out = value.new_zeros(b, lq, n_heads, dh)
    sizes = [int(h) * int(w) for h, w in spatial_shapes.tolist()]
    per_level = value.split(sizes, dim=1)
    for bi in range(b):
        for hi in range(n_heads):
            for li, (h, w) in enumerate(spatial_shapes.tolist()):
                img = per_level[li][bi, :, hi].t().reshape(1, dh, h, w)
                for pi in range(n_points):
                    g = 2.0 * sampling_locations[bi, :, hi, li, pi] - 1.0  # [Lq, 2]
                    s = F.grid_sample(
                        img, g.view(1, lq, 1, 2), mode="bilinear",
                        padding_mode="zeros", align_corners=False,
                    )[0, :, :, 0]  # [Dh, Lq]
                    out[bi, :, hi] += s.t() * attention_weights[bi, :, hi, li, pi, None]
    return out.reshape(b, lq, n_heads * dh)


_BACKENDS: dict[str, Callable[[Tensor, Tensor, Tensor, Tensor], Tensor]] = {
    "pytorch": ms_deform_attn_pytorch,
}


def available_backends() -> list[str]:
    """Names accepted by ``MODEL.SEM_SEG_HEAD.DEFORMABLE_ATTENTION_BACKEND``."""
    return sorted(_BACKENDS)


class MSDeformAttn(nn.Module):
    """Multi-scale deformable attention module.

    Args:
        d_model: channels ``C`` of queries and values.
        n_levels: number of feature levels ``L``.
        n_heads: attention heads ``H`` (``C`` must divide by it).
        n_points: sampling points ``P`` per head and level.
        backend: name of the core op, see :func:`available_backends`.
    """

    def __init__(
        self,
        d_model: int = 256,
        n_levels: int = 3,
        n_heads: int = 8,
        n_points: int = 4,
        backend: str = "pytorch",
    ) -> None:
        super().__init__()
        if d_model % n_heads != 0:
            raise ValueError(f"d_model ({d_model}) must be divisible by n_heads ({n_heads})")
        if backend not in _BACKENDS:
            raise NotImplementedError(
                f"deformable attention backend {backend!r} is not available "
                f"(MODEL.SEM_SEG_HEAD.DEFORMABLE_ATTENTION_BACKEND); "
                f"available: {available_backends()}"
            )
        self.d_model, self.n_levels, self.n_heads, self.n_points = (
            d_model, n_levels, n_heads, n_points,
        )
        self.backend = backend
        self._core = _BACKENDS[backend]
        logger.debug("MSDeformAttn uses the %r backend", backend)
        self.sampling_offsets = nn.Linear(d_model, n_heads * n_levels * n_points * 2)
        self.attention_weights = nn.Linear(d_model, n_heads * n_levels * n_points)
        self.value_proj = nn.Linear(d_model, d_model)
        self.output_proj = nn.Linear(d_model, d_model)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Deformable DETR's init: offsets start on a ring of directions, one per head."""
        nn.init.constant_(self.sampling_offsets.weight, 0.0)
        thetas = torch.arange(self.n_heads, dtype=torch.float32) * (2.0 * math.pi / self.n_heads)
        grid = torch.stack([thetas.cos(), thetas.sin()], -1)
        grid = grid / grid.abs().max(-1, keepdim=True)[0]
        grid = grid.view(self.n_heads, 1, 1, 2).repeat(1, self.n_levels, self.n_points, 1)
        grid = grid * torch.arange(1, self.n_points + 1, dtype=torch.float32).view(1, 1, -1, 1)
        with torch.no_grad():
            self.sampling_offsets.bias.copy_(grid.reshape(-1))
        nn.init.constant_(self.attention_weights.weight, 0.0)
        nn.init.constant_(self.attention_weights.bias, 0.0)
        nn.init.xavier_uniform_(self.value_proj.weight)
        nn.init.constant_(self.value_proj.bias, 0.0)
        nn.init.xavier_uniform_(self.output_proj.weight)
        nn.init.constant_(self.output_proj.bias, 0.0)

    def forward(
        self,
        query: Tensor,
        reference_points: Tensor,
        value_input: Tensor,
        spatial_shapes: Tensor,
    ) -> Tensor:
        """
        Args:
            query: ``[B, Lq, C]``.
            reference_points: ``[B, Lq, L, 2]`` in ``[0, 1]`` (x, y).
            value_input: ``[B, S, C]``, levels flattened in order.
            spatial_shapes: ``[L, 2]`` ``(H_l, W_l)``.

        Returns:
            ``[B, Lq, C]``.
        """
        b, lq, _ = query.shape
        s = value_input.shape[1]
        h, lv, p = self.n_heads, self.n_levels, self.n_points
        value = self.value_proj(value_input).view(b, s, h, self.d_model // h)
        offsets = self.sampling_offsets(query).view(b, lq, h, lv, p, 2)
        weights = self.attention_weights(query).view(b, lq, h, lv * p).softmax(-1)
        weights = weights.view(b, lq, h, lv, p)
        normalizer = torch.stack([spatial_shapes[:, 1], spatial_shapes[:, 0]], -1).to(query)
        locations = (
            reference_points[:, :, None, :, None, :]
            + offsets / normalizer[None, None, None, :, None, :]
        )
        # The bilinear sampling in fp32 (an fp32 island under autocast): sampling locations in
        # half precision are off by whole pixels on large maps.
        with torch.autocast(device_type=value.device.type, enabled=False):
            out = self._core(value.float(), spatial_shapes, locations.float(), weights.float())
        return self.output_proj(out.to(value.dtype))
