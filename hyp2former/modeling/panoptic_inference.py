"""Panoptic inference: turn per-query classes and masks into one panoptic map.

Mask2Former's rule, vectorised: keep queries whose label is not no-object and whose score
exceeds ``object_mask_threshold``; every pixel goes to the kept query with the largest
``score * mask_prob``; a segment survives when its won area (where its own mask is ≥ 0.5) is
non-empty and won area / original area ≥ ``overlap_threshold``; segments of the same stuff
class merge into one.

Extra segments (Hyp2Former's ``unknown`` instances) join the same competition through
``extra``: a selection of queries with their own labels and scores, decided by an inference
hook before the merge. A selection may cap its own segments (``max_segments``): then a first
competition (of the known and all extra queries, on the same output-resolution masks) finds
the extra queries that would win a segment, and only the ``max_segments`` of them with the
highest ``rank`` enter the real one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from hyp2former_runtime.segments import segments_info

from .segment_cap import compete, surviving_queries

__all__ = ["PanopticInference", "QuerySelection"]


def _top_ranked(candidates: Tensor, rank: Tensor, k: int) -> Tensor:
    """``[..., Q]`` bool: the (at most) ``k`` candidates of highest ``rank`` along the last dim."""
    ranked = torch.where(candidates, rank.float(), -math.inf)
    top = ranked.topk(min(max(k, 0), ranked.shape[-1]), dim=-1).indices
    return torch.zeros_like(candidates).scatter(-1, top, torch.ones_like(top, dtype=torch.bool)) & candidates


def _check_mask_index(keep: Tensor, mask_index: Tensor) -> None:
    if int(keep[mask_index].sum()) != int(keep.sum()):
        raise ValueError("mask_index must hold every query kept by the known or extra selection")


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
            highest ``rank`` first among those that would survive the mask competition
            (:meth:`PanopticInference.cap_extra`); ``None``: no cap.
    """

    keep: Tensor
    labels: Tensor
    scores: Tensor
    rank: Tensor | None = None
    max_segments: int | None = None

    def image(self, b: int) -> QuerySelection:
        """The ``[Q]`` selection of image ``b`` of a ``[B, Q]`` batch."""
        return QuerySelection(self.keep[b], self.labels[b], self.scores[b],
                              None if self.rank is None else self.rank[b], self.max_segments)

    def capped(self) -> QuerySelection:
        """The same selection with ``max_segments`` applied to the queries themselves, before
        any competition: the ``max_segments`` kept queries of highest rank (``TOP_K_SCOPE
        queries``, the paper's order)."""
        if self.max_segments is None:
            return self
        keep = _top_ranked(self.keep, self.priority, self.max_segments)
        return QuerySelection(keep, self.labels, self.scores, self.rank, None)

    @property
    def priority(self) -> Tensor:
        """``rank``, or ``scores`` when no rank is given."""
        return self.scores if self.rank is None else self.rank

    def only(self, queries: Tensor) -> QuerySelection:
        """The selection restricted to ``queries`` (``[N]`` long indices, one image)."""
        keep = torch.zeros_like(self.keep)
        keep[queries] = True
        return QuerySelection(keep & self.keep, self.labels, self.scores, self.rank, None)


