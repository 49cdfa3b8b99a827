"""The segment cap decided from low-resolution masks gives the full-resolution competition's
answer: blobs, noise, thin segments, exact ties, crops; and it does less work where masks are
confident."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st

from hyp2former.modeling.postprocess.competition import compete
from hyp2former.modeling.postprocess.segment_cap import applies, surviving_queries

THR = 0.8


def _full(low: torch.Tensor, scores: torch.Tensor, hw: tuple[int, int]) -> torch.Tensor:
    h, w = low.shape[-2:]
    up = F.interpolate(low[None], size=(4 * h, 4 * w), mode="bilinear", align_corners=False)[0]
    return compete(up[:, : hw[0], : hw[1]].clone(), scores, THR)[2]


def _blobs(g: torch.Generator, n: int, h: int, w: int, sharp: float = 3.0) -> torch.Tensor:
    yy, xx = torch.meshgrid(torch.arange(h).float(), torch.arange(w).float(), indexing="ij")
    cy, cx = torch.rand(n, generator=g) * h, torch.rand(n, generator=g) * w
    r = torch.rand(n, generator=g) * min(h, w) / 3 + 0.4
    d = ((yy - cy[:, None, None]) ** 2 + (xx - cx[:, None, None]) ** 2).sqrt()
    return ((r[:, None, None] - d) * sharp).clamp(-30.0, 30.0)  # a trained model's range of logits


def _case(kind: str, seed: int, n: int, h: int, w: int) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    if kind == "blobs":
        low = _blobs(g, n, h, w)
    elif kind == "noise":
        low = torch.randn(n, h, w, generator=g) * 0.5
    elif kind == "thin":  # segments 1-4 output pixels wide: a 1/4-scale decision loses them
        low = torch.full((n, h, w), -4.0)
        for i in range(n):
            r = int(torch.randint(0, h, (1,), generator=g))
            low[i, r, :] = float(torch.rand(1, generator=g)) * 0.6 - 0.1
    else:  # "ties": identical masks with identical scores, and logits exactly 0 on some pixels
        base = _blobs(g, max(n // 2, 1), h, w).round()
        low = torch.cat([base, base])
        return low, torch.full((low.shape[0],), 0.5)
    return low, torch.rand(n, generator=g)


@settings(max_examples=60, deadline=None)
@given(kind=st.sampled_from(["blobs", "noise", "thin", "ties"]), seed=st.integers(0, 10_000),
       n=st.integers(1, 24), hb=st.integers(1, 5), wb=st.integers(1, 5), crop_h=st.integers(0, 31),
       crop_w=st.integers(0, 31))
def test_low_resolution_cap_equals_the_full_competition(kind, seed, n, hb, wb, crop_h, crop_w):
    h, w = 8 * hb, 8 * wb
    low, scores = _case(kind, seed, n, h, w)
    hw = (max(4 * h - crop_h, 1), max(4 * w - crop_w, 1))
    ref = _full(low, scores, hw)
    assert torch.equal(surviving_queries(low, scores, hw, THR, max_share=math.inf), ref), kind  # tiles always
    stats: dict = {}
    got = surviving_queries(low, scores, hw, THR, stats, max_share=0.5)  # the competition where it is cheaper
    assert (got is None) == stats["full"], kind
    assert got is None or torch.equal(got, ref), kind


def test_ties_and_zeros_are_recomputed_exactly_and_confident_masks_cost_less():
    low, scores = _case("ties", 3, 12, 32, 48)
    stats: dict = {}
    assert torch.equal(surviving_queries(low, scores, (128, 192), THR, stats, max_share=math.inf),
                       _full(low, scores, (128, 192)))
    assert stats["exact_tiles"] > 0  # the duplicates tie on every pixel they win
    g = torch.Generator().manual_seed(1)
    low = _blobs(g, 20, 64, 128, sharp=6.0)
    scores = torch.rand(20, generator=g)
    stats = {}
    assert torch.equal(surviving_queries(low, scores, (256, 512), THR, stats), _full(low, scores, (256, 512)))
    # Verified pixels are a small share of candidates x pixels: the cost follows the borders.
    assert not stats["full"] and stats["pairs"] * 24 * 24 < 0.25 * 20 * 256 * 512


def test_undecided_masks_choose_the_full_route_and_lose_nothing():
    """Noise masks leave most (query, tile) pairs undecided: the cost rule hands the work to the
    competition at output resolution (``None``); verifying every tile gives its answer."""
    low, scores = _case("noise", 4, 16, 32, 64)
    ref = _full(low, scores, (128, 256))
    stats: dict = {}
    assert surviving_queries(low, scores, (128, 256), THR, stats) is None and stats["full"]
    assert stats["pairs"] > 0.1 * 16 * 8 * 16  # above the measured break-even share
    assert torch.equal(surviving_queries(low, scores, (128, 256), THR, max_share=math.inf), ref)


def test_a_quarter_scale_decision_gets_the_thin_segment_wrong():
    """Negative control: on a thin segment, deciding on the low-resolution masks themselves (a
    1/4-scale cap) gives another answer than the full competition; the tiles give the full one."""
    low = torch.full((2, 16, 16), -4.0)
    low[0, 5, :] = 0.5  # a line about 3 output pixels thick
    low[1] = -0.3  # a wide weak mask around it
    scores = torch.tensor([0.9, 0.95])
    ref = _full(low, scores, (64, 64))
    quarter = compete(low.clone(), scores, THR)[2]
    assert not torch.equal(quarter, ref)
    assert torch.equal(surviving_queries(low, scores, (64, 64), THR, max_share=math.inf), ref)


@pytest.mark.parametrize("low_hw,padded,image,out,ok", [
    ((32, 64), (128, 256), (120, 250), (120, 250), True),
    ((32, 64), (128, 256), (120, 250), (480, 500), False),  # a second resize to the original size
    ((32, 64), (128, 255), (120, 250), (120, 250), False),  # not a x4 upsampling
])
def test_the_low_resolution_route_applies_only_to_a_x4_upsampling_without_resize(low_hw, padded, image, out, ok):
    assert applies(low_hw, padded, image, out) is ok


def test_the_model_gives_the_same_panoptic_result_by_both_routes_and_without_candidates(monkeypatch):
    """The zoo model on a val_open image, the low-resolution route forced (no size minimum): the
    same segments as with the cap left to the competition at output resolution; a hook that mines
    nothing gives the closed result."""
    from detectron2.data import DatasetCatalog
    from detectron2.modeling import build_model

    import hyp2former
    from hyp2former.modeling.postprocess import QuerySelection, segment_cap

    cfg = hyp2former.load_config("zoo://shapes_ow/hyp2former_mnv2",
                                 ["MODEL.HYP2FORMER.MINING.TOP_K_SCOPE", "segments"])  # the cap runs
    model = build_model(cfg).eval()
    hyp2former.model_zoo.load_checkpoint(model, cfg.MODEL.WEIGHTS)
    image = hyp2former.build_mapper(cfg, False)(DatasetCatalog.get("shapes_ow_first32_val_open")[0])
    monkeypatch.setattr(segment_cap, "MIN_ELEMENTS", 0)
    pp = model.postprocess

    calls = []
    real = segment_cap.surviving_queries
    monkeypatch.setattr(segment_cap, "surviving_queries", lambda *a, **k: calls.append(1) or real(*a, **k))

    class MinesNothing(torch.nn.Module):
        def forward(self, logits, keep, distances):
            b, q = keep.shape
            return QuerySelection(torch.zeros_like(keep), torch.zeros((b, q), dtype=torch.long),
                                  torch.zeros((b, q)), None, 4)

    with torch.no_grad():
        images = model.preprocess([image])
        outputs = model.network_outputs(images)
        low_route = model.inference([image], images, outputs)[0]["panoptic_seg"]
        assert calls  # the low-resolution route ran
        monkeypatch.setattr(segment_cap, "MIN_ELEMENTS", math.inf)  # the cap left to the competition
        full_route = model.inference([image], images, outputs)[0]["panoptic_seg"]
        assert len(calls) == 1
        assert torch.equal(low_route[0], full_route[0]) and low_route[1] == full_route[1]
        # the bounds call the full route cheaper: the model takes it, with the same result
        monkeypatch.setattr(segment_cap, "MIN_ELEMENTS", 0)
        monkeypatch.setattr(segment_cap, "FULL_PATH_SHARE", 0.0)
        by_cost = model.inference([image], images, outputs)[0]["panoptic_seg"]
        assert len(calls) == 2
        assert torch.equal(by_cost[0], full_route[0]) and by_cost[1] == full_route[1]
        hook = pp.mining.hook
        pp.mining.hook = MinesNothing()
        mined_nothing = model.inference([image], images, outputs)[0]["panoptic_seg"]
        pp.mining.hook = None
        closed = model.inference([image], images, outputs)[0]["panoptic_seg"]
        pp.mining.hook = hook
    assert torch.equal(mined_nothing[0], closed[0]) and mined_nothing[1] == closed[1]
