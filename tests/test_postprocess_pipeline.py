"""The post-processing pipeline: the ways its stages choose inside themselves give one answer, its
stages compose to its forward, and it stands alone (nothing in it reaches back into the model)."""

from __future__ import annotations

import ast

import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import REPO
from hyp2former.modeling.postprocess import ImageMasks, PostProcessor, QuerySelection, segment_cap
from hyp2former.modeling.postprocess import competition as comp
from hyp2former.modeling.postprocess.anomaly import dense_map
from hyp2former.modeling.postprocess.competition import _first_max, compete, compete_at_output, compete_banded
from hyp2former.modeling.postprocess.resize import masks_at_output, plain_upsampling

K = 5  # classes 0-2 things, 3-4 stuff; no-object 5; unknown 6


def _blobs(g: torch.Generator, n: int, h: int, w: int) -> torch.Tensor:
    yy, xx = torch.meshgrid(torch.arange(h).float(), torch.arange(w).float(), indexing="ij")
    cy, cx = torch.rand(n, generator=g) * h, torch.rand(n, generator=g) * w
    r = torch.rand(n, generator=g) * min(h, w) / 3 + 0.5
    d = ((yy - cy[:, None, None]) ** 2 + (xx - cx[:, None, None]) ** 2).sqrt()
    return ((r[:, None, None] - d) * 3.0).clamp(-30.0, 30.0)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 20), hb=st.integers(1, 6), wb=st.integers(1, 6),
       crop_h=st.integers(0, 40), crop_w=st.integers(0, 40), band=st.sampled_from([2**10, 2**14, 2**20]))
def test_the_banded_competition_equals_the_whole_masks_bit_for_bit(seed, n, hb, wb, crop_h, crop_w, band):
    g = torch.Generator().manual_seed(seed)
    h, w = 8 * hb, 8 * wb
    low = torch.randn(n, h, w, generator=g) * 4 if seed % 3 == 0 else _blobs(g, n, h, w)
    scores = torch.rand(n, generator=g)
    padded = (4 * h, 4 * w)
    image = (max(padded[0] - crop_h, 1), max(padded[1] - crop_w, 1))
    assert plain_upsampling((h, w), padded, image, image)  # the stage takes the bands here
    whole = compete(masks_at_output(low, padded, image, image).float(), scores, 0.8, overwrite=True)
    saved = comp.BAND_ELEMENTS
    comp.BAND_ELEMENTS = band  # a few rows per band, or the whole image in one
    try:
        banded = compete_banded(low, scores, 0.8, image)
        chosen = compete_at_output(low, scores, 0.8, padded, image, image)
    finally:
        comp.BAND_ELEMENTS = saved
    for a, b, c in zip(whole, banded, chosen):
        assert torch.equal(a, b) and torch.equal(a, c)


def test_the_first_row_wins_a_tie_as_max_does():
    v = torch.tensor([[[0.5, 0.2]], [[0.5, 0.7]], [[0.1, 0.7]]])
    assert _first_max(v).tolist() == v.max(0).indices.tolist() == [[0, 1]]


def _selections(g: torch.Generator, q: int, capped: bool) -> tuple[torch.Tensor, QuerySelection | None]:
    logits = torch.randn(q, K + 1, generator=g) * 3
    keep = torch.rand(q, generator=g) < 0.5
    unknown = QuerySelection(keep, torch.full((q,), K + 1), torch.rand(q, generator=g), rank=torch.rand(q, generator=g),
                             max_segments=3 if capped else None)
    return logits, unknown


@pytest.mark.parametrize("capped", [False, True])
def test_every_way_of_the_cap_and_the_competition_gives_one_answer(monkeypatch, capped):
    """The competition by bands and on whole masks, with the cap decided on the low-resolution
    masks' tiles (forced from any size) or left to the competition at output resolution (forced
    by an unreachable size minimum): the same panoptic map and segments."""
    g = torch.Generator().manual_seed(4)
    q, h, w = 14, 24, 40
    low = _blobs(g, q, h, w)
    logits, unknown = _selections(g, q, capped)
    pp = PostProcessor(num_classes=K, thing_ids=[0, 1, 2], object_mask_threshold=0.4, unknown_id=K + 1)
    known = pp.select_known(logits)
    answers, tiles_ran = [], []
    real = segment_cap.surviving_queries
    monkeypatch.setattr(segment_cap, "surviving_queries", lambda *a, **k: tiles_ran.append(1) or real(*a, **k))
    for whole in (False, True):
        for low_resolution in (True, False):
            with monkeypatch.context() as m:
                if whole:  # the competition's other way: every mask upsampled at once
                    m.setattr(comp, "plain_upsampling", lambda *a: False)
                m.setattr(segment_cap, "MIN_ELEMENTS", 0 if low_resolution else float("inf"))
                m.setattr(segment_cap, "FULL_PATH_SHARE", float("inf"))  # the cap's tiles never decline
                masks = pp.image_masks(low, (4 * h, 4 * w), (4 * h - 5, 4 * w - 3), (4 * h - 5, 4 * w - 3))
                answers.append(pp.panoptic(masks, known, unknown))
    assert len(tiles_ran) == (2 if capped else 0)  # the tiles decided the cap where forced, and only there
    full = F.interpolate(low[None], size=(4 * h, 4 * w), mode="bilinear", align_corners=False)[0][:, :-5, :-3]
    answers.append(pp.panoptic(ImageMasks.at_output_resolution(full.contiguous()), known, unknown))
    assert answers[0][1], "the case makes segments"
    for pan, info in answers[1:]:
        assert torch.equal(pan, answers[0][0]) and info == answers[0][1]


