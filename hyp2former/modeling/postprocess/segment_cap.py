"""Which queries win a segment in the mask competition, decided from the low-resolution masks.

The segment cap of hierarchy mining (``TOP_K_SCOPE segments``) needs to know which of the known
and candidate queries would survive the mask competition at output resolution
(:func:`~.competition.compete`). Upsampling every candidate's mask to
the output size costs ``N × H × W`` work, most of it on pixels whose outcome the low-resolution
masks already settle. :func:`surviving_queries` gives the same answer at a cost that grows with
the undecided boundary, not with pixels × candidates:

1. **Bounds on tiles.** The output is cut into 16 × 16 tiles. A bilinear ×4 upsampling
   (``align_corners=False``) writes every output pixel of a tile as a convex combination of the
   6 × 6 low-resolution values around it, so their min / max bound the tile's logits, and
   ``score · sigmoid(·)`` of those bounds bound its competition values (all bounds widened by a
   margin far above float rounding). A query whose upper bound lies below another query's lower
   bound wins no pixel of the tile; a tile with one possible winner is settled; a query whose
   bounds do not straddle 0 has a known foreground count there.
2. **Verification of the rest.** For the (query, tile) pairs left — tiles with several possible
   winners, and masks whose border crosses the tile — the tile's logits are upsampled from
   their 6 × 6 window, which equals the full upsampling to within float rounding.
3. **Exact where it is close.** A tile where two competition values, or a logit and 0, are
   nearer than that rounding margin is recomputed from the full-resolution upsampling of the
   queries concerned (``F.interpolate`` of their whole masks, bit for bit the values the full
   path uses), so the answer is the full path's in every case, ties included.

Its preconditions (else the caller takes the full path): masks at 1/4 of the padded input, and
an output size equal to the input size (no second resize to the original image size:
:func:`~.resize.plain_upsampling`). The route is chosen by cost: when the bounds leave more
(query, tile) pairs to verify than the measured break-even share (:data:`FULL_PATH_SHARE`), the
competition at output resolution is the cheaper one: :func:`surviving_queries` answers ``None``
and the caller competes (the same answer).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from .resize import STRIDE, plain_upsampling

__all__ = ["FULL_PATH_SHARE", "MIN_ELEMENTS", "TILE", "applies", "surviving_queries"]


TILE = 16  # output pixels per tile side (4 low-resolution cells)
WINDOW = TILE // STRIDE + 2  # low-resolution rows / columns a tile's pixels interpolate from
MIN_ELEMENTS = 2**23  # candidates x output pixels below which the full competition is cheaper outright
# The route by cost (benchmarks/bench_cap_route.py on a 2-core x86 CPU, 7 mask sets): verifying
# one (query, tile) pair costs about 20 us, the bounds about 0.7 us per (query, tile) and the
# competition at output resolution (masks upsampled band by band) about 1.7 us per (query, tile)
# of 16 x 16 output pixels; the least-squares break-even share is then about 0.05, but the measured
# sets fall on either side of 0.1 with a clear winner (0.02-0.05: tiles, 0.7-0.9: the other
# route), and 0.1 picks the faster route in each. Untrained masks leave most pairs undecided, a
# trained model's decisive masks a few per cent.
FULL_PATH_SHARE = 0.1
REL_MARGIN = 1e-6  # |tile upsampling - full upsampling| <= a few ulps << this x (1 + |logit|)


def applies(low_hw: tuple[int, int], padded_hw: tuple[int, int], image_hw: tuple[int, int],
            out_hw: tuple[int, int]) -> bool:
    """Whether :func:`surviving_queries` answers for masks ``low_hw`` upsampled to ``padded_hw``,
    cropped to ``image_hw`` and shown at ``out_hw``: where that is the plain ×4 upsampling
    (:func:`~.resize.plain_upsampling`) and the masks cover a tile's window."""
    return plain_upsampling(low_hw, padded_hw, image_hw, out_hw) and min(low_hw) >= WINDOW


