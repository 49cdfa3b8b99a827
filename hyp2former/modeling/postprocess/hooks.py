"""The inference hooks of the unknown-mining stage: which queries become ``unknown`` segments
(paper §3.2, supplementary "Semantic Unknown Mining").

A hook sees every query of a batch and returns the queries that enter the mask competition as
``unknown``, with their competition scores (:class:`~.selection.QuerySelection`, batched
``[B, Q]``); the registry's docstring states the call. All hooks are vectorised over images,
queries and proxies.

* ``closed``: plain Mask2Former, no unknowns.
* ``all_remaining`` (the paper's ablation row 1): every query not kept as known is unknown.
* ``hierarchy`` (the full method): among the queries not kept as known, those whose nearest
  proxy (root excluded) lies in the ``object`` subtree are scored
  ``s(e) = S_div(e) + β·S_hier(e)``; the top ``K`` per image become unknown. By default
  (``MINING.TOP_K_SCOPE = queries``, the paper's rule) the top ``K`` candidates enter the mask
  competition, whatever it then keeps; ``segments`` makes ``K`` count segments instead: all
  object-consistent candidates enter a first competition and the ``K`` survivors with the
  highest ``s`` stay, so that duplicate queries of one object (a Mask2Former decoder spends many
  unmatched queries on them) do not use up the slots. ``docs/tradeoff/`` compares the two on
  ``shapes_ow``, each at its own K chosen on ``val_open_tune``.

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

from ...hyperbolic.hierarchy import Hierarchy
from .selection import QuerySelection

__all__ = [
    "HYP2FORMER_INFERENCE_HOOK_REGISTRY",
    "ClosedWorld",
    "AllRemaining",
    "HierarchyMining",
    "build_inference_hook",
    "DIV_EPS",
]

HYP2FORMER_INFERENCE_HOOK_REGISTRY = Registry("HYP2FORMER_INFERENCE_HOOK")
HYP2FORMER_INFERENCE_HOOK_REGISTRY.__doc__ = """
Panoptic inference hooks, selected by ``MODEL.HYP2FORMER.MINING.MODE`` (the registered name).

A hook is an ``nn.Module`` built as ``cls.from_config(cfg, hierarchy, unknown_id)`` (``hierarchy``:
the hyperbolic branch's :class:`~hyp2former.hyperbolic.Hierarchy` or ``None``; ``unknown_id``:
the contiguous id of ``unknown``) with a class attribute ``needs_distances`` (bool). It is called
once per batch, after the known selection, as

    hook(mask_cls [B, Q, K+1] logits, known_keep [B, Q] bool, distances [B, Q, P] or None)