def test_the_stages_compose_to_the_forward():
    """select -> image_masks -> cap -> compete -> merge, called one by one, give forward's
    panoptic output."""
    g = torch.Generator().manual_seed(2)
    b, q, h, w = 2, 10, 16, 16
    pred_masks = torch.stack([_blobs(g, q, h, w) for _ in range(b)])
    pred_logits = torch.randn(b, q, K + 1, generator=g) * 3
    pp = PostProcessor(num_classes=K, thing_ids=[0, 1, 2], object_mask_threshold=0.3)
    outs = pp(pred_logits, pred_masks, None, (64, 64), [(64, 64), (60, 50)], [(64, 64), (60, 50)])
    known, unknown = pp.select(pred_logits, pred_masks, None)
    assert unknown is None
    for i, size in enumerate([(64, 64), (60, 50)]):
        m = pp.image_masks(pred_masks[i], (64, 64), size, size)
        competition, entered = pp.compete(m, known.image(i), pp.cap(m, known.image(i), None))
        assert entered is None
        pan, info = pp.merge(competition)
        assert torch.equal(pan, outs[i]["panoptic_seg"][0]) and info == outs[i]["panoptic_seg"][1]


def test_the_stages_choose_their_way_inside_no_route_argument_is_left():
    """The competition and the cap choose by geometry and measured cost inside their stage:
    neither the pipeline nor the image's masks take a route."""
    for option in ({"competition_route": "bands"}, {"low_resolution_cap": True}):
        with pytest.raises(TypeError):
            PostProcessor(num_classes=K, thing_ids=[0], **option)
    with pytest.raises(TypeError):
        ImageMasks(torch.zeros(1, 4, 4), (16, 16), (16, 16), (16, 16), route="whole")


def test_nothing_in_the_pipeline_imports_the_meta_architecture_or_the_package():
    """The pipeline stands alone: its modules import only each other, the hyperbolic hierarchy
    type, the runtime's segment list and libraries (a planted upward import is caught)."""
    folder = REPO / "hyp2former" / "modeling" / "postprocess"

    def upward(source: str) -> list[str]:
        bad = []
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, ast.ImportFrom) and node.level >= 2 and (node.module or "") not in (
                    "hyperbolic.hierarchy",):
                bad.append(f"{'.' * node.level}{node.module}")
            package = (node.module or "") if isinstance(node, ast.ImportFrom) and node.level == 0 else ""
            if package == "hyp2former" or package.startswith("hyp2former."):
                bad.append(package)
            if isinstance(node, ast.Import) and any(a.name.split(".")[0] == "hyp2former" for a in node.names):
                bad.append("import hyp2former")
        return bad

    for path in sorted(folder.glob("*.py")):
        assert not upward(path.read_text()), (path.name, upward(path.read_text()))
    assert upward("from ..meta_arch import Hyp2Former\n") == ["..meta_arch"]
    assert upward("import hyp2former\n") == ["import hyp2former"]


def test_compete_at_output_resizes_when_the_output_is_another_size():
    """A second resize to the original image's size: the whole-mask route, as masks_at_output."""
    g = torch.Generator().manual_seed(1)
    low = _blobs(g, 4, 8, 8)
    scores = torch.rand(4, generator=g)
    got = compete_at_output(low, scores, 0.8, (32, 32), (30, 28), (45, 42))
    up = F.interpolate(low[None], size=(32, 32), mode="bilinear", align_corners=False)[0][:, :30, :28]
    ref = compete(F.interpolate(up[None], size=(45, 42), mode="bilinear", align_corners=False)[0], scores, 0.8)
    assert all(torch.equal(a, b) for a, b in zip(got, ref))


class _FirstQueryIsUnknown(torch.nn.Module):
    """A user's hook: query 0 of every image is unknown, with competition score 1."""

    needs_distances = False

    def __init__(self, unknown_id: int) -> None:
        super().__init__()
        self.unknown_id = unknown_id

    @classmethod
    def from_config(cls, cfg, hierarchy, unknown_id):
        return cls(unknown_id)

    def forward(self, mask_cls, known_keep, distances):
        keep = torch.zeros_like(known_keep)
        keep[:, 0] = True
        return QuerySelection(keep, torch.full_like(known_keep, self.unknown_id, dtype=torch.long),
                              torch.ones(known_keep.shape))