class PanopticInference(nn.Module):
    """Vectorised panoptic merge.

    Args:
        num_classes: ``K`` known classes; logits have ``K + 1`` entries (no-object last).
        thing_ids: contiguous ids of thing classes (``unknown_id``, if set, is a thing too).
        object_mask_threshold: min known-class score of a kept query.
        overlap_threshold: min won area / original area of a segment.
        unknown_id: contiguous id of the ``unknown`` class, ``None`` in closed mode.
    """

    def __init__(
        self,
        num_classes: int,
        thing_ids: list[int],
        object_mask_threshold: float = 0.8,
        overlap_threshold: float = 0.8,
        unknown_id: int | None = None,
    ) -> None:
        super().__init__()
        if not 0.0 <= object_mask_threshold <= 1.0:
            raise ValueError(f"object_mask_threshold must be in [0, 1], got {object_mask_threshold}")
        if not 0.0 <= overlap_threshold <= 1.0:
            raise ValueError(f"overlap_threshold must be in [0, 1], got {overlap_threshold}")
        if unknown_id is not None and unknown_id == num_classes:
            raise ValueError(f"unknown_id must differ from the no-object index {num_classes}")
        bad = [t for t in thing_ids if not 0 <= t < num_classes]
        if bad:
            raise ValueError(f"thing_ids {bad} outside [0, {num_classes})")
        self.num_classes = num_classes
        self.object_mask_threshold = object_mask_threshold
        self.overlap_threshold = overlap_threshold
        self.unknown_id = unknown_id
        n_ids = max(num_classes, (unknown_id or 0)) + 1
        is_thing = torch.zeros(n_ids, dtype=torch.bool)
        is_thing[list(thing_ids)] = True
        if unknown_id is not None:
            is_thing[unknown_id] = True
        self.register_buffer("is_thing", is_thing, persistent=False)

    def select_known(self, mask_cls: Tensor) -> QuerySelection:
        """``mask_cls`` ``[Q, K+1]`` logits -> the known queries kept by the threshold."""
        scores, labels = mask_cls.float().softmax(-1).max(-1)
        keep = labels.ne(self.num_classes) & (scores > self.object_mask_threshold)
        return QuerySelection(keep, labels, scores)

    def forward(
        self, mask_cls: Tensor, mask_pred: Tensor, extra: QuerySelection | None = None,
        known: QuerySelection | None = None, mask_index: Tensor | None = None,
        competition: tuple[Tensor, Tensor, Tensor] | None = None,
    ) -> tuple[Tensor, list[dict]]:
        """
        Args:
            mask_cls: ``[Q, K+1]`` class logits of one image.
            mask_pred: ``[Q, H, W]`` mask logits at output resolution.
            extra: more queries (e.g. unknowns) with their labels/scores; they override the
                known selection where both keep a query.
            known: ``select_known(mask_cls)`` when the caller already has it.
            mask_index: ``[N]`` sorted query indices when ``mask_pred`` ``[N, H, W]`` holds only
                those queries' masks (at least every query kept by ``known`` or ``extra``).
            competition: the :func:`~.segment_cap.compete` result of exactly the kept queries
                (in query order) on these masks with these scores, when the caller has it
                (:meth:`cap_extra_with_competition` returns it when every candidate survives).

        Returns:
            ``panoptic_seg [H, W]`` int32 (0 = void) and ``segments_info``: per segment
            ``{"id", "category_id", "isthing", "score", "area", "query"}`` (contiguous category ids;
            ``query``: index of the segment's first query), and ``"unknown"`` (``True`` for the
            unknown segments) when the model has an ``unknown`` class.
        """
        sel = known if known is not None else self.select_known(mask_cls)
        if extra is not None and extra.max_segments is not None:
            if mask_index is not None:
                raise ValueError("cap the extra selection (cap_extra) before passing mask_index")
            extra = self.cap_extra(mask_pred, extra, sel)
        keep, labels, scores = self._merged(sel, extra)
        h, w = mask_pred.shape[-2:]
        panoptic = torch.zeros((h, w), dtype=torch.int32, device=mask_pred.device)
        idx = keep.nonzero().squeeze(1)
        if idx.numel() == 0:
            return panoptic, []
        cur_scores, cur_labels = scores[idx], labels[idx]
        rows = idx
        if mask_index is not None:
            rows = torch.searchsorted(mask_index, idx).clamp_max(mask_index.numel() - 1)
            if not torch.equal(mask_index[rows], idx):
                raise ValueError("mask_index must hold every query kept by the known or extra selection")
        if competition is not None:
            winner, won_fg, valid = competition
        elif rows.numel() == mask_pred.shape[0]:  # rows are sorted and unique: all masks, in order (no copy)
            winner, won_fg, valid = self._compete(mask_pred, cur_scores)
        else:
            winner, won_fg, valid = self._compete(mask_pred[rows], cur_scores, overwrite=True)
        if not bool(valid.any()):
            return panoptic, []
        panoptic, first, area = self.number(winner, won_fg, valid, cur_labels)
        return panoptic, segments_info(first, cur_labels, self.is_thing[cur_labels], cur_scores.float(), area, idx,
                                       unknown_id=self.unknown_id)

    def number(self, winner: Tensor, won_fg: Tensor, valid: Tensor, labels: Tensor,
               onehot: bool = False) -> tuple[Tensor, Tensor, Tensor]:
        """Segments from a competition's result (:func:`~.segment_cap.compete`) of ``N`` rows:
        things one per row, stuff one per class, numbered ``1..`` in the order of their first
        row. Fixed shapes, no data-dependent control flow (the exported post-processing runs it).

        Args:
            winner: ``[H, W]`` long, the winning row of each pixel.
            won_fg: ``[H, W]`` bool, the winner's mask covers the pixel.
            valid: ``[N]`` bool, the rows that make a segment.
            labels: ``[N]`` long, contiguous class ids.
            onehot: count areas without a scatter-add (:func:`~.segment_cap.compete`).

        Returns:
            ``panoptic [H, W]`` int32 (0 = void), ``first [N]`` int32 (the id of the segment each
            row opens, 0 for the others) and ``area [N]`` long (the area of each row's segment).
        """
        n = valid.shape[0]
        rows = torch.arange(n, device=valid.device)
        thing = self.is_thing[labels]
        same = ((labels[:, None] == labels[None, :]) & ~thing[:, None]) | (rows[:, None] == rows[None, :])
        same = same & valid[:, None] & valid[None, :]  # [N, N]: row j belongs to row i's segment
        opens = valid & ~(same & (rows[:, None] < rows[None, :])).any(0)
        first = opens.to(torch.int32).cumsum(0).to(torch.int32) * opens
        segment = torch.where(same & opens[:, None], first[:, None], 0).amax(0)  # [N]: each row's segment id
        panoptic = torch.where(won_fg, segment[winner], 0).to(torch.int32)
        if onehot:  # [N, H, W] comparisons; rows outside a segment get 0
            area = (panoptic[None] == segment[:, None, None]).flatten(1).sum(1) * (segment > 0)
            return panoptic, first, area
        flat = panoptic.flatten().long()
        areas = torch.zeros(n + 1, dtype=torch.long, device=flat.device).index_add_(
            0, flat, torch.ones((), dtype=torch.long, device=flat.device).expand(flat.numel()))
        return panoptic, first, areas[segment.long()]

    @staticmethod
    def _merged(known: QuerySelection, extra: QuerySelection | None) -> tuple[Tensor, Tensor, Tensor]:
        """``keep, labels, scores`` ``[Q]`` of the known selection with ``extra`` on top."""
        if extra is None:
            return known.keep, known.labels, known.scores
        labels = torch.where(extra.keep, extra.labels, known.labels)
        scores = torch.where(extra.keep, extra.scores.to(known.scores), known.scores)
        return known.keep | extra.keep, labels, scores

    def _compete(self, logits: Tensor, scores: Tensor, overwrite: bool = False,
                 keep: Tensor | None = None, onehot: bool = False) -> tuple[Tensor, Tensor, Tensor]:
        """The mask competition of ``N`` queries (:func:`~.segment_cap.compete` at this module's
        overlap threshold)."""
        return compete(logits, scores, self.overlap_threshold, overwrite, keep, onehot)

    def dense(self, mask_cls: Tensor, mask_pred: Tensor, extra: QuerySelection | None,
              known: QuerySelection) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor, Tensor]:
        """:meth:`forward` at fixed shapes, on every query's mask, with per-query outputs: the
        exported post-processing (no data-dependent shapes or branches). The same segments
        as :meth:`forward` (which competes only the kept queries' masks).

        Args:
            mask_cls: ``[Q, K+1]`` class logits of one image.
            mask_pred: ``[Q, H, W]`` mask logits at output resolution.
            extra: the inference hook's ``[Q]`` selection, or ``None``.
            known: ``select_known(mask_cls)``.

        Returns:
            ``panoptic [H, W]`` int32, and per query ``[Q]``: ``first`` int32 (the id of the
            segment the query opens, 0 for the others), ``category`` long, ``isthing`` bool,
            ``score`` float and ``area`` long (of the query's segment) — the arguments of
            :func:`hyp2former_runtime.segments.segments_info`.
        """
        if extra is not None and extra.max_segments is not None:
            extra = self.cap_extra(mask_pred, extra, known, onehot=True)
        keep, labels, scores = self._merged(known, extra)
        winner, won_fg, valid = self._compete(mask_pred, scores, keep=keep, onehot=True)
        panoptic, first, area = self.number(winner, won_fg, valid, labels, onehot=True)
        return panoptic, first, labels, self.is_thing[labels], scores.float(), area

    def cap_extra(self, mask_pred: Tensor, extra: QuerySelection, known: QuerySelection,
                  mask_index: Tensor | None = None, onehot: bool = False) -> QuerySelection:
        """Apply ``extra.max_segments``: run the competition of the known and extra queries on
        ``mask_pred`` and keep, of the extra queries that survive it, the ``max_segments`` with
        the highest ``rank``. Returns the extra selection without a cap; the known queries then
        face only those in the real competition.

        ``mask_pred`` is ``[Q, H, W]``, or ``[N, H, W]`` for the sorted queries ``mask_index``
        (which must hold every query of both selections). The model passes output-resolution
        masks, the ones the real competition uses, so that this first competition keeps
        exactly the segments the real one would keep without the cap (coarser masks drop
        small segments that survive at full resolution). ``onehot``: see
        :func:`~.segment_cap.compete` (the exported post-processing).
        """
        return self.cap_extra_with_competition(mask_pred, extra, known, mask_index, onehot)[0]

    def cap_extra_with_competition(
        self, mask_pred: Tensor, extra: QuerySelection, known: QuerySelection, mask_index: Tensor | None = None,
        onehot: bool = False,
    ) -> tuple[QuerySelection, tuple[Tensor, Tensor, Tensor] | None]:
        """:meth:`cap_extra`, and its first competition's result when that competition is the
        real one: ``mask_index`` holds exactly the kept known and extra queries and every
        candidate survives (pass it to :meth:`forward` as ``competition``); else ``None``."""
        if extra.max_segments is None:
            return extra, None
        keep, _, scores = self._merged(known, extra)
        # Queries in neither selection get score -1, so they win no pixel (every competing
        # query's score * mask prob is >= 0) and are never valid.
        comp = torch.where(keep, scores, -1.0)
        if mask_index is None:
            _, _, valid = self._compete(mask_pred, comp, onehot=onehot)
            return self._survivors(valid, extra), None
        _check_mask_index(keep, mask_index)
        first = self._compete(mask_pred, comp[mask_index])
        valid = torch.zeros_like(keep)
        valid[mask_index] = first[2]
        capped = self._survivors(valid, extra)
        same = bool(keep[mask_index].all()) and torch.equal(capped.keep, extra.keep)
        return capped, first if same else None

    def cap_extra_lowres(self, low_masks: Tensor, extra: QuerySelection, known: QuerySelection,
                         mask_index: Tensor, out_hw: tuple[int, int]) -> QuerySelection | None:
        """:meth:`cap_extra` from the low-resolution masks: the same selection, without
        upsampling every candidate (:func:`~.segment_cap.surviving_queries`; the caller checks
        :func:`~.segment_cap.applies`). ``None`` where the masks' bounds show the full-resolution
        route to be the cheaper one (the caller takes it; the answer is the same).

        ``low_masks`` ``[N, h, w]``: the mask logits of the sorted queries ``mask_index`` (every
        query of both selections), at 1/4 of the padded input; ``out_hw``: the output size.
        """
        if extra.max_segments is None:
            return extra
        keep, _, scores = self._merged(known, extra)
        _check_mask_index(keep, mask_index)
        rows = keep[mask_index].nonzero().squeeze(1)
        survivors = surviving_queries(low_masks[rows], scores[mask_index[rows]], out_hw, self.overlap_threshold,
                                      fallback=False)
        if survivors is None:
            return None
        valid = torch.zeros_like(keep)
        valid[mask_index[rows]] = survivors
        return self._survivors(valid, extra)

    @staticmethod
    def _survivors(valid: Tensor, extra: QuerySelection) -> QuerySelection:
        """The ``max_segments`` extra queries of highest rank among the ``valid`` ones."""
        survivors = _top_ranked(valid & extra.keep, extra.priority, extra.max_segments)
        return QuerySelection(survivors, extra.labels, extra.scores, extra.rank, None)
