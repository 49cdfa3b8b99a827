"""The cap stage: ``max_segments`` of an unknown selection (``TOP_K_SCOPE segments``) — of the
unknown queries that would win a segment in the mask competition with the known ones, keep the
``max_segments`` of highest rank.

Which queries would win a segment is decided from the low-resolution masks where that is exact
and cheaper (:mod:`.segment_cap`), else by the competition itself at output resolution, whose
result the merge reuses when every candidate survives.
"""

from __future__ import annotations

import torch
from torch import Tensor

from . import segment_cap
from .masks import ImageMasks
from .selection import QuerySelection, merged

__all__ = ["cap_unknowns"]


def cap_unknowns(masks: ImageMasks, known: QuerySelection, unknown: QuerySelection, overlap_threshold: float,
                 low_resolution: bool = True) -> tuple[QuerySelection, tuple[Tensor, Tensor, Tensor] | None]:
    """Apply ``unknown.max_segments`` on one image.

    Args:
        masks: the image's masks; known, unknown: its ``[Q]`` selections.
        low_resolution: allow the low-resolution route (``False``: always the competition at
            output resolution; the same answer).

    Returns:
        The unknown selection without a cap, and the output-resolution competition of the kept
        known and unknown queries when it is also the merge's (every candidate survived), else
        ``None``.
    """
    if unknown.max_segments is None:
        return unknown, None
    if not bool(unknown.keep.any()):  # no candidate: nothing to cap
        return unknown.uncapped(), None
    keep, _, scores = merged(known, unknown)
    idx = keep.nonzero().squeeze(1)
    h, w = masks.out_hw
    if (low_resolution and masks.full is None and idx.numel() * h * w >= segment_cap.MIN_ELEMENTS
            and segment_cap.applies(masks.low.shape[-2:], masks.padded_hw, masks.image_hw, masks.out_hw)):
        # K counts segments: which candidates would win one at output resolution, decided from
        # the low-resolution masks (the same answer, segment_cap.py). None: the masks' bounds
        # show the output-resolution competition below to be cheaper.
        survivors = segment_cap.surviving_queries(masks.low[idx], scores[idx], masks.out_hw, overlap_threshold,
                                                  fallback=False)
        if survivors is not None:
            valid = torch.zeros_like(keep)
            valid[idx] = survivors
            return unknown.survivors(valid), None
    first = masks.compete(idx, scores[idx], overlap_threshold)
    valid = torch.zeros_like(keep)
    valid[idx] = first[2]
    capped = unknown.survivors(valid)
    return capped, first if torch.equal(capped.keep, unknown.keep) else None
