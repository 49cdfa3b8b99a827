"""The merge stage: a mask competition's result (:class:`~.competition.Competition`) becomes the
panoptic map with its ``segments_info`` (things one segment per query, stuff one per class); and
the competition and merge of one image at fixed shapes for the exported graph
(:func:`merge_dense`), with the same competition (:func:`~.competition.compete`) and numbering
(:func:`number_segments`).

The two forms share every computation but the choice of rows: the eager stages compete only the
kept queries (``nonzero``, a data-dependent shape) and upsample them band by band (a loop whose
length depends on the sizes), and count areas by scatter-adds; an exported graph can hold none
of these, so :func:`merge_dense` competes every query with the dropped ones held below any
value (``keep``) and counts areas by comparisons (``onehot``), at ``Q`` masks' cost instead of the
kept ones'. The eager form is the one inference runs; the export's outputs are tested equal to it.
"""

from __future__ import annotations

import torch
from torch import Tensor

from hyp2former_runtime.segments import segments_info

from .competition import Competition, compete
from .selection import QuerySelection, merged

__all__ = ["merge_dense", "merge_segments", "number_segments"]


def merge_segments(competition: Competition, is_thing: Tensor,
                   unknown_id: int | None) -> tuple[Tensor, list[dict]]:
    """One image's panoptic segments from its competition (:func:`~.competition.compete_selection`).

    Args:
        competition: the competing queries, their labels and scores, and who won each pixel.
        is_thing: ``[C]`` bool by contiguous class id (``unknown`` a thing).
        unknown_id: contiguous id of the ``unknown`` class, ``None`` in closed mode.

    Returns:
        ``panoptic_seg [H, W]`` int32 (0 = void) and ``segments_info``: per segment
        ``{"id", "category_id", "isthing", "score", "area", "query"}`` (contiguous category ids;
        ``query``: index of the segment's first query), and ``"unknown"`` (``True`` for the
        unknown segments) when the model has an ``unknown`` class.
    """
    c = competition
    if not bool(c.valid.any()):
        return torch.zeros(c.winner.shape, dtype=torch.int32, device=c.winner.device), []
    panoptic, first, area = number_segments(is_thing, c.winner, c.won_fg, c.valid, c.labels)
    return panoptic, segments_info(first, c.labels, is_thing[c.labels], c.scores.float(), area, c.queries,
                                   unknown_id=unknown_id)


def merge_dense(mask_pred: Tensor, known: QuerySelection, unknown: QuerySelection | None, is_thing: Tensor,
                overlap_threshold: float) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor, Tensor]:
    """The competition and :func:`merge_segments` at fixed shapes, on every query's mask, with
    per-query outputs: the exported post-processing (no data-dependent shapes or branches). The
    same segments as the eager stages, the unknown selection's cap included (applied as
    :func:`~.competition.compete_selection` applies it: the candidates compete, then the kept ones).

    Args:
        mask_pred: ``[Q, H, W]`` mask logits at output resolution.
        known, unknown: ``[Q]`` selections (``unknown``: ``None``, or with or without a cap).

    Returns:
        ``panoptic [H, W]`` int32, and per query ``[Q]``: ``first`` int32 (the id of the
        segment the query opens, 0 for the others), ``category`` long, ``isthing`` bool,
        ``score`` float and ``area`` long (of the query's segment) — the arguments of
        :func:`hyp2former_runtime.segments.segments_info`.
    """
    if unknown is not None and unknown.max_segments is not None:
        keep, _, scores = merged(known, unknown)
        # Queries in neither selection get score -1, so they win no pixel (every competing
        # query's score * mask prob is >= 0) and are never valid.
        _, _, valid = compete(mask_pred, torch.where(keep, scores, -1.0), overlap_threshold, onehot=True)
        unknown = unknown.survivors(valid)
    keep, labels, scores = merged(known, unknown)
    winner, won_fg, valid = compete(mask_pred, scores, overlap_threshold, keep=keep, onehot=True)
    panoptic, first, area = number_segments(is_thing, winner, won_fg, valid, labels, onehot=True)
    return panoptic, first, labels, is_thing[labels], scores.float(), area


def number_segments(is_thing: Tensor, winner: Tensor, won_fg: Tensor, valid: Tensor, labels: Tensor,
                    onehot: bool = False) -> tuple[Tensor, Tensor, Tensor]:
    """Segments from a competition's result (:func:`~.competition.compete`) of ``N`` rows: things one per row,
    stuff one per class, numbered ``1..`` in the order of their first row. Fixed shapes, no
    data-dependent control flow (the exported post-processing runs it).

    Args:
        is_thing: ``[C]`` bool by contiguous class id.
        winner: ``[H, W]`` long, the winning row of each pixel.
        won_fg: ``[H, W]`` bool, the winner's mask covers the pixel.
        valid: ``[N]`` bool, the rows that make a segment.
        labels: ``[N]`` long, contiguous class ids.
        onehot: count areas without a scatter-add (:func:`~.competition.compete`).

    Returns:
        ``panoptic [H, W]`` int32 (0 = void), ``first [N]`` int32 (the id of the segment each
        row opens, 0 for the others) and ``area [N]`` long (the area of each row's segment).
    """
    n = valid.shape[0]
    rows = torch.arange(n, device=valid.device)
    thing = is_thing[labels]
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
