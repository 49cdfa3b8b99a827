import pytest
import torch

from hyp2former.modeling.postprocess import ImageMasks, PostProcessor, QuerySelection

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


class _Merge:
    """The pipeline's known selection, cap and merge on masks at output resolution."""

    def __init__(self, num_classes, thing_ids, **kw):
        self.pp = PostProcessor(num_classes=num_classes, thing_ids=thing_ids, **kw)

    def select_known(self, cls):
        return self.pp.select_known(cls)

    def __call__(self, cls, masks, extra=None):
        return self.pp.panoptic(ImageMasks.at_output_resolution(masks), self.pp.select_known(cls), extra)

    def cap_extra(self, masks, extra, known):
        """The unknown selection that enters the competition, its cap applied (by the cap
        stage or, on masks at output resolution, by the competition)."""
        m = ImageMasks.at_output_resolution(masks)
        return self.pp.compete(m, known, self.pp.cap(m, known, extra))[1]


def _mask(h, w, box):
    m = torch.full((h, w), -BIG)
    y0, y1, x0, x1 = box
    m[y0:y1, x0:x1] = BIG
    return m


def test_segments_ids_and_areas():
    inf = _Merge(K, thing_ids=[0, 1], object_mask_threshold=0.5, overlap_threshold=0.8)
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
    inf = _Merge(K, thing_ids=[0, 1], object_mask_threshold=0.5, overlap_threshold=0.7)
    cls = _cls((0, 0.99), (3, 0.9))
    masks = torch.stack([_mask(8, 8, (2, 6, 2, 6)), _mask(8, 8, (0, 8, 0, 8))])
    pan, info = inf(cls, masks)
    assert [(s["id"], s["category_id"], s["isthing"], s["area"]) for s in info] == [
        (1, 0, True, 16), (2, 3, False, 48)
    ]
    assert (pan[2:6, 2:6] == 1).all() and (pan == 2).sum() == 48


def test_stuff_of_one_class_merges_and_overlap_threshold_drops():
    inf = _Merge(K, thing_ids=[0, 1], object_mask_threshold=0.5, overlap_threshold=0.8)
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
    inf = _Merge(K, thing_ids=[0, 1])
    pan, info = inf(_cls((4, 0.99), (1, 0.2)), torch.randn(2, 5, 6))
    assert info == [] and pan.shape == (5, 6) and (pan == 0).all()


def test_extra_selection_adds_unknown_segments():
    inf = _Merge(K, [0, 1], object_mask_threshold=0.5, overlap_threshold=0.7, unknown_id=K + 1)
    cls = _cls((4, 0.99), (3, 0.9))
    masks = torch.stack([_mask(6, 6, (0, 3, 0, 3)), _mask(6, 6, (0, 6, 0, 6))])
    extra = QuerySelection(torch.tensor([True, False]), torch.tensor([K + 1, 0]), torch.tensor([1.0, 0.0]))
    _, info = inf(cls, masks, extra)
    assert sorted((s["category_id"], s["isthing"], s["area"]) for s in info) == [(3, False, 27), (K + 1, True, 9)]


def test_extra_cap_keeps_the_best_ranked_survivors():
    # q0 known stuff on the left half; q1 an unknown duplicate of it (ranked first), q2 and q3
    # unknowns on free pixels. With max_segments = 1 the duplicate loses the competition, so
    # the slot goes to the best-ranked survivor (q3); q2 does not compete, its pixels stay void.
    U = K + 1
    inf = _Merge(K, [0, 1], object_mask_threshold=0.5, overlap_threshold=0.8, unknown_id=U)
    cls = _cls((2, 0.99), (4, 0.99), (4, 0.99), (4, 0.99))
    masks = torch.stack([_mask(6, 6, (0, 6, 0, 3)), _mask(6, 6, (0, 6, 0, 3)),
                         _mask(6, 6, (0, 2, 3, 6)), _mask(6, 6, (3, 6, 3, 6))])
    keep = torch.tensor([False, True, True, True])
    labels = torch.full((4,), U)
    scores = torch.full((4,), 0.5)
    rank = torch.tensor([0.0, 9.0, 1.0, 2.0])
    capped = QuerySelection(keep, labels, scores, rank=rank, max_segments=1)
    pan, info = inf(cls, masks, capped)
    assert sorted((s["category_id"], s["query"], s["area"]) for s in info) == [(2, 0, 18), (U, 3, 9)]
    assert (pan[0:2, 3:6] == 0).all()  # q2 would survive the competition but is past the cap
    # The cap stage alone picks the same query.
    sub = inf.cap_extra(masks, capped, inf.select_known(cls))
    assert sub.keep.tolist() == [False, False, False, True] and sub.max_segments is None
    # Without the cap both free unknowns stay; the query-scope cap keeps only the duplicate.
    _, info = inf(cls, masks, QuerySelection(keep, labels, scores))
    assert sorted(s["query"] for s in info) == [0, 2, 3]
    _, info = inf(cls, masks, capped.capped())
    assert [s["query"] for s in info] == [0]


def test_query_selection_helpers():
    keep = torch.tensor([[True, True, False, True], [False, True, True, False]])
    sel = QuerySelection(keep, torch.zeros(2, 4, dtype=torch.long), torch.rand(2, 4),
                         rank=torch.tensor([[1.0, 3.0, 9.0, 2.0], [0.0, 1.0, 2.0, 5.0]]), max_segments=2)
    assert sel.capped().keep.tolist() == [[False, True, False, True], [False, True, True, False]]
    assert sel.capped().max_segments is None
    one = sel.image(1)
    assert one.keep.tolist() == [False, True, True, False] and one.max_segments == 2
    assert one.only(torch.tensor([0, 2])).keep.tolist() == [False, False, True, False]


