"""Unknown mining: panoptic inference hooks that add ``unknown`` segments (paper §3.2,
supplementary "Semantic Unknown Mining").

A hook sees every query of a batch and returns the queries that enter the mask competition as
``unknown``, with their competition scores (:class:`QuerySelection`, batched ``[B, Q]``). All
hooks are vectorised over images, queries and proxies.

* ``closed``: plain Mask2Former, no unknowns.
* ``all_remaining`` (the paper's ablation row 1): every query not kept as known is unknown.
* ``hierarchy`` (the full method): among the queries not kept as known, those whose nearest
  proxy (root excluded) lies in the ``object`` subtree are scored
  ``s(e) = S_div(e) + β·S_hier(e)``; the top ``K`` per image become unknown.

Competition score of an unknown query (``MINING.UNKNOWN_SCORE``): ``"objectness"`` (default)
= ``1 - p(no-object)``, the classifier's belief that the query is a real segment of *some*
class, so that confident known segments still win their pixels; or a constant in ``[0, 1]``.
``K`` defaults to ``ceil(Q / 10)`` (a rule stated in advance, not tuned on open-set data).
"""

from __future__ import annotations

import math

import torch
from detectron2.utils.registry import Registry
from torch import Tensor, nn

from ..hyperbolic.hierarchy import Hierarchy
from .panoptic_inference import QuerySelection

__all__ = [
    "HYP2FORMER_INFERENCE_HOOK_REGISTRY",
    "ClosedWorld",
    "AllRemaining",
    "HierarchyMining",
    "build_inference_hook",
    "mining_scores",
    "DIV_EPS",
]

HYP2FORMER_INFERENCE_HOOK_REGISTRY = Registry("HYP2FORMER_INFERENCE_HOOK")
HYP2FORMER_INFERENCE_HOOK_REGISTRY.__doc__ = """
Panoptic inference hooks, selected by ``MODEL.HYP2FORMER.MINING.MODE`` (the registered name).
A hook is built as ``cls.from_config(cfg, hierarchy, unknown_id)`` and called as
``hook(mask_cls [B, Q, K+1], known_keep [B, Q] bool, distances [B, Q, P] or None)``; it returns
``None`` (no unknowns) or a :class:`QuerySelection` with ``[B, Q]`` fields.
"""

DIV_EPS = 1e-6  # ε of D_i = (d2 - d1) / (σ_i + ε)
NEED_DISTANCES = "needs_distances"


def _unknown_scores(mask_cls: Tensor, unknown_score: str | float) -> Tensor:
    if unknown_score == "objectness":
        return 1.0 - mask_cls.float().softmax(-1)[..., -1]
    return torch.full(mask_cls.shape[:-1], float(unknown_score), device=mask_cls.device)


def _parse_score(value: str) -> str | float:
    if value == "objectness":
        return value
    try:
        v = float(value)
    except ValueError as e:
        msg = f"MODEL.HYP2FORMER.MINING.UNKNOWN_SCORE must be 'objectness' or a number, got {value!r}"
        raise ValueError(msg) from e
    if not 0.0 <= v <= 1.0:
        raise ValueError(f"MODEL.HYP2FORMER.MINING.UNKNOWN_SCORE must be in [0, 1], got {v}")
    return v


@HYP2FORMER_INFERENCE_HOOK_REGISTRY.register()
class ClosedWorld(nn.Module):
    """No unknowns (Mask2Former)."""

    needs_distances = False

    @classmethod
    def from_config(cls, cfg, hierarchy, unknown_id):
        return cls()

    def forward(self, mask_cls: Tensor, known_keep: Tensor, distances: Tensor | None) -> QuerySelection | None:
        return None


