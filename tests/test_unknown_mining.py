"""Unknown mining on hand-made distances, and every mode end to end on a tiny model."""

import math

import pytest
import torch
from detectron2.data import MetadataCatalog
from detectron2.modeling import build_model

from conftest import tiny_cfg
from hyp2former.hyperbolic import load_hierarchy
from hyp2former.modeling.postprocess import AllRemaining, HierarchyMining

CLASSES = ["cat", "dog", "car", "bus", "sky", "road"]
THINGS = ["cat", "dog", "car", "bus"]
TREE = {"root": {"object": {"animal": ["cat", "dog"], "vehicle": ["car", "bus"]},
                 "background": {"scene": ["sky", "road"]}, "ignored": []}}
K = len(CLASSES)


@pytest.fixture
def h():
    return load_hierarchy(TREE, CLASSES, THINGS)


def _dist(h, near: dict[str, float], far: float = 10.0) -> torch.Tensor:
    d = torch.full((h.num_nodes,), far)
    for name, v in near.items():
        d[h.index(name)] = v
    return d


def _miner(h, **kw):
    args = dict(level_scores=[2, 4, 2], div_weights=[2, 3, 3, 0.5], beta=4.0, top_k=2, top_k_scope="queries")
    args.update(kw)
    return HierarchyMining(h, K + 1, **args)


def test_object_consistency_and_level_scores(h):
    m = _miner(h)
    d = torch.stack([
        _dist(h, {"cat": 1.0}),          # nearest: leaf in object subtree -> S_hier = a_0 = 2
        _dist(h, {"animal": 1.0}),       # level 1 -> 4
        _dist(h, {"object": 1.0}),       # level 2 -> 2
        _dist(h, {"sky": 1.0}),          # background leaf -> not object-consistent
        _dist(h, {"ignored": 1.0}),      # ignored -> not object-consistent
        _dist(h, {"root": 0.1, "scene": 1.0}),  # the root is skipped: nearest is `scene`
    ])
    _, consistent, _, s_hier = m.scores(d)
    assert consistent.tolist() == [True, True, True, False, False, False]
    assert s_hier.tolist()[:3] == [2.0, 4.0, 2.0]


def test_divergence_matches_a_hand_computation(h):
    m = _miner(h)
    d = torch.arange(h.num_nodes, dtype=torch.float32) * 0.5 + 1.0
    s, _, s_div, s_hier = m.scores(d)
    expected = 0.0
    sets = [h.object_mask] + [h.level == lvl for lvl in range(3)]
    for w, mask in zip([2, 3, 3, 0.5], sets):
        vals = sorted(d[mask].tolist())
        mean = sum(vals) / len(vals)
        var = sum((v - mean) ** 2 for v in vals) / len(vals)
        expected += w * (vals[1] - vals[0]) / (var + 1e-6)
    assert s_div.item() == pytest.approx(expected, rel=1e-5)
    assert s.item() == pytest.approx(expected + 4.0 * s_hier.item(), rel=1e-5)


def test_top_k_order_and_known_queries_excluded(h):
    m = _miner(h, top_k=2)
    # Four object-consistent candidates with different divergences, one known query.
    base = [_dist(h, {"cat": 1.0, "dog": 1.0 + gap}) for gap in (0.1, 3.0, 2.0, 0.5, 5.0)]
    d = torch.stack(base)[None]  # [1, 5, P]
    logits = torch.zeros(1, 5, K + 1)
    known = torch.tensor([[False, False, False, False, True]])  # q4 is kept as known
    sel = m(logits, known, d)
    assert sel.keep[0].tolist() == [False, True, True, False, False]  # the two largest gaps, not q4
    assert (sel.labels[0][sel.keep[0]] == K + 1).all()


def test_k_larger_than_candidates(h):
    m = _miner(h, top_k=10)
    d = torch.stack([_dist(h, {"cat": 1.0}), _dist(h, {"road": 1.0}), _dist(h, {"car": 2.0})])[None]
    sel = m(torch.zeros(1, 3, K + 1), torch.zeros(1, 3, dtype=torch.bool), d)
    assert sel.keep[0].tolist() == [True, False, True]


def test_batched_over_images(h):
    m = _miner(h, top_k=1)
    d = torch.stack([torch.stack([_dist(h, {"cat": 1.0}), _dist(h, {"sky": 1.0})]),
                     torch.stack([_dist(h, {"road": 1.0}), _dist(h, {"bus": 1.0})])])
    sel = m(torch.zeros(2, 2, K + 1), torch.zeros(2, 2, dtype=torch.bool), d)
    assert sel.keep.tolist() == [[True, False], [False, True]]


