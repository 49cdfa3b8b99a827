"""Multi-scale deformable attention (Deformable DETR), pure PyTorch.

The core op samples every level of a multi-scale value map at learned locations with
``grid_sample`` and sums the samples with learned weights. It is vectorised over heads,
queries and points, with one ``grid_sample`` per level whose ``[B·H, Dh, P, Lq]`` output is
weighted and accumulated point by point in place (``addcmul_``). An earlier single-canvas
``einsum`` form spent most of its time copying the samples into ``einsum``'s layout; at
512×1024 this form takes about 0.6× its time.

Backends are chosen explicitly by name (``MODEL.SEM_SEG_HEAD.DEFORMABLE_ATTENTION_BACKEND``):
``"pytorch"`` is the default and always importable. A compiled kernel can be added to
``_BACKENDS`` later; asking for a backend that is not available raises ``NotImplementedError``
naming the option, never a silent fallback.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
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


def level_shapes(spatial_shapes: Tensor | Sequence[tuple[int, int]]) -> list[tuple[int, int]]:
    """``(H_l, W_l)`` per level as Python sizes: from an ``[L, 2]`` long tensor, or the sizes
    themselves (a list of pairs; under an exporter these stay symbolic, where ``.tolist()`` of a
    tensor would be data-dependent)."""
    if isinstance(spatial_shapes, Tensor):
        return [(int(h), int(w)) for h, w in spatial_shapes.tolist()]
    return [(h, w) for h, w in spatial_shapes]


def ms_deform_attn_pytorch(
    value: Tensor,
    spatial_shapes: Tensor | Sequence[tuple[int, int]],
    sampling_locations: Tensor,
    attention_weights: Tensor,
) -> Tensor:
    """Multi-scale deformable attention core.

    Args:
        value: ``[B, S, H, Dh]`` values of all levels, flattened level by level
            (``S = sum_l H_l * W_l``).
        spatial_shapes: ``[L, 2]`` (long) ``(H_l, W_l)`` of each level, or those sizes as a
            list of pairs (:func:`level_shapes`).
        sampling_locations: ``[B, Lq, H, L, P, 2]`` in ``[0, 1]`` (x, y) per level.
        attention_weights: ``[B, Lq, H, L, P]``, softmax-normalised over ``L * P``.

    Returns:
        ``[B, Lq, H * Dh]``.
    """
    b, s, n_heads, dh = value.shape
    _, lq, _, n_levels, n_points, _ = sampling_locations.shape
    shape_list = level_shapes(spatial_shapes)
    if sum(h * w for h, w in shape_list) != s:
        raise ValueError(f"value has {s} tokens but spatial_shapes {shape_list} sum differs")
    # grid_sample's [-1, 1] frame (align_corners=False), with the points before the queries so
    # that each point's samples [B·H, Dh, Lq] are contiguous and accumulate in place.
    grids = (2.0 * sampling_locations - 1.0).permute(0, 2, 3, 4, 1, 5)  # [B, H, L, P, Lq, 2]
    weights = attention_weights.permute(0, 2, 3, 4, 1).reshape(b * n_heads, n_levels, n_points, 1, lq)
    out = value.new_zeros(b * n_heads, dh, lq)
    for lvl, (v, (h, w)) in enumerate(zip(value.split([h * w for h, w in shape_list], dim=1), shape_list)):
        v = v.permute(0, 2, 3, 1).reshape(b * n_heads, dh, h, w)
        g = grids[:, :, lvl].reshape(b * n_heads, n_points, lq, 2)
        sampled = F.grid_sample(v, g, mode="bilinear", padding_mode="zeros", align_corners=False)  # [BH, Dh, P, Lq]
        for pt in range(n_points):  # in place (autograd keeps the factors, not the sum)
            out.addcmul_(sampled[:, :, pt], weights[:, lvl, pt])
    return out.view(b, n_heads, dh, lq).permute(0, 3, 1, 2).reshape(b, lq, n_heads * dh)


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
        spatial_shapes: Tensor | Sequence[tuple[int, int]],
    ) -> Tensor:
        """
        Args:
            query: ``[B, Lq, C]``.
            reference_points: ``[B, Lq, L, 2]`` in ``[0, 1]`` (x, y).
            value_input: ``[B, S, C]``, levels flattened in order.
            spatial_shapes: ``[L, 2]`` ``(H_l, W_l)``, or those sizes as a list of pairs.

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
        if isinstance(spatial_shapes, Tensor):
            normalizer = torch.stack([spatial_shapes[:, 1], spatial_shapes[:, 0]], -1).to(query)
        else:  # Python (or an exporter's symbolic) sizes
            normalizer = torch.stack([torch.stack([query.new_full((), w), query.new_full((), h)])
                                      for h, w in spatial_shapes])
        locations = (
            reference_points[:, :, None, :, None, :]
            + offsets / normalizer[None, None, None, :, None, :]
        )
        # The bilinear sampling in fp32 (an fp32 island under autocast): sampling locations in
        # half precision are off by whole pixels on large maps.
        with torch.autocast(device_type=value.device.type, enabled=False):
            out = self._core(value.float(), spatial_shapes, locations.float(), weights.float())
        return self.output_proj(out.to(value.dtype))
