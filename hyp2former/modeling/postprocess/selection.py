"""Which queries enter the mask competition: :class:`QuerySelection`, the one value that the
pipeline's stages hand on (known selection → inference hook → cap → merge)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

__all__ = ["QuerySelection", "merged", "top_ranked"]


def top_ranked(candidates: Tensor, rank: Tensor, k: int) -> Tensor:
    """``[..., Q]`` bool: the (at most) ``k`` candidates of highest ``rank`` along the last dim."""
    ranked = torch.where(candidates, rank.float(), -math.inf)
    top = ranked.topk(min(max(k, 0), ranked.shape[-1]), dim=-1).indices
    return torch.zeros_like(candidates).scatter(-1, top, torch.ones_like(top, dtype=torch.bool)) & candidates


@dataclass
class QuerySelection:
    """Queries that enter the mask competition.

    Fields are ``[Q]`` for one image or ``[B, Q]`` for a batch (:meth:`image` slices one out).

    Attributes:
        keep: ``[Q]`` bool.
        labels: ``[Q]`` long, contiguous class ids (meaningful where ``keep``).
        scores: ``[Q]`` float, the score used in the competition.
        rank: ``[Q]`` float or ``None``: priority of the kept queries when ``max_segments``
            applies (``None``: ``scores``).
        max_segments: at most this many of the selection's queries become segments: the
            highest ``rank`` first among those that would survive the mask competition (the
            pipeline's cap stage); ``None``: no cap.
        candidates: ``[Q]`` bool or ``None``: the queries the selection chose from before a cap
            was applied to the queries themselves (:meth:`capped`); ``None``: ``keep``. The dense
            anomaly map reads them, so that it does not depend on the cap.
    """

    keep: Tensor
    labels: Tensor
    scores: Tensor
    rank: Tensor | None = None
    max_segments: int | None = None
    candidates: Tensor | None = None

    def image(self, b: int) -> QuerySelection:
        """The ``[Q]`` selection of image ``b`` of a ``[B, Q]`` batch."""
        return QuerySelection(self.keep[b], self.labels[b], self.scores[b],
                              None if self.rank is None else self.rank[b], self.max_segments,
                              None if self.candidates is None else self.candidates[b])

    @property
    def uncapped_keep(self) -> Tensor:
        """``candidates``, or ``keep`` when no cap was applied to the queries."""
        return self.keep if self.candidates is None else self.candidates

    def capped(self) -> QuerySelection:
        """The same selection with ``max_segments`` applied to the queries themselves, before
        any competition: the ``max_segments`` kept queries of highest rank (``TOP_K_SCOPE
        queries``, the paper's order)."""
        if self.max_segments is None:
            return self
        keep = top_ranked(self.keep, self.priority, self.max_segments)
        return QuerySelection(keep, self.labels, self.scores, self.rank, None, self.uncapped_keep)

    def uncapped(self) -> QuerySelection:
        """The same selection without ``max_segments``."""
        return QuerySelection(self.keep, self.labels, self.scores, self.rank, None, self.candidates)

    def survivors(self, valid: Tensor) -> QuerySelection:
        """The ``max_segments`` kept queries of highest rank among the ``valid [Q]`` ones (those
        that win a segment), without a cap."""
        keep = top_ranked(valid & self.keep, self.priority, self.max_segments)
        return QuerySelection(keep, self.labels, self.scores, self.rank, None, self.uncapped_keep)

    @property
    def priority(self) -> Tensor:
        """``rank``, or ``scores`` when no rank is given."""
        return self.scores if self.rank is None else self.rank

    def only(self, queries: Tensor) -> QuerySelection:
        """The selection restricted to ``queries`` (``[N]`` long indices, one image)."""
        keep = torch.zeros_like(self.keep)
        keep[queries] = True
        return QuerySelection(keep & self.keep, self.labels, self.scores, self.rank, None, self.candidates)


def merged(known: QuerySelection, extra: QuerySelection | None) -> tuple[Tensor, Tensor, Tensor]:
    """``keep, labels, scores`` ``[..., Q]`` of the known selection with ``extra`` on top (the
    extra selection overrides the known one where both keep a query)."""
    if extra is None:
        return known.keep, known.labels, known.scores
    labels = torch.where(extra.keep, extra.labels, known.labels)
    scores = torch.where(extra.keep, extra.scores.to(known.scores), known.scores)
    return known.keep | extra.keep, labels, scores