def _tile_bounds(lp: Tensor, nty: int, ntx: int) -> tuple[Tensor, Tensor]:
    """Min / max ``[N, nty, ntx]`` of each tile's interpolation window (``lp``: the masks
    padded by one replicated row / column, which is how the upsampling clamps at the border)."""
    hi = F.max_pool2d(lp[None], WINDOW, STRIDE)[0][:, :nty, :ntx]
    lo = -F.max_pool2d(-lp[None], WINDOW, STRIDE)[0][:, :nty, :ntx]
    return lo, hi


def _tile_logits(lp: Tensor, q: Tensor, ty: Tensor, tx: Tensor) -> Tensor:
    """Logits ``[P, TILE, TILE]`` of tiles ``(ty, tx)`` of queries ``q``, upsampled from their
    windows. The first row / column of tiles starts its window at the mask's edge (where the
    full upsampling clamps its source coordinate), the others one cell before the tile."""
    ar_w = torch.arange(WINDOW, device=lp.device)
    ar_t = torch.arange(TILE, device=lp.device)
    r0 = torch.where(ty > 0, STRIDE * ty, 1)  # rows of lp (low row r is lp row r + 1)
    c0 = torch.where(tx > 0, STRIDE * tx, 1)
    win = lp[q[:, None, None], (r0[:, None] + ar_w)[:, :, None], (c0[:, None] + ar_w)[:, None, :]]
    up = F.interpolate(win[:, None], size=(STRIDE * WINDOW, STRIDE * WINDOW), mode="bilinear",
                       align_corners=False)[:, 0]
    orow = torch.where(ty > 0, STRIDE, 0)
    ocol = torch.where(tx > 0, STRIDE, 0)
    p = torch.arange(q.numel(), device=lp.device)
    return up[p[:, None, None], (orow[:, None] + ar_t)[:, :, None], (ocol[:, None] + ar_t)[:, None, :]]


def _exact_tile_logits(low: Tensor, q: Tensor, ty: Tensor, tx: Tensor) -> Tensor:
    """The same tiles cut from the full-resolution upsampling of the queries concerned."""
    qs, inv = torch.unique(q, return_inverse=True)
    h, w = low.shape[-2:]
    full = F.interpolate(low[qs][None], size=(STRIDE * h, STRIDE * w), mode="bilinear", align_corners=False)[0]
    pad_h = TILE * int(ty.max()) + TILE - full.shape[1]
    pad_w = TILE * int(tx.max()) + TILE - full.shape[2]
    if pad_h > 0 or pad_w > 0:  # tiles past the padded canvas: those pixels are outside the image
        full = F.pad(full, (0, max(pad_w, 0), 0, max(pad_h, 0)))
    ar = torch.arange(TILE, device=low.device)
    return full[inv[:, None, None], (TILE * ty[:, None] + ar)[:, :, None], (TILE * tx[:, None] + ar)[:, None, :]]