and returns ``None`` (no unknowns) or a :class:`~hyp2former.modeling.postprocess.QuerySelection`
with ``[B, Q]`` fields: ``keep`` (the queries that enter the mask competition as unknown; they
override the known selection where both keep a query), ``labels`` (``unknown_id``), ``scores``
(their competition scores, in ``[0, 1]``) and, to have the pipeline's cap stage keep only the
``max_segments`` of them with the highest ``rank`` among those that win a segment, ``rank`` and
``max_segments``. The hook computes on the batch; it never sees masks at output resolution.
"""

DIV_EPS = 1e-6  # ε of D_i = (d2 - d1) / (σ_i + ε)
SET_FAR = 1e30  # distance given to the non-members of a proxy set (above any real distance)


def _unknown_scores(mask_cls: Tensor, unknown_score: str | float) -> Tensor:
    if unknown_score == "objectness":
        return 1.0 - mask_cls.float().softmax(-1)[..., -1]
    return torch.full(mask_cls.shape[:-1], float(unknown_score), device=mask_cls.device)


def _parse_score(value: str | float | None) -> str | float:
    """``MINING.UNKNOWN_SCORE``: ``None`` / ``'objectness'`` -> ``'objectness'``; a number (or a
    numeric string) in ``[0, 1]`` -> that float."""
    if value is None or value == "objectness":
        return "objectness"
    if isinstance(value, bool):
        raise ValueError(f"MODEL.HYP2FORMER.MINING.UNKNOWN_SCORE must be 'objectness' or a number, got {value!r}")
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
        top_k_scope: ``"queries"`` (default, the paper's rule): the ``top_k`` candidates by
            ``s`` enter the competition, whatever it then keeps; ``"segments"``: every
            object-consistent candidate enters the mask competition and, of those that win a
            segment, the ``top_k`` with the highest ``s`` stay (duplicate queries of one object,
            or of a known segment, do not use up the K slots).
    """

    needs_distances = True
    SCOPES = ("segments", "queries")

    def __init__(
        self,
        hierarchy: Hierarchy,
        unknown_id: int,
        level_scores: list[float],
        div_weights: list[float],
        beta: float,
        top_k: int,
        unknown_score: str | float = "objectness",
        top_k_scope: str = "queries",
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
        if top_k_scope not in self.SCOPES:
            raise ValueError(f"MODEL.HYP2FORMER.MINING.TOP_K_SCOPE must be one of {self.SCOPES}, got {top_k_scope!r}")
        sets = torch.stack([hierarchy.object_mask] + [hierarchy.level == lvl for lvl in range(n_levels)])  # [S, P]
        count = sets.sum(-1)
        # Constant tables, so that scoring is a handful of batched ops. The level sets cover every
        # node but the root, so the nearest proxy's level is the level with the smallest d1, and
        # the nearest proxy is object-consistent when the object subtree attains that distance.
        self.register_buffer("level_scores", torch.tensor(level_scores, dtype=torch.float32), persistent=False)
        self.register_buffer("set_mean", (sets.float() / count.clamp_min(1)[:, None]).t().contiguous(),
                             persistent=False)  # [P, S]: d @ set_mean = mean distance per set
        # Non-members sit at SET_FAR (finite, so a 1-proxy set's D_i is 0 · finite = 0, not NaN).
        self.register_buffer("set_far", torch.where(sets, 0.0, SET_FAR), persistent=False)  # [S, P]
        self.register_buffer("div_weights", torch.tensor(div_weights, dtype=torch.float32) * (count >= 2),
                             persistent=False)  # w_i, 0 for a set of fewer than two proxies
        self.unknown_id = unknown_id
        self.beta = beta
        self.top_k = top_k
        self.unknown_score = unknown_score
        self.top_k_scope = top_k_scope

    @classmethod
    def from_config(cls, cfg, hierarchy, unknown_id):
        m = cfg.MODEL.HYP2FORMER.MINING
        if hierarchy is None:
            raise ValueError("MODEL.HYP2FORMER.MINING.MODE 'HierarchyMining' needs MODEL.HYP2FORMER.HYPERBOLIC_ON")
        k = m.TOP_K if m.TOP_K > 0 else math.ceil(cfg.MODEL.MASK_FORMER.NUM_OBJECT_QUERIES / 10)
        return cls(hierarchy, unknown_id, list(m.LEVEL_SCORES), list(m.DIV_WEIGHTS), m.BETA, k,
                   _parse_score(m.UNKNOWN_SCORE), m.TOP_K_SCOPE)

    def scores(self, distances: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """The paper's mining scores.

        Args:
            distances: ``[..., P]`` distances of each embedding to every node proxy.

        Returns:
            ``(s, object_consistent, S_div, S_hier)``, each ``[...]``: ``s = S_div + β·S_hier``;
            object-consistent: the nearest proxy (root excluded) is in the object subtree;
            ``S_hier = a_l`` of that proxy's level; ``S_div = Σ_i w_i (d2_i − d1_i) / (σ_i + ε)``
            over the proxy sets ``P_i`` (object subtree, level 0, 1, ...), ``σ_i`` the
            variance of the distances to ``P_i``.
        """
        d = distances.float()
        two = (d[..., None, :] + self.set_far).topk(2, dim=-1, largest=False).values  # [..., S, 2]: d1, d2
        d1 = two[..., 0]
        nearest_d, nearest_level = d1[..., 1:].min(-1)  # over levels 0..L-2; the lowest level on ties
        consistent = d1[..., 0] <= nearest_d
        s_hier = self.level_scores[nearest_level]
        mean = d @ self.set_mean  # [..., S]
        var = (d * d) @ self.set_mean - mean * mean
        s_div = ((two[..., 1] - d1) / (var.clamp_min(0) + DIV_EPS)) @ self.div_weights
        return s_div + self.beta * s_hier, consistent, s_div, s_hier

    def forward(self, mask_cls: Tensor, known_keep: Tensor, distances: Tensor | None) -> QuerySelection:
        if distances is None:
            raise ValueError("hierarchy mining needs the query-proxy distances")
        s, consistent, _, _ = self.scores(distances)
        eligible = ~known_keep & consistent  # [B, Q]
        labels = torch.full_like(known_keep, self.unknown_id, dtype=torch.long)
        unknown = _unknown_scores(mask_cls, self.unknown_score)
        selection = QuerySelection(eligible, labels, unknown, rank=s, max_segments=self.top_k)
        return selection if self.top_k_scope == "segments" else selection.capped()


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
