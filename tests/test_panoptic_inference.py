import pytest
import torch

from hyp2former.modeling.panoptic_inference import PanopticInference, QuerySelection

K = 4  # classes 0, 1 things; 2, 3 stuff; no-object = 4
BIG = 10.0


def _cls(*labels_scores):
    """Logits [Q, K+1] whose softmax puts `p` on `label`."""
    rows = []
    for label, p in labels_scores:
        row = torch.full((K + 1,), -BIG)
        row[label] = 0.0
        rest = torch.log(torch.tensor((1 - p) / K))
        row[[i for i in range(K + 1) if i != label]] = rest
        row[label] = torch.log(torch.tensor(p))
        rows.append(row)
    return torch.stack(rows)


def _mask(h, w, box):
    m = torch.full((h, w), -BIG)
    y0, y1, x0, x1 = box
    m[y0:y1, x0:x1] = BIG
    return m


def test_segments_ids_and_areas():
    inf = PanopticInference(K, thing_ids=[0, 1], object_mask_threshold=0.5, overlap_threshold=0.8)
    cls = _cls((0, 0.9), (2, 0.95), (1, 0.3), (4, 0.99))  # q2 below threshold, q3 no-object
    masks = torch.stack([
        _mask(10, 10, (0, 4, 0, 4)),   # thing, 16 px
        _mask(10, 10, (0, 10, 0, 10)),  # stuff everywhere, loses the thing's pixels
        _mask(10, 10, (5, 10, 5, 10)),
        _mask(10, 10, (0, 10, 0, 10)),
    ])
    pan, info = inf(cls, masks)
    # The thing (score 0.9 * 1) loses to stuff (0.95 * 1) where both masks are on... so the
    # stuff query wins everywhere, and the thing's won area is 0: dropped.
    assert [s["category_id"] for s in info] == [2]
    assert info[0]["area"] == 100 and info[0]["isthing"] is False
    assert pan.unique().tolist() == [1]


def test_thing_on_top_of_stuff():
    # The stuff query keeps 48 of its 64 px (0.75): kept at threshold 0.7.
    inf = PanopticInference(K, thing_ids=[0, 1], object_mask_threshold=0.5, overlap_threshold=0.7)
    cls = _cls((0, 0.99), (3, 0.9))
    masks = torch.stack([_mask(8, 8, (2, 6, 2, 6)), _mask(8, 8, (0, 8, 0, 8))])
    pan, info = inf(cls, masks)
    assert [(s["id"], s["category_id"], s["isthing"], s["area"]) for s in info] == [
        (1, 0, True, 16), (2, 3, False, 48)
    ]
    assert (pan[2:6, 2:6] == 1).all() and (pan == 2).sum() == 48


def test_stuff_of_one_class_merges_and_overlap_threshold_drops():
    inf = PanopticInference(K, thing_ids=[0, 1], object_mask_threshold=0.5, overlap_threshold=0.8)
    cls = _cls((2, 0.9), (2, 0.8), (1, 0.95), (0, 0.99))
    masks = torch.stack([
        _mask(8, 8, (0, 4, 0, 8)),   # stuff 2, top
        _mask(8, 8, (4, 8, 0, 8)),   # stuff 2, bottom -> merged with q0
        _mask(8, 8, (0, 8, 0, 1)),   # thing 1, left column 8 px; q3 takes 4 of them
        _mask(8, 8, (0, 4, 0, 1)),   # thing 0, 4 px, wins (0.99)
    ])
    pan, info = inf(cls, masks)
    cats = sorted((s["category_id"], s["area"]) for s in info)
    # Each stuff query keeps 28/32 >= 0.8 and both merge into one segment; q2 keeps
    # 4/8 = 0.5 < 0.8 of its mask -> dropped, and the pixels it won stay void.
    assert cats == [(0, 4), (2, 56)]
    assert (pan == 0).sum() == 4


def test_empty_predictions():
    inf = PanopticInference(K, thing_ids=[0, 1])
    pan, info = inf(_cls((4, 0.99), (1, 0.2)), torch.randn(2, 5, 6))
    assert info == [] and pan.shape == (5, 6) and (pan == 0).all()


def test_extra_selection_adds_unknown_segments():
    inf = PanopticInference(K, [0, 1], object_mask_threshold=0.5, overlap_threshold=0.7, unknown_id=K + 1)
    cls = _cls((4, 0.99), (3, 0.9))
    masks = torch.stack([_mask(6, 6, (0, 3, 0, 3)), _mask(6, 6, (0, 6, 0, 6))])
    extra = QuerySelection(torch.tensor([True, False]), torch.tensor([K + 1, 0]), torch.tensor([1.0, 0.0]))
    _, info = inf(cls, masks, extra)
    assert sorted((s["category_id"], s["isthing"], s["area"]) for s in info) == [(3, False, 27), (K + 1, True, 9)]


def test_bad_arguments():
    with pytest.raises(ValueError, match="no-object"):
        PanopticInference(K, [0], unknown_id=K)
    with pytest.raises(ValueError, match="overlap_threshold"):
        PanopticInference(K, [0], overlap_threshold=1.5)
    with pytest.raises(ValueError, match="thing_ids"):
        PanopticInference(K, [7])
