"""The mask competition stage: which query wins each output pixel, and which queries make a
segment, with an unknown selection's cap (``TOP_K_SCOPE segments``) applied when the cap stage
left it to the competition.

Every pixel goes to the competing query with the largest ``score · sigmoid(mask logit)`` (the
first on ties); a query makes a segment when its won area where its own mask is ≥ 0.5 is
non-empty and its won area is at least ``overlap_threshold`` of its own mask's area
(Mask2Former's rule). :func:`compete` runs it on masks at output resolution;
:func:`compete_at_output` runs it from the decoder's low-resolution masks, and chooses its way
by the geometry alone: band by band where the output is the plain ×4 upsampling
(:func:`~.resize.plain_upsampling`; :func:`compete_banded`, the same values as upsampling every
mask at once, while only a band of ``N`` masks is in memory: faster at every measured size,
``benchmarks/bench_mining.py``), else on whole masks (a second resize to the original image).
:func:`compete_selection` is the stage: one image's selections in, a :class:`Competition` out,
for the merge (:mod:`.merge`) to number.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

from .masks import ImageMasks
from .resize import STRIDE, masks_at_output, plain_upsampling
from .selection import QuerySelection, merged

__all__ = ["BAND_ELEMENTS", "Competition", "compete", "compete_at_output", "compete_banded", "compete_masks",
           "compete_selection"]

# Upsampled values per band (N masks x band rows x width): the band's logits, foreground and
# weighted values stay in the cache (4 MiB of float32); measured in benchmarks/bench_mining.py.
BAND_ELEMENTS = 2**20
# Pixels per band from which the winner is found row by row (below, one reduction over the rows
# costs fewer operator calls than N element-wise passes).
ROW_BY_ROW_PIXELS = 2**15


def compete(logits: Tensor, scores: Tensor, overlap_threshold: float,
            overwrite: bool = False, keep: Tensor | None = None, onehot: bool = False) -> tuple[Tensor, Tensor, Tensor]:
    """The mask competition of ``N`` queries on full-resolution masks.

    Args:
        logits: ``[N, H, W]`` mask logits.
        scores: ``[N]`` competition scores.
        overlap_threshold: min won area / own mask area of a segment.
        overwrite: ``logits`` is a float32 copy the caller no longer needs (saves a buffer).
        keep: ``[N]`` bool, the rows that compete (``None``: all). The others get the value
            -1 on every pixel, below any competing value (those are ``>= 0``), so the result
            is the competition of the kept rows alone, at fixed shapes (the exported
            post-processing runs it on every query); ``valid`` is ``False`` for them.
        onehot: count areas by comparing ``winner`` with every row (``N × H × W``) instead of
            a scatter-add: the same counts, as an exported graph must compute them (ONNX
            Runtime's multi-threaded ``ScatterElements`` add loses updates to races).

    Returns:
        ``winner`` ``[H, W]`` (index of the largest ``score * mask prob``, first on ties),
        ``won_fg`` ``[H, W]`` (the winner's own mask prob is >= 0.5) and ``valid`` ``[N]``
        (won area non-empty and >= ``overlap_threshold`` of the query's mask).
    """
    n = logits.shape[0]
    fg = logits >= 0  # mask prob >= 0.5
    # max(0) is several times faster than argmax(0) on CPU; the product is made in place.
    if overwrite and logits.dtype == torch.float32:
        weighted = logits.sigmoid_()
    else:
        weighted = logits.float().sigmoid()
    weighted = weighted.mul_(scores.to(weighted)[:, None, None])
    if keep is not None:
        weighted = torch.where(keep[:, None, None], weighted, -1.0)
    winner = weighted.max(0).indices
    won_fg = torch.gather(fg, 0, winner[None])[0]
    orig_area = fg.flatten(1).sum(1, dtype=torch.int32)  # no int64 copy of the masks
    if onehot:
        won = winner[None] == torch.arange(n, device=winner.device)[:, None, None]  # [N, H, W]
        won_area = won.flatten(1).sum(1, dtype=torch.int32)
        final_area = (won & won_fg[None]).flatten(1).sum(1, dtype=torch.int32)
        valid = (final_area > 0) & (won_area >= orig_area * overlap_threshold)
    else:
        valid = _valid(winner, won_fg, orig_area, overlap_threshold)
    return winner, won_fg, valid if keep is None else valid & keep


def _valid(winner: Tensor, won_fg: Tensor, orig_area: Tensor, overlap_threshold: float) -> Tensor:
    """``[N]``: the rows whose won area is non-empty where their own mask is on and at least
    ``overlap_threshold`` of ``orig_area``, counted by scatter-adds over ``winner [H, W]``."""
    flat = winner.flatten()
    won_area = torch.zeros_like(orig_area).index_add_(
        0, flat, torch.ones((), dtype=torch.int32, device=flat.device).expand(flat.numel()))
    final_area = torch.zeros_like(orig_area).index_add_(0, flat, won_fg.flatten().to(torch.int32))
    # final > 0 implies won > 0 and orig > 0.
    return (final_area > 0) & (won_area >= orig_area * overlap_threshold)


def _first_max(values: Tensor) -> Tensor:
    """``values.max(0).indices`` of ``[N, R, W]`` (the first row on ties), one row at a time: on a
    band that fits in the cache, ``N`` element-wise passes are cheaper than the reduction over
    the outer dimension."""
    n = values.shape[0]
    best = values[0].clone()
    # the narrowest integer type that holds the row index (1-2 bytes written per pixel and row)
    index = torch.zeros(values.shape[1:], dtype=torch.uint8 if n <= 256 else torch.int32, device=values.device)
    better = torch.empty(values.shape[1:], dtype=torch.bool, device=values.device)
    for i in range(1, n):
        torch.gt(values[i], best, out=better)  # strictly greater: an earlier row keeps a tie
        index.masked_fill_(better, i)
        torch.maximum(best, values[i], out=best)
    return index.long()


def compete_banded(low: Tensor, scores: Tensor, overlap_threshold: float,
                    image_hw: tuple[int, int]) -> tuple[Tensor, Tensor, Tensor]:
    """:func:`compete` of ``masks_at_output(low, 4 · low size, image_hw, image_hw)``, computed
    in bands of output rows. Output rows ``[4a, 4b)`` interpolate from low rows ``[a - 1, b + 1)``
    (clamped to the mask): upsampling that slice ×4 gives them with the same source rows and
    weights as the whole mask's upsampling (the scale is 1/4 in both, the weights multiples of
    1/8, exact)."""
    n, h, w = low.shape
    ih, iw = image_hw
    rows = max(1, BAND_ELEMENTS // max(1, n * STRIDE * STRIDE * w))  # low rows per band
    s = scores.to(torch.float32)[:, None, None]
    winner = torch.empty((ih, iw), dtype=torch.long, device=low.device)
    won_fg = torch.empty((ih, iw), dtype=torch.bool, device=low.device)
    orig_area = torch.zeros(n, dtype=torch.int32, device=low.device)
    low = low.float()
    for a in range(0, -(-ih // STRIDE), rows):
        b = min(a + rows, h)
        s0, s1 = max(a - 1, 0), min(b + 1, h)
        up = F.interpolate(low[None, :, s0:s1], size=(STRIDE * (s1 - s0), STRIDE * w), mode="bilinear",
                           align_corners=False)[0]
        r0, r1 = STRIDE * a, min(STRIDE * b, ih)
        off = STRIDE * (a - s0)
        band = up[:, off:off + r1 - r0, :iw]
        fg = band >= 0
        orig_area += fg.flatten(1).sum(1, dtype=torch.int32)
        values = band.sigmoid_().mul_(s)
        idx = _first_max(values) if values[0].numel() >= ROW_BY_ROW_PIXELS else values.max(0).indices
        winner[r0:r1] = idx
        won_fg[r0:r1] = torch.gather(fg, 0, idx[None])[0]
    return winner, won_fg, _valid(winner, won_fg, orig_area, overlap_threshold)


def compete_at_output(low: Tensor, scores: Tensor, overlap_threshold: float, padded_hw: tuple[int, int],
                      image_hw: tuple[int, int], out_hw: tuple[int, int]) -> tuple[Tensor, Tensor, Tensor]:
    """:func:`compete` of ``N`` queries on their masks at output resolution, from their
    low-resolution logits ``low [N, h, w]`` (upsampled to ``padded_hw``, cropped to
    ``image_hw``, resized to ``out_hw``: :func:`~.resize.masks_at_output`): band by band
    (:func:`compete_banded`) where that is the plain ×4 upsampling, else on every mask at once;
    the same result."""
    if plain_upsampling(low.shape[-2:], padded_hw, image_hw, out_hw):
        return compete_banded(low, scores, overlap_threshold, image_hw)
    return compete(masks_at_output(low, padded_hw, image_hw, out_hw).float(), scores, overlap_threshold,
                   overwrite=True)


def compete_masks(masks: ImageMasks, queries: Tensor, scores: Tensor,
                  overlap_threshold: float) -> tuple[Tensor, Tensor, Tensor]:
    """The competition of one image's sorted ``queries [N]`` with competition ``scores [N]`` at
    output resolution: ``winner [H, W]`` (row of ``queries``), ``won_fg [H, W]``, ``valid [N]``;
    on the masks already at output resolution when the image has them, else from the
    low-resolution ones (:func:`compete_at_output`)."""
    if masks.full is not None:
        return compete(masks.full[queries], scores, overlap_threshold, overwrite=True)
    return compete_at_output(masks.low[queries], scores, overlap_threshold, masks.padded_hw, masks.image_hw,
                             masks.out_hw)


@dataclass
class Competition:
    """One image's mask competition, what the merge numbers into segments.

    Attributes:
        queries: ``[N]`` long, the competing queries (sorted); labels: ``[N]`` their contiguous
            class ids; scores: ``[N]`` their competition scores.
        winner: ``[H, W]`` long, the row of ``queries`` that wins each output pixel.
        won_fg: ``[H, W]`` bool, the winner's own mask covers the pixel.
        valid: ``[N]`` bool, the rows that make a segment.
    """

    queries: Tensor
    labels: Tensor
    scores: Tensor
    winner: Tensor
    won_fg: Tensor
    valid: Tensor


def compete_selection(masks: ImageMasks, known: QuerySelection, unknown: QuerySelection | None,
                      overlap_threshold: float) -> tuple[Competition, QuerySelection | None]:
    """The competition stage of one image: the kept known and unknown queries (``[Q]``
    selections; the unknown one overrides the known one where both keep a query) compete.

    An unknown selection that still carries ``max_segments`` (the cap stage left the decision
    to this competition) is capped here by the rule's definition: the candidates compete, the
    ``max_segments`` unknown queries of highest rank among those that win a segment stay, and
    the competition is run again on them when the cap removed any.

    Returns:
        The :class:`Competition` and the unknown selection that entered it (``max_segments``
        applied; ``None`` without one).
    """
    if unknown is not None and unknown.max_segments is not None and not bool(unknown.keep.any()):
        unknown = unknown.uncapped()  # no candidate: nothing to cap
    if unknown is not None and unknown.max_segments is not None:
        keep, labels, scores = merged(known, unknown)
        queries = keep.nonzero().squeeze(1)
        first = compete_masks(masks, queries, scores[queries], overlap_threshold)
        valid = torch.zeros_like(keep)
        valid[queries] = first[2]
        capped = unknown.survivors(valid)
        if torch.equal(capped.keep, unknown.keep):  # every candidate survived: this is the final competition
            return Competition(queries, labels[queries], scores[queries], *first), capped
        unknown = capped
    keep, labels, scores = merged(known, unknown)
    queries = keep.nonzero().squeeze(1)
    if queries.numel() == 0:
        out_hw = tuple(masks.out_hw)
        device = masks.low.device
        nothing = Competition(queries, labels[queries], scores[queries],
                              torch.zeros(out_hw, dtype=torch.long, device=device),
                              torch.zeros(out_hw, dtype=torch.bool, device=device),
                              torch.zeros(0, dtype=torch.bool, device=device))
        return nothing, unknown
    return Competition(queries, labels[queries], scores[queries],
                       *compete_masks(masks, queries, scores[queries], overlap_threshold)), unknown