@HYP2FORMER_INFERENCE_HOOK_REGISTRY.register()
class AllRemaining(nn.Module):
    """Every query not kept as known enters as ``unknown``."""

    needs_distances = False

    def __init__(self, unknown_id: int, unknown_score: str | float = "objectness") -> None:
        super().__init__()
        self.unknown_id = unknown_id
        self.unknown_score = unknown_score

    @classmethod
    def from_config(cls, cfg, hierarchy, unknown_id):
        return cls(unknown_id, _parse_score(cfg.MODEL.HYP2FORMER.MINING.UNKNOWN_SCORE))

    def forward(self, mask_cls: Tensor, known_keep: Tensor, distances: Tensor | None) -> QuerySelection:
        keep = ~known_keep
        labels = torch.full_like(known_keep, self.unknown_id, dtype=torch.long)
        return QuerySelection(keep, labels, _unknown_scores(mask_cls, self.unknown_score))


def mining_scores(
    distances: Tensor,
    level: Tensor,
    object_mask: Tensor,
    root: int,
    level_scores: Tensor,
    div_sets: Tensor,
    div_weights: Tensor,
    beta: float,
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """The paper's mining scores.

    Args:
        distances: ``[..., P]`` distances of each embedding to every node proxy.
        level: ``[P]`` node levels; object_mask: ``[P]`` the object subtree.
        root: index of the root (excluded from the nearest-proxy search).
        level_scores: ``[L-1]`` ``a_l`` for levels ``0..L-2``.
        div_sets: ``[S, P]`` bool, the proxy sets ``P_i`` (object subtree, level 0, 1, ...).
        div_weights: ``[S]`` ``w_i``.
        beta: weight of ``S_hier``.

    Returns:
        ``(s, object_consistent, S_div, S_hier)``, each ``[...]``.
    """
    d = distances.float()
    root_mask = torch.zeros(d.shape[-1], dtype=torch.bool, device=d.device)
    root_mask[root] = True
    nearest = d.masked_fill(root_mask, math.inf).argmin(-1)
    consistent = object_mask[nearest]
    s_hier = level_scores.to(d)[level[nearest]]  # the root (level L-1) is never nearest
    # Per proxy set P_i: mean and variance by matrix products, two smallest by one topk.
    sets = div_sets.to(d.device)
    w = sets.to(d)  # [S, P]
    count = sets.sum(-1)
    n = count.clamp_min(1).to(d)
    mean = (d @ w.t()) / n  # [..., S]
    var = ((d * d) @ w.t()) / n - mean * mean
    masked = d[..., None, :].masked_fill(~sets, math.inf)  # [..., S, P]
    two = masked.topk(2, dim=-1, largest=False).values  # [..., S, 2]
    gap = torch.where(count >= 2, two[..., 1] - two[..., 0], torch.zeros_like(two[..., 0]))  # a 1-proxy set: 0
    div = gap / (var.clamp_min(0) + DIV_EPS)
    s_div = (div * div_weights.to(d)).sum(-1)
    return s_div + beta * s_hier, consistent, s_div, s_hier


@HYP2FORMER_INFERENCE_HOOK_REGISTRY.register()
class HierarchyMining(nn.Module):
    """Hierarchy-guided unknown mining (the full method).

    Args:
        hierarchy: node structure of the proxies.
        unknown_id: contiguous id given to mined segments.
        level_scores: ``a_l`` for levels ``0..L-2`` (H4: ``(2, 4, 2)``).
        div_weights: ``w_i`` for the object subtree then levels ``0..L-2`` (H4: ``(2, 3, 3, 0.5)``).
        beta: weight of ``S_hier`` (COCO 4, Cityscapes 1).
        top_k: unknowns per image at most.
        unknown_score: competition score, see the module docstring.
    """

    needs_distances = True

    def __init__(
        self,
        hierarchy: Hierarchy,
        unknown_id: int,
        level_scores: list[float],
        div_weights: list[float],
        beta: float,
        top_k: int,
        unknown_score: str | float = "objectness",
    ) -> None:
        super().__init__()
        n_levels = hierarchy.depth - 1  # the root level is excluded
        if len(level_scores) != n_levels:
            raise ValueError(f"MODEL.HYP2FORMER.MINING.LEVEL_SCORES needs {n_levels} values (levels 0..{n_levels - 1} "
                             f"of {hierarchy.source}), got {list(level_scores)}")
        if len(div_weights) != n_levels + 1:
            raise ValueError(f"MODEL.HYP2FORMER.MINING.DIV_WEIGHTS needs {n_levels + 1} values (object subtree + "
                             f"levels 0..{n_levels - 1}), got {list(div_weights)}")
        if top_k < 1:
            raise ValueError(f"MODEL.HYP2FORMER.MINING.TOP_K must be >= 1, got {top_k}")
        sets = [hierarchy.object_mask] + [hierarchy.level == lvl for lvl in range(n_levels)]
        self.register_buffer("div_sets", torch.stack(sets), persistent=False)
        self.register_buffer("level", hierarchy.level.clone(), persistent=False)
        self.register_buffer("object_mask", hierarchy.object_mask.clone(), persistent=False)
        self.register_buffer("level_scores", torch.tensor(level_scores, dtype=torch.float32), persistent=False)
        self.register_buffer("div_weights", torch.tensor(div_weights, dtype=torch.float32), persistent=False)
        self.root = hierarchy.root
        self.unknown_id = unknown_id
        self.beta = beta
        self.top_k = top_k
        self.unknown_score = unknown_score

    @classmethod
    def from_config(cls, cfg, hierarchy, unknown_id):
        m = cfg.MODEL.HYP2FORMER.MINING
        if hierarchy is None:
            raise ValueError("MODEL.HYP2FORMER.MINING.MODE 'HierarchyMining' needs MODEL.HYP2FORMER.HYPERBOLIC_ON")
        k = m.TOP_K if m.TOP_K > 0 else math.ceil(cfg.MODEL.MASK_FORMER.NUM_OBJECT_QUERIES / 10)
        return cls(hierarchy, unknown_id, list(m.LEVEL_SCORES), list(m.DIV_WEIGHTS), m.BETA, k,
                   _parse_score(m.UNKNOWN_SCORE))

    def forward(self, mask_cls: Tensor, known_keep: Tensor, distances: Tensor | None) -> QuerySelection:
        if distances is None:
            raise ValueError("hierarchy mining needs the query-proxy distances")
        s, consistent, _, _ = mining_scores(
            distances, self.level, self.object_mask, self.root, self.level_scores, self.div_sets,
            self.div_weights, self.beta,
        )
        eligible = ~known_keep & consistent  # [B, Q]
        ranked = torch.where(eligible, s, torch.full_like(s, -math.inf))
        k = min(self.top_k, ranked.shape[-1])
        top = ranked.topk(k, dim=-1).indices
        keep = torch.zeros_like(eligible).scatter_(-1, top, True) & eligible
        labels = torch.full_like(keep, self.unknown_id, dtype=torch.long)
        return QuerySelection(keep, labels, _unknown_scores(mask_cls, self.unknown_score))


MODES = {"closed": "ClosedWorld", "all_remaining": "AllRemaining", "hierarchy": "HierarchyMining"}


def build_inference_hook(cfg, hierarchy: Hierarchy | None, unknown_id: int | None) -> nn.Module:
    """The hook named by ``MODEL.HYP2FORMER.MINING.MODE`` (``closed``, ``all_remaining``,
    ``hierarchy``, or any registered class name)."""
    mode = cfg.MODEL.HYP2FORMER.MINING.MODE
    name = MODES.get(mode, mode)
    if name not in HYP2FORMER_INFERENCE_HOOK_REGISTRY:
        raise ValueError(f"MODEL.HYP2FORMER.MINING.MODE must be one of {sorted(MODES)} or a registered hook, "
                         f"got {mode!r}")
    if name != "ClosedWorld" and unknown_id is None:
        raise ValueError(f"MODEL.HYP2FORMER.MINING.MODE {mode!r} needs an `unknown` class in the dataset metadata "
                         "(unknown_contiguous_id)")
    return HYP2FORMER_INFERENCE_HOOK_REGISTRY.get(name).from_config(cfg, hierarchy, unknown_id)
