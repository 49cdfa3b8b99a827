"""The cap stage: ``max_segments`` of an unknown selection (``TOP_K_SCOPE segments``) — of the
unknown queries that would win a segment in the mask competition with the known ones, keep the
``max_segments`` of highest rank — decided before the competition, from the low-resolution
masks (:mod:`.segment_cap`), wherever that is exact and measured cheaper.

Elsewhere (small images, a second resize to the original size, masks too undecided for their
bounds, or masks already at output resolution) the selection goes on with its cap, and the
competition stage applies it by the rule's definition (:func:`~.competition.compete_selection`):
the same answer, chosen here by size and cost, never by a flag.
"""

from __future__ import annotations

import torch

from . import segment_cap
from .masks import ImageMasks
from .selection import QuerySelection, merged

__all__ = ["cap_unknowns"]


def cap_unknowns(masks: ImageMasks, known: QuerySelection, unknown: QuerySelection | None,
                 overlap_threshold: float) -> QuerySelection | None:
    """Apply ``unknown.max_segments`` on one image where the low-resolution masks decide it.

    Args:
        masks: the image's masks; known, unknown: its ``[Q]`` selections (``unknown``: ``None``
            without unknowns).

    Returns:
        The unknown selection without a cap where it was decided here (or there was nothing to
        cap), else the selection unchanged, its cap left to the competition.
    """
    if unknown is None or unknown.max_segments is None:
        return unknown
    if not bool(unknown.keep.any()):  # no candidate: nothing to cap
        return unknown.uncapped()
    keep, _, scores = merged(known, unknown)
    idx = keep.nonzero().squeeze(1)
    h, w = masks.out_hw
    if (masks.full is not None or idx.numel() * h * w < segment_cap.MIN_ELEMENTS
            or not segment_cap.applies(masks.low.shape[-2:], masks.padded_hw, masks.image_hw, masks.out_hw)):
        return unknown
    # K counts segments: which candidates would win one at output resolution, decided from the
    # low-resolution masks (the same answer, segment_cap.py). None: the masks' bounds show the
    # competition at output resolution to be cheaper.
    survivors = segment_cap.surviving_queries(masks.low[idx], scores[idx], masks.out_hw, overlap_threshold)
    if survivors is None:
        return unknown
    valid = torch.zeros_like(keep)
    valid[idx] = survivors
    return unknown.survivors(valid)