def test_segment_scope_defers_the_cap_to_the_mask_competition(h):
    m = _miner(h, top_k=1, top_k_scope="segments")
    d = torch.stack([_dist(h, {"cat": 1.0, "dog": 3.0}), _dist(h, {"cat": 1.0, "dog": 1.5}),
                     _dist(h, {"sky": 1.0})])[None]
    sel = m(torch.zeros(1, 3, K + 1), torch.zeros(1, 3, dtype=torch.bool), d)
    assert sel.keep[0].tolist() == [True, True, False]  # every object-consistent candidate competes
    assert sel.max_segments == 1
    s, _, _, _ = m.scores(d)
    assert torch.equal(sel.rank, s)
    with pytest.raises(ValueError, match="TOP_K_SCOPE"):
        _miner(h, top_k_scope="pixels")


def test_all_remaining_and_objectness_score():
    m = AllRemaining(unknown_id=9)
    logits = torch.tensor([[[0.0, 0.0, math.log(3.0)]]])  # p(no-object) = 0.6
    sel = m(logits, torch.tensor([[False]]), None)
    assert sel.keep.tolist() == [[True]] and sel.scores[0, 0].item() == pytest.approx(0.4)


def test_bad_config_lengths(h):
    with pytest.raises(ValueError, match="LEVEL_SCORES"):
        _miner(h, level_scores=[1, 2])
    with pytest.raises(ValueError, match="DIV_WEIGHTS"):
        _miner(h, div_weights=[1, 2, 3])


@pytest.mark.parametrize("mode", ["closed", "all_remaining", "hierarchy", "hierarchy/queries"])
def test_each_mode_end_to_end(tiny_root, mode):
    torch.manual_seed(0)
    mode, _, scope = mode.partition("/")
    cfg = tiny_cfg(["MODEL.HYP2FORMER.MINING.MODE", mode, "MODEL.HYP2FORMER.EMBED_HEAD.DIM", "8",
                    "MODEL.HYP2FORMER.MINING.TOP_K_SCOPE", scope or "segments",
                    "MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD", "0.0",
                    "MODEL.MASK_FORMER.TEST.OVERLAP_THRESHOLD", "0.0",
                    "MODEL.MASK_FORMER.TEST.SEMANTIC_ON", "True", "MODEL.MASK_FORMER.TEST.INSTANCE_ON", "True"],
                   base="configs/shapes_ow/hyp2former_mnv2.yaml")
    model = build_model(cfg).eval()
    with torch.no_grad():
        # An untrained classifier keeps no query at threshold 0.9; mining picks some up.
        model.postprocess.object_mask_threshold = 0.99
        out = model([{"image": torch.randint(0, 255, (3, 64, 64), dtype=torch.uint8)}])[0]
    pan, info = out["panoptic_seg"]
    k = model.postprocess.num_classes  # shapes_ow: K known, no-object K, unknown K + 1
    assert k == len(MetadataCatalog.get(cfg.DATASETS.TRAIN[0]).known_classes)
    unknown = k + 1
    has_unknown = any(s["category_id"] == unknown for s in info)
    assert has_unknown == (mode != "closed")
    assert all(s["isthing"] for s in info if s["category_id"] == unknown)
    assert out["proxy_distances"].shape == (8, model.hyperbolic.proxies.num_nodes)
    sem = out["sem_seg"]
    assert sem.shape[0] == (k if mode == "closed" else k + 2)
    inst = out["instances"]
    assert ((inst.pred_classes == unknown).any().item()) == (mode != "closed")
    if mode != "closed":
        # Instances show exactly the panoptic unknowns.
        won = sorted(s["query"] for s in info if s["category_id"] == unknown)
        assert int((inst.pred_classes == unknown).sum()) == len(won) > 0
    if mode == "hierarchy":
        assert len(won) <= model.postprocess.mining.hook.top_k


@pytest.mark.parametrize("mode", ["closed", "hierarchy"])
def test_panoptic_alone_upsamples_only_competing_queries_with_the_same_result(tiny_root, mode):
    torch.manual_seed(0)
    cfg = tiny_cfg(["MODEL.HYP2FORMER.MINING.MODE", mode, "MODEL.HYP2FORMER.EMBED_HEAD.DIM", "8",
                    "MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD", "0.0",
                    "MODEL.MASK_FORMER.TEST.OVERLAP_THRESHOLD", "0.0"],
                   base="configs/shapes_ow/hyp2former_mnv2.yaml")
    model = build_model(cfg).eval()
    inputs = [{"image": torch.randint(0, 255, (3, 60, 52), dtype=torch.uint8), "height": 90, "width": 78}]
    with torch.no_grad():
        model.postprocess.object_mask_threshold = 0.1
        alone = model(inputs)[0]["panoptic_seg"]
        model.postprocess.semantic_on = True  # now every query's mask is upsampled
        full = model(inputs)[0]["panoptic_seg"]
    assert len(full[1]) > 0 and alone[0].shape == (90, 78)
    assert torch.equal(alone[0], full[0])
    assert alone[1] == full[1]
