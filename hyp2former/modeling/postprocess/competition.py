"""The mask competition and the numbering of its segments: the merge stage's computation.

Every pixel goes to the competing query with the largest ``score · sigmoid(mask logit)`` (the
first on ties); a query makes a segment when its won area where its own mask is ≥ 0.5 is
non-empty and its won area is at least ``overlap_threshold`` of its own mask's area
(Mask2Former's rule). :func:`compete` runs it on masks at output resolution;
:func:`compete_at_output` runs it from the decoder's low-resolution masks, upsampling them band
by band where the output is the ×4 upsampling itself (no second resize): the same values as
upsampling every mask at once (each output row is interpolated from the same two source rows
with the same weights), while only a band of ``N`` masks is in memory
(:class:`~.masks.ImageMasks` picks the route). :func:`number_segments` turns a
competition's result into panoptic ids (things one per query, stuff one per class).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from .resize import masks_at_output

__all__ = ["BAND_ELEMENTS", "STRIDE", "banded_applies", "compete", "compete_at_output", "number_segments"]

STRIDE = 4  # padded input pixels per low-resolution mask pixel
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


def banded_applies(low_hw: tuple[int, int], padded_hw: tuple[int, int], image_hw: tuple[int, int],
                   out_hw: tuple[int, int]) -> bool:
    """Whether :func:`compete_at_output` can upsample band by band: the masks are at
    1 / :data:`STRIDE` of the padded input and the output is the image inside it (no resize)."""
    h, w = low_hw
    return tuple(padded_hw) == (STRIDE * h, STRIDE * w) and tuple(image_hw) == tuple(out_hw)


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


def _compete_banded(low: Tensor, scores: Tensor, overlap_threshold: float,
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
                      image_hw: tuple[int, int], out_hw: tuple[int, int],
                      banded: bool = True) -> tuple[Tensor, Tensor, Tensor]:
    """:func:`compete` of ``N`` queries on their masks at output resolution, from their
    low-resolution logits ``low [N, h, w]`` (upsampled to ``padded_hw``, cropped to
    ``image_hw``, resized to ``out_hw``: :func:`~.resize.masks_at_output`). Band by band where
    :func:`banded_applies` (``banded=False``: never), else on every mask at once; the same result."""
    if banded and banded_applies(low.shape[-2:], padded_hw, image_hw, out_hw):
        return _compete_banded(low, scores, overlap_threshold, image_hw)
    return compete(masks_at_output(low, padded_hw, image_hw, out_hw).float(), scores, overlap_threshold,
                   overwrite=True)


def number_segments(is_thing: Tensor, winner: Tensor, won_fg: Tensor, valid: Tensor, labels: Tensor,
                    onehot: bool = False) -> tuple[Tensor, Tensor, Tensor]:
    """Segments from a competition's result (:func:`compete`) of ``N`` rows: things one per row,
    stuff one per class, numbered ``1..`` in the order of their first row. Fixed shapes, no
    data-dependent control flow (the exported post-processing runs it).

    Args:
        is_thing: ``[C]`` bool by contiguous class id.
        winner: ``[H, W]`` long, the winning row of each pixel.
        won_fg: ``[H, W]`` bool, the winner's mask covers the pixel.
        valid: ``[N]`` bool, the rows that make a segment.
        labels: ``[N]`` long, contiguous class ids.
        onehot: count areas without a scatter-add (:func:`compete`).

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
