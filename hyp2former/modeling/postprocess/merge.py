"""The merge stage: the known and unknown selections' queries compete for pixels and become the
panoptic map with its ``segments_info`` (Mask2Former's rule, :mod:`.competition`); and the same
at fixed shapes for the exported post-processing."""

from __future__ import annotations

import torch
from torch import Tensor

from hyp2former_runtime.segments import segments_info

from .competition import compete, number_segments
from .masks import ImageMasks
from .selection import QuerySelection, merged

__all__ = ["merge_dense", "merge_segments"]


def merge_segments(masks: ImageMasks, known: QuerySelection, unknown: QuerySelection | None, is_thing: Tensor,
                   overlap_threshold: float, unknown_id: int | None,
                   competition: tuple[Tensor, Tensor, Tensor] | None = None) -> tuple[Tensor, list[dict]]:
    """One image's panoptic segments.

    Args:
        masks: the image's masks (:class:`~.masks.ImageMasks`).
        known, unknown: ``[Q]`` selections; the unknown one (without a cap left to apply)
            overrides the known one where both keep a query.
        is_thing: ``[C]`` bool by contiguous class id (``unknown`` a thing).
        competition: the :meth:`~.masks.ImageMasks.compete` result of exactly the kept
            queries (in query order) with their scores, when the cap stage already has it.

    Returns:
        ``panoptic_seg [H, W]`` int32 (0 = void) and ``segments_info``: per segment
        ``{"id", "category_id", "isthing", "score", "area", "query"}`` (contiguous category ids;
        ``query``: index of the segment's first query), and ``"unknown"`` (``True`` for the
        unknown segments) when the model has an ``unknown`` class.
    """
    if unknown is not None and unknown.max_segments is not None:
        raise ValueError("apply the unknown selection's cap (PostProcessor.cap) before the merge")
    keep, labels, scores = merged(known, unknown)
    panoptic = torch.zeros(tuple(masks.out_hw), dtype=torch.int32, device=masks.low.device)
    idx = keep.nonzero().squeeze(1)
    if idx.numel() == 0:
        return panoptic, []
    cur_scores, cur_labels = scores[idx], labels[idx]
    winner, won_fg, valid = competition if competition is not None else masks.compete(idx, cur_scores,
                                                                                      overlap_threshold)
    if not bool(valid.any()):
        return panoptic, []
    panoptic, first, area = number_segments(is_thing, winner, won_fg, valid, cur_labels)
    return panoptic, segments_info(first, cur_labels, is_thing[cur_labels], cur_scores.float(), area, idx,
                                   unknown_id=unknown_id)


def merge_dense(mask_pred: Tensor, known: QuerySelection, unknown: QuerySelection | None, is_thing: Tensor,
                overlap_threshold: float) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor, Tensor]:
    """:func:`merge_segments` at fixed shapes, on every query's mask, with per-query outputs: the
    exported post-processing (no data-dependent shapes or branches). The same segments as
    :func:`merge_segments`, the unknown selection's cap included.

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