def test_capped_unknowns_do_not_take_pixels_from_known_segments():
    # A known thing (score 0.85) and two unknown candidates: q1 covers most of it with a higher
    # objectness, q2 sits on free pixels and is ranked higher. With max_segments = 1 only q2
    # enters the real competition, so the known thing keeps all its pixels.
    U = K + 1
    inf = _Merge(K, [0, 1], object_mask_threshold=0.5, overlap_threshold=0.8, unknown_id=U)
    cls = _cls((0, 0.85), (4, 0.99), (4, 0.99))
    masks = torch.stack([_mask(8, 8, (0, 4, 0, 4)), _mask(8, 8, (0, 4, 0, 5)), _mask(8, 8, (5, 8, 5, 8))])
    extra = QuerySelection(torch.tensor([False, True, True]), torch.full((3,), U), torch.tensor([0.0, 0.95, 0.9]),
                           rank=torch.tensor([0.0, 1.0, 2.0]), max_segments=1)
    _, info = inf(cls, masks, extra)
    assert sorted((s["query"], s["category_id"], s["area"]) for s in info) == [(0, 0, 16), (2, U, 9)]
    extra.max_segments = None  # uncapped: q1 wins the thing's pixels and the known segment is lost
    _, info = inf(cls, masks, extra)
    assert sorted((s["query"], s["category_id"]) for s in info) == [(1, U), (2, U)]


def test_capped_unknowns_that_would_not_survive_are_dropped_even_below_the_cap():
    # q1 (unknown, objectness 0.95) takes known q0's pixels but loses half its mask to q2, so it
    # fails the overlap threshold: uncapped, q0 loses its pixels to a segment that is then void;
    # with a cap (even one that does not bind) q1 never enters the real competition.
    U = K + 1
    inf = _Merge(K, [0, 1], object_mask_threshold=0.5, overlap_threshold=0.8, unknown_id=U)
    cls = _cls((0, 0.85), (4, 0.99), (1, 0.99))
    masks = torch.stack([_mask(8, 8, (0, 4, 0, 4)), _mask(8, 8, (0, 4, 0, 8)), _mask(8, 8, (0, 4, 4, 8))])
    extra = QuerySelection(torch.tensor([False, True, False]), torch.full((3,), U), torch.tensor([0.0, 0.95, 0.0]))
    _, info = inf(cls, masks, extra)
    assert [s["query"] for s in info] == [2]
    extra.max_segments = 5
    _, info = inf(cls, masks, extra)
    assert sorted((s["query"], s["area"]) for s in info) == [(0, 16), (2, 16)]


def test_masks_of_the_competing_queries_only():
    inf = _Merge(K, thing_ids=[0, 1], object_mask_threshold=0.5, overlap_threshold=0.7)
    cls = _cls((4, 0.99), (0, 0.99), (4, 0.99), (3, 0.9))
    masks = torch.stack([torch.randn(8, 8), _mask(8, 8, (2, 6, 2, 6)), torch.randn(8, 8), _mask(8, 8, (0, 8, 0, 8))])
    full = inf(cls, masks)
    other = masks.clone()
    other[[0, 2]] = BIG  # the masks of queries that do not compete are never read
    part = inf(cls, other)
    assert torch.equal(full[0], part[0]) and full[1] == part[1] and [s["query"] for s in part[1]] == [1, 3]
    extra = QuerySelection(torch.tensor([True, False, False, False]), torch.full((4,), K), torch.ones(4),
                           max_segments=1)
    # a cap the cap stage leaves (masks at output resolution) is applied by the competition
    m = ImageMasks.at_output_resolution(masks)
    assert inf.pp.cap(m, inf.select_known(cls), extra) is extra
    competition, entered = inf.pp.compete(m, inf.select_known(cls), extra)
    assert entered.max_segments is None and int(entered.keep.sum()) <= 1
    assert not bool((entered.keep & ~extra.keep).any())
    pan, info = inf.pp.merge(competition)
    ref = inf(cls, masks, extra)
    assert torch.equal(pan, ref[0]) and info == ref[1]


def test_bad_arguments():
    with pytest.raises(ValueError, match="no-object"):
        _Merge(K, [0], unknown_id=K)
    with pytest.raises(ValueError, match="overlap_threshold"):
        _Merge(K, [0], overlap_threshold=1.5)
    with pytest.raises(ValueError, match="thing_ids"):
        _Merge(K, [7])


def test_segment_cap_at_output_resolution_keeps_a_small_segment_that_quarter_scale_drops():
    """A thin unknown (1 px wide) survives the full-resolution competition; on 1/4-scale masks
    (what the pre-competition used before) it is averaged away and dropped. The cap runs on the
    output-resolution masks, so the capped result equals the uncapped one here."""
    U = K + 1
    inf = _Merge(K, [0, 1], object_mask_threshold=0.5, overlap_threshold=0.8, unknown_id=U)
    cls = _cls((2, 0.99), (4, 0.99))
    full = torch.stack([_mask(16, 16, (0, 16, 0, 8)), _mask(16, 16, (0, 16, 9, 10))])
    sel = QuerySelection(torch.tensor([False, True]), torch.full((2,), U), torch.full((2,), 0.5),
                         rank=torch.tensor([0.0, 1.0]), max_segments=1)
    known = inf.select_known(cls)
    assert inf.cap_extra(full, sel, known).keep.tolist() == [False, True]
    quarter = torch.nn.functional.avg_pool2d(full[None], 4)[0]
    assert inf.cap_extra(quarter, sel, known).keep.tolist() == [False, False]
    _, capped = inf(cls, full, sel)
    _, uncapped = inf(cls, full, QuerySelection(sel.keep, sel.labels, sel.scores))
    assert capped == uncapped and [s["query"] for s in capped] == [0, 1]
