"""Bootstrap intervals of open-set PQ: a resample is a re-weighting that equals evaluating the
drawn image list, paired differences, seeds, and coverage where the truth is known."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_open_set_evaluator import CATS, _perturb, _random_image

from hyp2former_eval.bootstrap import (
    BootstrapInputError,
    ImageStats,
    intervals,
    paired,
    resample_weights,
    totals,
)
from hyp2former_eval.gates import significant_drops
from hyp2former_eval.open_set import OpenSetAccumulator, OpenSetSpec

SPEC = OpenSetSpec.from_categories(CATS, unknown="unknown")


def _images(seed: int, n: int) -> list[tuple]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        gt, segs = _random_image(rng)
        for s in segs:  # some GT unknowns carry a kind, so the per-kind totals are resampled too
            if s["category_id"] == 100:
                s["unknown_kind"] = "within" if rng.random() < 0.5 else "outside"
        pred, psegs = _perturb(rng, gt, segs)
        out.append((gt, segs, pred, psegs))
    return out


def _accumulate(images, order=None) -> OpenSetAccumulator:
    acc = OpenSetAccumulator(SPEC)
    for i in (range(len(images)) if order is None else order):
        acc.add(*images[i], image_id=f"img{i}")
    return acc


IMAGES = _images(0, 24)
STATS = ImageStats.from_report(_accumulate(IMAGES).report())


def test_unit_weights_give_the_report():
    report = _accumulate(IMAGES).report()
    point = totals(STATS)
    assert set(point) == set(STATS.keys) and "PQ_unk_within" in point and "PQ_known_th" in point
    for k, v in point.items():
        assert v[0] == pytest.approx(report["percent"][k], abs=1e-9), k


def test_resample_equals_evaluating_the_duplicated_image_list():
    w = resample_weights(len(IMAGES), 4, seed=3)
    boot = totals(STATS, w)
    for b, row in enumerate(w):
        order = [i for i, c in enumerate(row.astype(int)) for _ in range(c)]
        assert len(order) == len(IMAGES) and len(set(order)) < len(IMAGES)  # duplicates drawn
        report = _accumulate(IMAGES, order).report()
        for k in STATS.keys:
            assert boot[k][b] == pytest.approx(report["percent"][k], abs=1e-9), (b, k)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.integers(0, 3), st.integers(0, 3), st.floats(0, 1)),
                min_size=3, max_size=12),
       st.integers(0, 2 ** 16))
def test_weighted_sums_equal_repeated_images(rows, seed):
    """One category: weights multiply per-image sums, exactly as repeating the images does."""
    stats_rows = [[i, 0, tp, fp, fn, iou * tp] for i, (tp, fp, fn, iou) in enumerate(rows)]
    block = {"image_ids": list(range(len(rows))), "category_ids": [1], "stats": stats_rows, "kind_stats": {},
             "groups": {"known": {"source": "image", "category_ids": [1]}}}
    stats = ImageStats.from_report(block)
    w = resample_weights(len(rows), 3, seed)
    got = totals(stats, w)["PQ_known"]
    for b in range(3):
        tp, fp, fn, iou = (sum(c * r[j] for c, r in zip(w[b], stats_rows)) for j in (2, 3, 4, 5))
        denom = tp + fp / 2 + fn / 2
        assert got[b] == pytest.approx(100 * iou / denom if denom else 0.0, abs=1e-9)
        assert 0.0 <= got[b] <= 100.0


def test_constant_report_has_a_point_interval():
    same = [IMAGES[0]] * 12
    stats = ImageStats.from_report(_accumulate(same).report())
    res = intervals(stats, resamples=200, seed=1)
    for k, v in res["percent"].items():
        assert v["high"] - v["low"] < 1e-9 and v["low"] == pytest.approx(v["value"], abs=1e-9), k


def test_paired_interval_with_itself_is_exactly_zero():
    res = paired(STATS, STATS, resamples=300, seed=2)
    for k, v in res["percent"].items():
        assert (v["difference"], v["low"], v["high"], v["sign_changes"]) == (0.0, 0.0, 0.0, 0.0), k
    assert significant_drops(res) == []


def test_same_seed_same_interval_other_seed_other():
    a, b, c = (intervals(STATS, 400, seed=s)["percent"] for s in (7, 7, 8))
    assert a == b
    assert any(a[k] != c[k] for k in a)
    assert all(v["low"] <= v["value"] + 1e-9 or v["low"] <= v["high"] for v in a.values())
    assert a["PQ_known"]["low"] < a["PQ_known"]["high"]  # 24 different images: a real spread


def test_paired_difference_detects_a_real_drop_and_orders_images():
    worse = []
    rng = np.random.default_rng(5)
    for gt, segs, _pred, _psegs in IMAGES:  # a worse model: every prediction shifted further
        p, ps = _perturb(rng, np.roll(gt, 3, axis=1), segs)
        worse.append((gt, segs, p, ps))
    bad = ImageStats.from_report(_accumulate(worse, order=list(range(len(worse)))[::-1]).report())
    res = paired(bad, STATS, resamples=500, seed=0)
    d = res["percent"]["PQ_known"]
    assert d["difference"] < 0 and d["high"] < 0 and d["sign_changes"] < 0.05
    assert any("PQ_known dropped" in f for f in significant_drops(res))
    assert significant_drops(res, tolerance=-d["difference"] + 100) == []  # a tolerance wider than the drop


def test_paired_needs_the_same_images():
    fewer = ImageStats.from_report(_accumulate(IMAGES[:10]).report())
    with pytest.raises(BootstrapInputError, match="same images"):
        paired(STATS, fewer, resamples=10)
    with pytest.raises(BootstrapInputError, match="per-image statistics"):
        ImageStats.from_report({"percent": {"PQ_known": 1.0}}, "stored.json")
    with pytest.raises(BootstrapInputError, match="coverage"):
        intervals(STATS, 10, ci=95)


def test_95_percent_interval_covers_the_truth_about_95_percent_of_draws():
    """A population of 4,000 images of known PQ: intervals from samples of 150 cover it in about
    95 % of 200 draws (binomial sd 1.5 %)."""
    rng = np.random.default_rng(11)
    pop = 4000
    tp = rng.poisson(3.0, pop).astype(float)
    fp = rng.poisson(1.0, pop).astype(float)
    fn = rng.poisson(1.2, pop).astype(float)
    iou = tp * rng.uniform(0.6, 0.95, pop)
    truth = 100 * iou.sum() / (tp.sum() + fp.sum() / 2 + fn.sum() / 2)
    covered, draws, n = 0, 200, 150
    for d in range(draws):
        idx = rng.choice(pop, n, replace=False)
        block = {"image_ids": list(range(n)), "category_ids": [1], "kind_stats": {},
                 "groups": {"known": {"source": "image", "category_ids": [1]}},
                 "stats": [[i, 0, tp[j], fp[j], fn[j], iou[j]] for i, j in enumerate(idx)]}
        v = intervals(ImageStats.from_report(block), resamples=400, seed=d)["percent"]["PQ_known"]
        covered += v["low"] <= truth <= v["high"]
    assert 0.90 <= covered / draws <= 0.99, covered / draws