class _Tiles:
    """The tile grid of one competition and the exact per-pixel work on chosen tiles."""

    def __init__(self, low: Tensor, scores: Tensor, out_hw: tuple[int, int]) -> None:
        self.low, self.scores = low, scores.float()
        self.oh, self.ow = out_hw
        self.nty, self.ntx = -(-self.oh // TILE), -(-self.ow // TILE)
        self.lp = F.pad(low[None], (1, 1, 1, 1), mode="replicate")[0]  # [N, h + 2, w + 2]
        self.ar = torch.arange(TILE, device=low.device)
        rows_in = ((TILE * torch.arange(self.nty, device=low.device))[:, None] + self.ar < self.oh).sum(1)
        cols_in = ((TILE * torch.arange(self.ntx, device=low.device))[:, None] + self.ar < self.ow).sum(1)
        self.inside_count = rows_in[:, None] * cols_in[None, :]  # [nty, ntx] output pixels of each tile
        self.exact_tiles = 0

    def logits(self, q: Tensor, ty: Tensor, tx: Tensor, margin: Tensor, competing: Tensor) -> Tensor:
        """Logits ``[P, T, T]`` of the pairs (``q``, tile), exact: upsampled from their windows,
        and from the full upsampling in every tile with a close call (module docstring).
        ``margin``: each pair's logit rounding bound; ``competing``: the pairs whose tile's winner
        is wanted (their competition values are checked for near ties)."""
        vals = _tile_logits(self.lp, q, ty, tx)
        inside = self.inside(ty, tx)
        close = (vals.abs() <= margin[:, None, None]) & inside
        g = ty * self.ntx + tx
        n_tiles = self.nty * self.ntx
        flagged = torch.zeros(n_tiles, dtype=torch.bool, device=vals.device)
        flagged[g[close.flatten(1).any(1)]] = True
        if bool(competing.any()):
            # A competition value's relative error is at most its logit's (d log sigmoid / dv
            # <= 1) plus its own rounding: two values are a close call within twice that.
            wv = self.weighted(vals[competing], q[competing])
            gc = g[competing]
            rel = margin[competing] + REL_MARGIN
            slack = torch.zeros(n_tiles, device=vals.device).index_reduce_(0, gc, rel, "amax", include_self=True)
            top = torch.full((n_tiles, TILE, TILE), -1.0, device=vals.device)
            top.index_reduce_(0, gc, wv, "amax", include_self=True)
            near = inside[competing] & (wv >= top[gc] * (1 - 2 * slack[gc][:, None, None]))
            n_near = torch.zeros((n_tiles, TILE, TILE), dtype=torch.int32, device=vals.device)
            n_near.index_add_(0, gc, near.to(torch.int32))
            flagged |= (n_near > 1).flatten(1).any(1)
        redo = flagged[g]
        if bool(redo.any()):
            vals[redo] = _exact_tile_logits(self.low, q[redo], ty[redo], tx[redo])
            self.exact_tiles += int(flagged.sum())
        return vals

    def inside(self, ty: Tensor, tx: Tensor) -> Tensor:
        """``[P, T, T]``: the tiles' pixels that lie in the output."""
        rows = TILE * ty[:, None] + self.ar < self.oh
        return rows[:, :, None] & (TILE * tx[:, None] + self.ar < self.ow)[:, None, :]

    def weighted(self, v: Tensor, q: Tensor) -> Tensor:
        """Competition values, as :func:`~.competition.compete` makes them: sigmoid, then times the score."""
        return v.sigmoid().mul_(self.scores[q][:, None, None])

    def wins(self, vals: Tensor, q: Tensor, ty: Tensor, tx: Tensor) -> Tensor:
        """``[P, T, T]``: the pixels each pair wins in its tile, among the pairs given for it
        (the largest value wins, the first query on ties, as ``max(0)``)."""
        n_tiles, n = self.nty * self.ntx, self.low.shape[0]
        g = ty * self.ntx + tx
        wv = self.weighted(vals, q)
        best = torch.full((n_tiles, TILE, TILE), -1.0, device=vals.device)
        best.index_reduce_(0, g, wv, "amax", include_self=True)
        is_max = wv == best[g]
        first = torch.full((n_tiles, TILE, TILE), n, dtype=torch.long, device=vals.device)
        first.index_reduce_(0, g, torch.where(is_max, q[:, None, None], n), "amin", include_self=True)
        return is_max & (q[:, None, None] == first[g]) & self.inside(ty, tx)


def surviving_queries(low: Tensor, scores: Tensor, out_hw: tuple[int, int], overlap_threshold: float,
                      stats: dict | None = None, max_share: float | None = None) -> Tensor | None:
    """``valid [N]``: the queries that win a segment in the mask competition of
    :func:`~.competition.compete` on their masks upsampled ×4 (bilinear) and cropped to
    ``out_hw`` — the same answer, without upsampling every mask (module docstring); ``None``
    where the bounds leave so many pairs to verify that the competition itself is cheaper.

    Args:
        low: ``[N, h, w]`` mask logits of the competing queries (1/4 of the padded input).
        scores: ``[N]`` competition scores, ``>= 0``.
        out_hw: ``(H, W)`` output size, ``<= (4h, 4w)``.
        overlap_threshold: min won area / own mask area of a segment.
        stats: if given, filled with the work done (tiles, verified pairs, exact tiles, whether
            the full competition is the cheaper route).
        max_share: the share of (query, tile) pairs that need verifying above which the full
            competition is the cheaper route (``None``: :data:`FULL_PATH_SHARE`, measured;
            ``inf``: always verify tiles).
    """
    n = low.shape[0]
    if n == 0:
        return torch.zeros(0, dtype=torch.bool, device=low.device)
    low = low.float()
    t = _Tiles(low, scores, out_hw)
    lo, hi = _tile_bounds(t.lp, t.nty, t.ntx)
    margin = REL_MARGIN * (1.0 + torch.maximum(lo.abs(), hi.abs()))  # [N, nty, ntx] logit rounding bound
    lo, hi = lo - margin, hi + margin
    s = t.scores[:, None, None]
    lower = torch.sigmoid(lo) * s * (1 - REL_MARGIN)  # relative: sigmoid and product roundings
    upper = torch.sigmoid(hi) * s * (1 + REL_MARGIN)
    active = upper >= lower.amax(0)  # [N, nty, ntx]: may win a pixel of the tile
    fg_all, fg_none = lo >= 0, hi < 0
    uncertain = ~(fg_all | fg_none)
    multi = active.sum(0) > 1  # [nty, ntx]
    # Tiles where several queries may win and one of them may be foreground decide segments
    # (final areas); where every possible winner is background they only move won areas.
    contested = multi & (active & ~fg_none).any(0)
    background = multi & ~contested
    count = t.inside_count

    # Settled by the bounds: foreground counts, and the winner of single-candidate tiles.
    single = active & ~multi
    orig = (fg_all * count).flatten(1).sum(1).to(torch.int32)
    won = (single * count).flatten(1).sum(1).to(torch.int32)
    final = ((single & fg_all) * count).flatten(1).sum(1).to(torch.int32)

    need = (active & contested) | uncertain
    q, ty, tx = need.nonzero(as_tuple=True)
    if stats is not None:
        stats.update(tiles=t.nty * t.ntx, queries=n, pairs=int(q.numel()), exact_tiles=0, full=False)
    if q.numel() > (FULL_PATH_SHARE if max_share is None else max_share) * n * t.nty * t.ntx:
        # Masks undecided on many tiles (e.g. untrained weights, logits near 0 on every pixel,
        # or a model's masks spread over an image far larger than it was trained on): verifying
        # tiles would cost more than the full competition.
        if stats is not None:
            stats["full"] = True
        return None
    if q.numel():
        competing = active[q, ty, tx] & contested[ty, tx]
        vals = t.logits(q, ty, tx, margin[q, ty, tx], competing)
        fg = (vals >= 0) & t.inside(ty, tx)
        unc = uncertain[q, ty, tx]
        orig.index_add_(0, q[unc], fg[unc].flatten(1).sum(1, dtype=torch.int32))
        unc_single = unc & single[q, ty, tx]
        final.index_add_(0, q[unc_single], fg[unc_single].flatten(1).sum(1, dtype=torch.int32))
        c = competing
        wins = t.wins(vals[c], q[c], ty[c], tx[c])
        won.index_add_(0, q[c], wins.flatten(1).sum(1, dtype=torch.int32))
        final.index_add_(0, q[c], (wins & fg[c]).flatten(1).sum(1, dtype=torch.int32))

    # Background tiles add between 0 and all their pixels to each possible winner's won area;
    # only a query whose validity depends on them gets them counted, tile by tile.
    won_hi = won + ((active & background) * count).flatten(1).sum(1).to(torch.int32)
    need_orig = orig * overlap_threshold
    valid = (final > 0) & (won >= need_orig)
    undecided = (final > 0) & ~valid & (won_hi >= need_orig)
    if bool(undecided.any()):
        tiles = background & (active & undecided[:, None, None]).any(0)
        q2, ty2, tx2 = (active & tiles[None]).nonzero(as_tuple=True)
        vals = t.logits(q2, ty2, tx2, margin[q2, ty2, tx2], torch.ones_like(q2, dtype=torch.bool))
        wins = t.wins(vals, q2, ty2, tx2)
        won.index_add_(0, q2, wins.flatten(1).sum(1, dtype=torch.int32))
        valid = (final > 0) & (won >= need_orig)
        if stats is not None:
            stats["background_pairs"] = int(q2.numel())
    if stats is not None:
        stats["exact_tiles"] = t.exact_tiles
    return valid