def test_a_registered_hook_is_the_mining_stage_of_the_pipeline(tiny_root):
    """What the registry's docstring promises a user: a hook registered by name and named in
    ``MINING.MODE`` is built into the model's pipeline, and its selection becomes segments."""
    from detectron2.modeling import build_model

    from conftest import tiny_cfg
    from hyp2former.modeling import HYP2FORMER_INFERENCE_HOOK_REGISTRY, UnknownMining

    if "_FirstQueryIsUnknown" not in HYP2FORMER_INFERENCE_HOOK_REGISTRY:
        HYP2FORMER_INFERENCE_HOOK_REGISTRY.register(_FirstQueryIsUnknown)
    model = build_model(tiny_cfg(["MODEL.HYP2FORMER.MINING.MODE", "_FirstQueryIsUnknown"]))
    assert isinstance(model.postprocess.mining.hook, _FirstQueryIsUnknown)
    g = torch.Generator().manual_seed(3)
    pred_masks = _blobs(g, 6, 16, 16)[None]
    pred_logits = torch.randn(1, 6, K + 1, generator=g)
    pp = PostProcessor(num_classes=K, thing_ids=[0, 1, 2], object_mask_threshold=0.99, overlap_threshold=0.0,
                       unknown_id=K + 1, mining=UnknownMining(_FirstQueryIsUnknown(K + 1)))
    (out,) = pp(pred_logits, pred_masks, None, (64, 64), [(64, 64)], [(64, 64)])
    assert [(s["query"], s["category_id"], s["unknown"]) for s in out["panoptic_seg"][1]] == [(0, K + 1, True)]


# ----------------------------------------------------------------------------- the anomaly map


def _all_remaining_pp(kind: str) -> PostProcessor:
    from hyp2former.modeling.postprocess.hooks import AllRemaining
    from hyp2former.modeling.postprocess.mining import UnknownMining

    return PostProcessor(num_classes=K, thing_ids=[0, 1, 2], object_mask_threshold=0.6, overlap_threshold=0.3,
                         unknown_id=K + 1, mining=UnknownMining(AllRemaining(K + 1)), anomaly_map=kind)


def _batch(seed: int, q: int = 12, h: int = 16, w: int = 20):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(1, q, K + 1, generator=g) * 3, _blobs(g, q, h, w)[None]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_segment_map_is_the_unknown_segments_competition_value(seed):
    logits, low = _batch(seed)
    pp = _all_remaining_pp("segment")
    (res,) = pp(logits, low, None, (64, 80), [(64, 80)], [(50, 70)])
    pan, infos = res["panoptic_seg"]
    amap = res["anomaly_map"]
    assert amap.shape == pan.shape and amap.dtype == torch.float32
    unknown = [s for s in infos if s.get("unknown")]
    on_unknown = torch.zeros_like(pan, dtype=torch.bool)
    _, sel = pp.select(logits, low, None)
    for s in unknown:
        where = pan == s["id"]
        on_unknown |= where
        mask = ImageMasks(low[0], (64, 80), (64, 80), (50, 70)).at_output(torch.tensor([s["query"]]))[0]
        want = mask.sigmoid() * sel.scores[0, s["query"]]
        assert torch.allclose(amap[where], want[where])
    assert (amap[~on_unknown] == 0).all() and ((amap >= 0) & (amap <= 1)).all()
    assert unknown or not amap.any()


def test_the_dense_map_does_not_depend_on_the_cap():
    logits, low = _batch(3)
    pp = _all_remaining_pp("dense")
    _, sel = pp.select(logits, low, None)
    one = sel.image(0)
    capped = QuerySelection(one.keep, one.labels, one.scores, rank=one.scores, max_segments=2).capped()
    assert capped.keep.sum() <= 2 < one.keep.sum()
    a, b = (dense_map("dense", logits[0], low[0], s, (64, 80), (64, 80), (64, 80)) for s in (one, capped))
    assert torch.equal(a, b) and a.max() > 0
    # the definition: the best candidate's score x mask probability, at the masks' resolution, resized
    q = one.keep.nonzero().squeeze(1)
    best = (low[0][q].sigmoid() * one.scores[q][:, None, None]).amax(0)
    assert torch.allclose(a, F.interpolate(best[None, None], size=(64, 80), mode="bilinear")[0, 0].clamp(0, 1))
    (res,) = pp(logits, low, None, (64, 80), [(64, 80)], [(64, 80)])
    assert torch.equal(res["anomaly_map"], a)


def test_the_anomaly_map_is_off_by_default_and_checked_at_build_time():
    logits, low = _batch(0)
    (res,) = _all_remaining_pp("")(logits, low, None, (64, 80), [(64, 80)], [(64, 80)])
    assert "anomaly_map" not in res
    with pytest.raises(ValueError, match="ANOMALY_MAP must be one of"):
        _all_remaining_pp("heat")
    with pytest.raises(ValueError, match="needs an `unknown` class"):
        PostProcessor(num_classes=K, thing_ids=[0], anomaly_map="dense")
