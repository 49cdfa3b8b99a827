"""The two opt-in mining extensions (not the paper's): the mask-quality term and known-side
rejection, on hand-made tensors, through the config, end to end and through the export."""

import math

import pytest
import torch
from detectron2.data import MetadataCatalog
from detectron2.modeling import build_model
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import tiny_cfg
from hyp2former.config_check import ConfigValueError
from hyp2former.modeling import KnownRejection, MaskQualityTerm, QuerySelection
from hyp2former.modeling.postprocess import mask_quality

HYP = "configs/shapes_ow/hyp2former_mnv2.yaml"


def test_mask_quality_is_the_mean_probability_inside_the_binary_mask():
    logits = torch.full((1, 3, 2, 2), -5.0)
    logits[0, 0, 0, 0], logits[0, 0, 0, 1] = math.log(3.0), math.log(9.0)  # p = 0.75, 0.9
    logits[0, 1] = 20.0  # all in, p ~ 1
    q = mask_quality(logits)  # query 2: an empty mask
    assert q[0, 0].item() == pytest.approx(0.825) and q[0, 1].item() == pytest.approx(1.0) and q[0, 2].item() == 0


def _selection(scores: list[float]) -> QuerySelection:
    s = torch.tensor([scores])
    return QuerySelection(torch.ones_like(s, dtype=torch.bool), torch.full_like(s, 7, dtype=torch.long), s,
                          rank=torch.arange(len(scores), dtype=torch.float)[None], max_segments=2)


def test_mask_quality_term_scales_scores_and_drops_weak_candidates():
    masks = torch.full((1, 3, 2, 2), -5.0)
    masks[0, 0] = 20.0  # q = 1
    masks[0, 1, 0, 0] = 0.0001  # q ~ 0.5
    sel = _selection([0.8, 0.8, 0.8])  # query 2's mask is empty: q = 0
    out = MaskQualityTerm(power=2.0)(sel, masks)
    assert out.scores[0].tolist() == pytest.approx([0.8, 0.2, 0.0], abs=1e-4)
    assert out.keep.all() and out.max_segments == 2 and torch.equal(out.rank, sel.rank)
    out = MaskQualityTerm(power=1.0, min_score=0.5)(sel, masks)
    assert out.keep[0].tolist() == [True, False, False]
    off = MaskQualityTerm(power=0.0, min_score=0.0)(sel, masks)
    assert torch.equal(off.keep, sel.keep) and torch.equal(off.scores, sel.scores)
    for bad in ({"power": -1.0}, {"power": 1.0, "min_score": 1.0}):
        with pytest.raises(ValueError, match="MASK_QUALITY"):
            MaskQualityTerm(**bad)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0, 1), min_size=1, max_size=6), st.floats(0, 3), st.floats(0, 0.99),
       st.integers(0, 2**16))
def test_mask_quality_term_never_raises_a_score_or_adds_a_candidate(scores, power, tau, seed):
    masks = torch.randn((1, len(scores), 3, 3), generator=torch.Generator().manual_seed(seed)) * 4
    sel = _selection(scores)
    sel.keep[0, 0] = False
    out = MaskQualityTerm(power, tau)(sel, masks)
    assert (out.scores <= sel.scores + 1e-6).all()
    assert not (out.keep & ~sel.keep).any()
    assert (out.scores[out.keep] > tau).all() or tau == 0


def _known(labels: list[int]) -> QuerySelection:
    lab = torch.tensor([labels])
    return QuerySelection(torch.ones_like(lab, dtype=torch.bool), lab, torch.ones(lab.shape))


def test_known_rejection_by_entropy_rejects_uncertain_things_only():
    is_thing = torch.tensor([True, True, False])  # classes 0, 1 things; 2 stuff
    logits = torch.tensor([[[0.0, 0.0, 0.0, 0.0],  # uniform: normalised entropy 1
                            [9.0, 0.0, 0.0, 0.0],  # confident
                            [0.0, 0.0, 0.0, 0.0]]])  # uniform but labelled stuff
    r = KnownRejection("entropy", 0.5, is_thing)
    h = r.uncertainty(logits, torch.tensor([[0, 0, 2]]), None)
    assert h[0, 0].item() == pytest.approx(1.0) and h[0, 1].item() < 0.05
    out = r(logits, _known([0, 0, 2]), None)
    assert out.keep[0].tolist() == [False, True, True]
    assert KnownRejection("entropy", 1.0, is_thing)(logits, _known([0, 0, 2]), None).keep.all()


def test_known_rejection_by_leaf_distance_reads_the_predicted_class_leaf():
    is_thing = torch.tensor([True, True, False])
    distances = torch.tensor([[[0.5, 3.0, 9.0, 9.0, 9.0], [2.0, 0.1, 9.0, 9.0, 9.0]]])  # [1, Q, P]
    r = KnownRejection("leaf_distance", 1.0, is_thing)
    logits = torch.zeros((1, 2, 4))
    assert r.uncertainty(logits, torch.tensor([[0, 0]]), distances)[0].tolist() == [0.5, 2.0]
    assert r(logits, _known([0, 0]), distances).keep[0].tolist() == [True, False]
    assert r(logits, _known([0, 1]), distances).keep[0].tolist() == [True, True]
    with pytest.raises(ValueError, match="leaf_distance"):
        r(logits, _known([0, 1]), None)
    with pytest.raises(ValueError, match="MEASURE"):
        KnownRejection("margin", 1.0, is_thing)


