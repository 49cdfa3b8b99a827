"""Proxies for every node of a hierarchy.

Leaf proxies (and ``ignored``'s) are learnable **tangent vectors at the origin**, mapped onto
the manifold with ``exp_map0`` on every forward pass: a Euclidean parameter that AdamW can
update without a Riemannian optimizer. Every ancestor proxy is recomputed on every forward
pass as the Lorentzian centroid of its children, level by level with precomputed child
matrices (one batched centroid per level, no recursion).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from ..param_tags import tag_param_group
from .hierarchy import Hierarchy
from .lorentz import centroid, exp_map0

__all__ = ["HierarchicalProxies", "HYPERBOLIC_PARAM_GROUP"]

HYPERBOLIC_PARAM_GROUP = "hyperbolic"  # optimizer group of proxies, scale and curvature


class HierarchicalProxies(nn.Module):
    """All node proxies of ``hierarchy`` in ``D`` dimensions.

    Args:
        hierarchy: the validated hierarchy.
        dim: ``D``.
        init_std: std of the initial tangent vectors (default ``1/sqrt(D)``: norm about 1).
    """

    def __init__(self, hierarchy: Hierarchy, dim: int, init_std: float | None = None) -> None:
        super().__init__()
        if dim < 1:
            raise ValueError(f"proxy dim must be >= 1, got {dim}")
        self.hierarchy = hierarchy
        self.dim = dim
        n = hierarchy.num_nodes
        learn_idx = hierarchy.learnable.nonzero().squeeze(1)
        std = init_std if init_std is not None else 1.0 / math.sqrt(dim)
        self.tangent = nn.Parameter(torch.randn(learn_idx.numel(), dim) * std)
        tag_param_group(self.tangent, HYPERBOLIC_PARAM_GROUP)
        self.register_buffer("learn_idx", learn_idx, persistent=False)
        levels = hierarchy.levels_bottom_up()
        for i, idx in enumerate(levels):
            self.register_buffer(f"_lvl{i}_idx", idx, persistent=False)
            self.register_buffer(f"_lvl{i}_w", hierarchy.child_matrix[idx], persistent=False)
        self.num_levels = len(levels)
        self.num_nodes = n

    def forward(self, c: float | Tensor) -> Tensor:
        """Proxies of all nodes, ``[N, D]`` space components (float32)."""
        leaves = exp_map0(self.tangent.float(), c)
        p = leaves.new_zeros(self.num_nodes, self.dim).index_copy(0, self.learn_idx, leaves)
        for i in range(self.num_levels):
            idx = getattr(self, f"_lvl{i}_idx")
            w = getattr(self, f"_lvl{i}_w")  # [n_l, N], children of level-l nodes
            p = p.index_copy(0, idx, centroid(p, w, c))
        return p
