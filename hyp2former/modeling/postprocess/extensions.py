"""Two opt-in extensions of the unknown mining. **Neither is the paper's method**; both are off
by default (``MODEL.HYP2FORMER.MINING.MASK_QUALITY`` / ``KNOWN_REJECTION``) and wrap any mining
mode that finds unknowns, without changing its hook.

* :class:`MaskQualityTerm` (``MASK_QUALITY.POWER`` γ, ``MASK_QUALITY.MIN_SCORE`` τ): the
  competition score of an unknown candidate becomes ``objectness · q^γ``, where ``q`` is the
  mean mask probability inside the query's binary mask (Mask2Former's instance mask score, on
  the low-resolution masks, 1/4 of the padded input); candidates whose score is ``≤ τ`` are
  dropped. On ``shapes_ow`` this ``q`` separates true unknowns from the other candidates far
  better than the mining score ``s`` (``docs/diagnostics/``).
* :class:`KnownRejection` (``KNOWN_REJECTION.MEASURE``, ``KNOWN_REJECTION.THRESHOLD``): a kept
  known *thing* query whose uncertainty is above the threshold leaves the known selection, so
  the mining sees it as a candidate like any query not kept (object consistency, ranking and K
  apply to it as to the others). Measures: ``entropy`` of the ``K + 1`` class probabilities
  divided by ``log(K + 1)`` (in ``[0, 1]``), or ``leaf_distance``, the Lorentz distance of the
  query's embedding to the leaf proxy of its predicted class (needs the hyperbolic branch).

Both are options of the pipeline's unknown-mining stage (:class:`~.mining.UnknownMining`), which
composes them with the hook.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from .selection import QuerySelection

__all__ = ["KnownRejection", "MaskQualityTerm", "build_mining_extensions", "mask_quality"]


def mask_quality(mask_logits: Tensor) -> Tensor:
    """``[..., h, w]`` mask logits -> ``[...]`` mean mask probability inside the binary mask
    (``logit > 0``); 0 for an empty mask."""
    binary = (mask_logits > 0).to(mask_logits.dtype)
    inside = (mask_logits.sigmoid() * binary).flatten(-2).sum(-1)
    return (inside / binary.flatten(-2).sum(-1).clamp_min(1.0)).float()


class MaskQualityTerm(nn.Module):
    """Extension (not the paper's): unknown competition score ``objectness · q^power``,
    candidates at or below ``min_score`` dropped.

    Args:
        power: γ ≥ 0 (0: the score is left as the hook gave it).
        min_score: τ in ``[0, 1)`` (0: no candidate is dropped for its score).
    """

    def __init__(self, power: float, min_score: float = 0.0) -> None:
        super().__init__()
        if not (math.isfinite(power) and power >= 0):
            raise ValueError(f"MODEL.HYP2FORMER.MINING.MASK_QUALITY.POWER must be >= 0, got {power}")
        if not 0.0 <= min_score < 1.0:
            raise ValueError(f"MODEL.HYP2FORMER.MINING.MASK_QUALITY.MIN_SCORE must be in [0, 1), got {min_score}")
        self.power = float(power)
        self.min_score = float(min_score)

    def forward(self, selection: QuerySelection, mask_logits: Tensor) -> QuerySelection:
        """``selection`` ``[B, Q]`` (the hook's) and ``mask_logits`` ``[B, Q, h, w]`` -> the
        selection with its scores and candidates changed (rank and K cap kept)."""
        scores = selection.scores.float()
        if self.power > 0:
            scores = scores * mask_quality(mask_logits).pow(self.power)
        passed = scores > self.min_score if self.min_score > 0 else torch.ones_like(selection.keep)
        candidates = None if selection.candidates is None else selection.candidates & passed
        return QuerySelection(selection.keep & passed, selection.labels, scores, selection.rank,
                              selection.max_segments, candidates)


class KnownRejection(nn.Module):
    """Extension (not the paper's): kept known thing queries whose uncertainty is above
    ``threshold`` are taken out of the known selection (and so become mining candidates).

    Args:
        measure: ``"entropy"`` (normalised, in ``[0, 1]``) or ``"leaf_distance"``.
        threshold: reject where the measure is above it.
        is_thing: ``[K]`` bool, the known thing classes (stuff is never rejected).
    """

    MEASURES = ("entropy", "leaf_distance")

    def __init__(self, measure: str, threshold: float, is_thing: Tensor) -> None:
        super().__init__()
        if measure not in self.MEASURES:
            raise ValueError(f"MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.MEASURE must be one of {self.MEASURES} "
                             f"(or '' for off), got {measure!r}")
        if not (math.isfinite(threshold) and threshold >= 0):
            raise ValueError(f"MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.THRESHOLD must be >= 0, got {threshold}")
        self.measure = measure
        self.threshold = float(threshold)
        self.register_buffer("is_thing", is_thing.bool().clone(), persistent=False)

    @property
    def needs_distances(self) -> bool:
        return self.measure == "leaf_distance"

    def uncertainty(self, mask_cls: Tensor, labels: Tensor, distances: Tensor | None) -> Tensor:
        """``[B, Q]``: the measure of each query (``labels``: its predicted known class)."""
        if self.measure == "entropy":
            prob = mask_cls.float().softmax(-1)
            return -(prob * prob.clamp_min(1e-12).log()).sum(-1) / math.log(mask_cls.shape[-1])
        if distances is None:
            raise ValueError("KNOWN_REJECTION.MEASURE 'leaf_distance' needs the query-proxy distances "
                             "(MODEL.HYP2FORMER.HYPERBOLIC_ON)")
        # Node c is the leaf proxy of class c (the hierarchy's node order).
        return distances.float().gather(-1, labels.clamp_max(distances.shape[-1] - 1)[..., None]).squeeze(-1)

    def forward(self, mask_cls: Tensor, known: QuerySelection, distances: Tensor | None) -> QuerySelection:
        """The ``[B, Q]`` known selection without the rejected queries."""
        labels = known.labels.clamp_max(self.is_thing.numel() - 1)
        rejected = known.keep & self.is_thing[labels] & (self.uncertainty(mask_cls, labels, distances)
                                                          > self.threshold)
        return QuerySelection(known.keep & ~rejected, known.labels, known.scores, known.rank, known.max_segments)


def build_mining_extensions(cfg, thing_ids: list[int], num_classes: int, hyperbolic_on: bool
                            ) -> tuple[KnownRejection | None, MaskQualityTerm | None]:
    """The extensions the config turns on (``None`` where off); refuses them in closed mode,
    where no query can become unknown."""
    mi = cfg.MODEL.HYP2FORMER.MINING
    mq, kr = mi.MASK_QUALITY, mi.KNOWN_REJECTION
    mask_term = MaskQualityTerm(mq.POWER, mq.MIN_SCORE) if (mq.POWER > 0 or mq.MIN_SCORE > 0) else None
    rejection = None
    if kr.MEASURE:
        is_thing = torch.zeros(num_classes, dtype=torch.bool)
        is_thing[list(thing_ids)] = True
        rejection = KnownRejection(kr.MEASURE, kr.THRESHOLD, is_thing)
        if rejection.needs_distances and not hyperbolic_on:
            raise ValueError("MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.MEASURE 'leaf_distance' needs "
                             "MODEL.HYP2FORMER.HYPERBOLIC_ON")
    if (mask_term is not None or rejection is not None) and mi.MODE == "closed":
        raise ValueError("MODEL.HYP2FORMER.MINING.MASK_QUALITY / KNOWN_REJECTION act on unknown candidates: they "
                         "need a MINING.MODE that finds unknowns (all_remaining or hierarchy), not 'closed'")
    return rejection, mask_term