def _model(extra: list[str], mode: str = "all_remaining", base: str = HYP, threshold: float = 0.0):
    torch.manual_seed(0)
    cfg = tiny_cfg(["MODEL.HYP2FORMER.MINING.MODE", mode, "MODEL.HYP2FORMER.EMBED_HEAD.DIM", "8",
                    "MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD", str(threshold),
                    "MODEL.MASK_FORMER.TEST.OVERLAP_THRESHOLD", "0.0", *extra], base=base)
    return cfg, build_model(cfg).eval()


def _run(model) -> tuple[torch.Tensor, list[dict]]:
    image = torch.randint(0, 255, (3, 64, 64), dtype=torch.uint8, generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        return model([{"image": image}])[0]["panoptic_seg"]


def test_config_turns_the_extensions_on_and_refuses_impossible_settings(tiny_root):
    _, off = _model([])
    assert off.postprocess.mining.known_rejection is None and off.postprocess.mining.mask_quality is None
    _, on = _model(["MODEL.HYP2FORMER.MINING.MASK_QUALITY.POWER", "1.0",
                    "MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.MEASURE", "leaf_distance",
                    "MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.THRESHOLD", "2.0"])
    mining = on.postprocess.mining
    assert mining.mask_quality.power == 1.0 and mining.known_rejection.measure == "leaf_distance"
    with pytest.raises(ValueError, match="not 'closed'"):
        _model(["MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.MEASURE", "entropy"], mode="closed")
    with pytest.raises(ValueError, match="HYPERBOLIC_ON"):
        _model(["MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.MEASURE", "leaf_distance"],
               base="configs/shapes_ow/mask2former_mnv2.yaml")
    for key, value in (("MASK_QUALITY.MIN_SCORE", "1.0"), ("MASK_QUALITY.POWER", "-1.0"),
                       ("KNOWN_REJECTION.MEASURE", "margin"), ("KNOWN_REJECTION.THRESHOLD", "-0.5")):
        with pytest.raises(ConfigValueError, match=key.replace(".", r"\.")):
            _model([f"MODEL.HYP2FORMER.MINING.{key}", value])


def test_rejecting_every_known_thing_turns_things_into_unknowns(tiny_root):
    cfg, base = _model([])
    meta = MetadataCatalog.get(cfg.DATASETS.TRAIN[0])
    unknown = base.postprocess.unknown_id
    _, info = _run(base)
    assert any(s["isthing"] and s["category_id"] != unknown for s in info)  # known things without it
    _, everything = _model(["MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.MEASURE", "entropy",
                            "MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.THRESHOLD", "0.0"])
    _, info = _run(everything)
    assert info and all(s["category_id"] == unknown for s in info if s["isthing"])
    assert all(not s["isthing"] for s in info if s["category_id"] != unknown)  # stuff is never rejected
    assert len(meta.known_classes) == base.postprocess.num_classes
    _, never = _model(["MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.MEASURE", "entropy",
                       "MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.THRESHOLD", "1.0"])
    pan_never, info_never = _run(never)
    pan_base, info_base = _run(base)
    assert torch.equal(pan_never, pan_base) and info_never == info_base


def test_a_high_min_score_drops_every_unknown_and_zero_changes_nothing(tiny_root):
    # An untrained classifier keeps no query at this threshold; the mining picks some up.
    _, base = _model([], mode="hierarchy", threshold=0.99)
    unknown = base.postprocess.unknown_id
    pan_base, info_base = _run(base)
    assert any(s["category_id"] == unknown for s in info_base)
    _, strict = _model(["MODEL.HYP2FORMER.MINING.MASK_QUALITY.MIN_SCORE", "0.999"], mode="hierarchy", threshold=0.99)
    assert not any(s["category_id"] == unknown for s in _run(strict)[1])
    _, neutral = _model(["MODEL.HYP2FORMER.MINING.MASK_QUALITY.POWER", "0.0",
                         "MODEL.HYP2FORMER.MINING.MASK_QUALITY.MIN_SCORE", "0.0"], mode="hierarchy",
                         threshold=0.99)
    pan, info = _run(neutral)
    assert neutral.postprocess.mining.mask_quality is None and torch.equal(pan, pan_base) and info == info_base


# The ONNX export with the leaf_distance rejection is checked by tests/test_export.py's dense
# anomaly-map test, whose one ONNX export carries both extensions (an ONNX export is the slow part).
@pytest.mark.parametrize("fmt,measure", [("torchscript", "entropy")])
def test_export_runs_the_extensions_as_the_eager_model(tiny_root, tmp_path, fmt, measure):
    if fmt == "onnx":
        pytest.importorskip("onnxruntime")
    from hyp2former.export import export_model

    cfg, model = _model(["MODEL.HYP2FORMER.MINING.MASK_QUALITY.POWER", "1.0",
                         "MODEL.HYP2FORMER.MINING.MASK_QUALITY.MIN_SCORE", "0.05",
                         "MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.MEASURE", measure,
                         "MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.THRESHOLD", "0.5"], mode="hierarchy")
    spec = export_model(model, cfg, MetadataCatalog.get(cfg.DATASETS.TEST[0]), tmp_path, fmt, sizes=[(64, 64)])
    assert spec["mining"]["mask_quality"] == {"power": 1.0, "min_score": 0.05}
    assert spec["mining"]["known_rejection"] == {"measure": measure, "threshold": 0.5}
    assert all(row["postprocess_max_abs_diff"]["panoptic"] == 0 for row in spec["checked"])
