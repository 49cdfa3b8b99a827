"""The hyperbolic branch: embeds every decoder stage and provides the node proxies."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from .embedding_head import HYP2FORMER_EMBEDDING_HEAD_REGISTRY, Curvature
from .hierarchy import Hierarchy, load_hierarchy
from .loss import HierarchicalProxyAnchorLoss
from .proxies import HierarchicalProxies

__all__ = ["HyperbolicBranch", "build_hyperbolic_branch"]


class HyperbolicBranch(nn.Module):
    """Adds ``hyp_embed`` ``[B, Q, D]`` to the decoder's final and aux stage dicts, and the shared
    ``hyp_proxies`` ``[P, D]`` and ``hyp_curvature``; the final dict also gets
    ``hyp_embed_stages`` ``[S, B, Q, D]``, all stages' embeddings in one tensor.

    Args:
        embed_head: ``head(x, c)`` mapping ``[..., hidden]`` to ``[..., D]``.
        proxies: node proxies module.
        curvature: the space's curvature module.
    """

    def __init__(self, embed_head: nn.Module, proxies: HierarchicalProxies, curvature: Curvature) -> None:
        super().__init__()
        self.embed_head = embed_head
        self.proxies = proxies
        self.curvature = curvature

    @property
    def hierarchy(self) -> Hierarchy:
        return self.proxies.hierarchy

    def forward(self, outputs: dict) -> dict:
        stages = [outputs, *outputs.get("aux_outputs", [])]
        c = self.curvature()
        # One projection call for all stages: [S, B, Q, hidden] -> [S, B, Q, D].
        emb = self.embed_head(torch.stack([s["query_embed"] for s in stages]), c)
        proxies = self.proxies(c)
        for s, e in zip(stages, emb.unbind(0)):
            s["hyp_embed"] = e
            s["hyp_proxies"] = proxies
            s["hyp_curvature"] = c
        outputs["hyp_embed_stages"] = emb  # [S, B, Q, D], final stage first: L_hyp of all stages at once
        return outputs

    def distances(self, emb: Tensor, proxies: Tensor, dense: bool = False) -> Tensor:
        """``[..., D]`` embeddings x ``[P, D]`` proxies -> ``[..., P]`` distances (``dense``: without
        data-dependent control flow, for export)."""
        from .lorentz import pairwise_dist

        flat = emb.reshape(-1, emb.shape[-1])
        return pairwise_dist(flat, proxies, self.curvature(), dense).reshape(*emb.shape[:-1], proxies.shape[0])


def build_hyperbolic_branch(
    cfg, hidden_dim: int, class_names: list[str], thing_names: list[str], hierarchy_file: str,
) -> tuple[HyperbolicBranch, HierarchicalProxyAnchorLoss]:
    """The branch and its loss from ``MODEL.HYP2FORMER.*``."""
    h = cfg.MODEL.HYP2FORMER
    hierarchy = load_hierarchy(h.HIERARCHY or hierarchy_file, class_names, thing_names)
    eh = h.EMBED_HEAD
    if eh.DIM < 1:
        raise ValueError(f"MODEL.HYP2FORMER.EMBED_HEAD.DIM must be >= 1, got {eh.DIM}")
    head = HYP2FORMER_EMBEDDING_HEAD_REGISTRY.get(eh.NAME)(
        in_dim=hidden_dim, dim=eh.DIM, projection=eh.PROJECTION, learn_scale=eh.LEARN_SCALE
    )
    proxies = HierarchicalProxies(hierarchy, eh.DIM, init_std=h.PROXY_INIT_STD or None)
    branch = HyperbolicBranch(head, proxies, Curvature(h.CURVATURE, h.LEARN_CURVATURE))
    lc = h.LOSS
    loss = HierarchicalProxyAnchorLoss(
        hierarchy, alpha_leaf=lc.ALPHA_LEAF, alpha_anc=lc.ALPHA_ANC, delta=lc.DELTA,
        leaf_only=lc.LEAF_ONLY, exclude_root=lc.EXCLUDE_ROOT, use_ignored=lc.USE_IGNORED,
    )
    return branch, loss
