"""SegmentMeIfYouCan's pixel and component metrics (``hyp2former_eval.anomaly``): planted cases
computed by hand from the benchmark's definitions, the pixel metrics against scikit-learn, and
the properties the bootstrap relies on."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.metrics import average_precision_score, precision_recall_curve, roc_auc_score, roc_curve

from hyp2former_eval.anomaly import (
    OBSTACLE_TRACK,
    SIOU_THRESHOLDS,
    VOID,
    AnomalyAccumulator,
    AnomalyInputError,
    ComponentRules,
    anomaly_labels,
    component_sious,
    components_from_scores,
    components_from_segments,
    ground_truth_components,
    pixel_metrics,
    resampled_pixel_metrics,
)
from hyp2former_eval.bootstrap import resample_weights
from hyp2former_eval.score_bins import F16_ONE, bin_value, quantise

NO_FILTER = ComponentRules("none", 0, 0)


def _box(shape, rows, cols) -> np.ndarray:
    m = np.zeros(shape, bool)
    m[rows[0]:rows[1], cols[0]:cols[1]] = True
    return m


def _sious(labels: np.ndarray, pred_mask: np.ndarray, rules: ComponentRules = NO_FILTER):
    gt, roi = ground_truth_components(labels, rules)
    pred = components_from_scores(pred_mask.astype(float), labels, 0.5, rules)
    return component_sious(gt, pred, roi)


# ----------------------------------------------------------------------------- planted cases


def test_a_split_obstacle():
    """One 10x10 obstacle, predicted as two 10x4 halves with a 2-column gap: the GT component
    meets both (80 of its 100 pixels, no other GT) -> sIoU 80 / (80 + 100 - 80) = 0.8; each half
    meets the obstacle, whose other 40 covered pixels belong to the other half -> 40 / (100 + 40
    - 40 - 40) = 2/3."""
    labels = np.zeros((20, 20), np.uint8)
    labels[_box(labels.shape, (0, 10), (0, 10))] = 1
    pred = _box(labels.shape, (0, 10), (0, 4)) | _box(labels.shape, (0, 10), (6, 10))
    g, p, prec = _sious(labels, pred)
    assert g.tolist() == pytest.approx([0.8]) and p.tolist() == pytest.approx([2 / 3, 2 / 3])
    assert prec.tolist() == [1.0, 1.0]  # every pixel of each half lies on the obstacle
    acc = AnomalyAccumulator(NO_FILTER)
    acc.add(0, labels, segment_components=components_from_scores(pred.astype(float), labels, 0.5, NO_FILTER))
    r = acc.report()
    # The benchmark's rule: an FP is a predicted component whose precision is below t; both halves
    # have precision 1, so no FP at any t, TP 1 while the GT sIoU 0.8 >= t (all 11) -> F1 = 1.
    # (Read with sIoU_pred instead, both halves would be FPs at 0.70 and 0.75: F1 2 / (2 + 2) =
    # 0.5 there, mean F1 100 (9 + 2 * 0.5) / 11 = 90.9 and PPV 66.7: not the leaderboard's numbers.)
    assert r["segments/mean_F1"] == pytest.approx(100.0) and r["segments/F1_75"] == pytest.approx(100.0)
    assert r["segments/sIoU"] == pytest.approx(80.0) and r["segments/PPV"] == pytest.approx(100.0)
    assert r["segments/sIoU_pred"] == pytest.approx(100 * 2 / 3)


def test_which_component_is_a_false_positive_under_each_rule():
    """A 10x10 obstacle; predicted: a 10x4 strip inside it (precision 1, sIoU_pred 40 / 100 =
    0.4) and a 4x4 blob on the road (precision 0, sIoU_pred 0). By the benchmark's precision rule
    the blob is an FP at every t and the strip at none: at t <= 0.40 (4 thresholds) TP 1, FP 1 ->
    F1 2/3; above, TP 0, FN 1, FP 1 -> 0; mean F1 100 * 4 (2/3) / 11 = 24.2, PPV (1 + 0) / 2 = 50.
    By sIoU_pred the strip would also be an FP above 0.40: F1 0 there, the same 2/3 below (TP 1,
    FP 1) -> the same mean F1 here, PPV (0.4 + 0) / 2 = 20."""
    labels = np.zeros((20, 30), np.uint8)
    labels[_box(labels.shape, (0, 10), (0, 10))] = 1
    strip, blob = _box(labels.shape, (0, 10), (0, 4)), _box(labels.shape, (12, 16), (20, 24))
    g, p, prec = _sious(labels, strip | blob)
    assert g.tolist() == pytest.approx([0.4]) and sorted(p.tolist()) == pytest.approx([0.0, 0.4])
    assert sorted(prec.tolist()) == [0.0, 1.0]
    acc = AnomalyAccumulator(NO_FILTER)
    acc.add(0, labels, segment_components=components_from_scores((strip | blob).astype(float), labels, 0.5, NO_FILTER))
    r = acc.report()
    assert r["segments/mean_F1"] == pytest.approx(100 * 4 * (2 / 3) / 11)
    assert r["segments/PPV"] == pytest.approx(50.0) and r["segments/sIoU_pred"] == pytest.approx(20.0)
    assert r["segments/F1_25"] == pytest.approx(100 * 2 / 3) and r["segments/F1_50"] == pytest.approx(0.0)


def test_two_obstacles_in_one_prediction():
    """Two 10x5 obstacles 3 columns apart, one 10x13 prediction over both: each GT component's
    union loses the other's 50 pixels -> 50 / (130 + 50 - 50 - 50) = 0.625; the prediction meets
    both (100 pixels, none covered by another prediction) -> 100 / (100 + 130 - 100) = 10/13."""
    labels = np.zeros((12, 16), np.uint8)
    labels[_box(labels.shape, (0, 10), (0, 5)) | _box(labels.shape, (0, 10), (8, 13))] = 1
    g, p, _ = _sious(labels, _box(labels.shape, (0, 10), (0, 13)))
    assert g.tolist() == pytest.approx([0.625, 0.625]) and p.tolist() == pytest.approx([10 / 13])


def test_void_inside_the_region_is_not_scored():
    """A prediction lying on void is no component (no false positive); void pixels enter no
    pixel count; a prediction half on void keeps only its in-region half."""
    labels = np.zeros((10, 20), np.uint8)
    labels[:, 10:] = VOID
    labels[0:4, 0:4] = 1  # one 16-pixel obstacle
    pred = _box(labels.shape, (0, 4), (0, 4)) | _box(labels.shape, (5, 9), (12, 18))  # second blob on void only
    g, p, _ = _sious(labels, pred)
    assert g.tolist() == [1.0] and p.tolist() == [1.0]
    scores = np.where(labels == VOID, 1.0, 0.0)  # the highest scores on void: they must not count
    scores[0:4, 0:4] = 0.9
    m = pixel_metrics(*_hist(scores, labels))
    assert m["AUPRC"] == pytest.approx(1.0) and m["FPR95"] == 0.0 and m["AUROC"] == pytest.approx(1.0)


def test_size_filters():
    """Obstacle track: a 30-pixel predicted component is dropped (< 50); an 8-pixel obstacle
    becomes void (< 10), so the prediction on it is neither a TP nor an FP."""
    labels = np.zeros((30, 30), np.uint8)
    labels[0:10, 0:10] = 1  # 100 px obstacle
    labels[20:22, 20:24] = 1  # 8 px: void under the obstacle track's rule
    pred = (_box(labels.shape, (0, 10), (0, 10)) | _box(labels.shape, (12, 18), (12, 17))  # 30 px stray
            | _box(labels.shape, (20, 22), (20, 24)))
    gt, roi = ground_truth_components(labels, OBSTACLE_TRACK)
    assert gt.max() == 1 and not roi[20:22, 20:24].any()
    comps = components_from_scores(pred.astype(float), labels, 0.5, OBSTACLE_TRACK)
    assert comps.max() == 1  # the stray 30-pixel blob and the 8-pixel one (< 50) are gone
    g, p, _ = component_sious(gt, comps, roi)
    assert g.tolist() == [1.0] and p.tolist() == [1.0]
    # scored as segments there is no filter on predictions (the benchmark's submitted-mask rule): the stray is an FP
    segs = components_from_segments(np.where(pred, 7, 0), [7], labels, merge_touching=True)
    g, p, _ = component_sious(gt, segs, roi)
    assert g.tolist() == [1.0] and sorted(p.tolist()) == [0.0, 1.0]


def test_segments_stay_apart_unless_merged():
    """Two touching predicted unknown segments covering one obstacle: two components, each
    credited in full (the other's 16 pixels leave its union: 16 / (32 + 16 - 16 - 16) = 1), or,
    merged as the benchmark reads a binary mask, one."""
    labels = np.zeros((10, 10), np.uint8)
    labels[0:4, 0:8] = 1
    ids = np.zeros((10, 10), np.int64)
    ids[0:4, 0:4], ids[0:4, 4:8] = 11, 12
    gt, roi = ground_truth_components(labels, NO_FILTER)
    g, p, _ = component_sious(gt, components_from_segments(ids, [11, 12], labels), roi)
    assert g.tolist() == [1.0] and p.tolist() == [1.0, 1.0]
    g, p, _ = component_sious(gt, components_from_segments(ids, [11, 12], labels, merge_touching=True), roi)
    assert g.tolist() == [1.0] and p.tolist() == [1.0]


def test_labels_from_a_panoptic_ground_truth():
    ids = np.array([[0, 5, 5], [6, 6, 9]])
    segs = [{"id": 5, "category_id": 7}, {"id": 6, "category_id": 201}]  # id 9: unlisted -> void
    assert anomaly_labels(ids, segs, 201).tolist() == [[VOID, 0, 0], [1, 1, VOID]]


def test_bad_maps_are_one_line():
    labels = np.zeros((4, 4), np.uint8)
    with pytest.raises(AnomalyInputError, match="one score per"):
        AnomalyAccumulator().add(0, labels, scores=np.zeros((4, 5)))
    with pytest.raises(AnomalyInputError, match="NaN"):
        AnomalyAccumulator().add(0, labels, scores=np.full((4, 4), np.nan))
    with pytest.raises(AnomalyInputError, match="label values"):
        AnomalyAccumulator().add(0, np.full((4, 4), 3, np.uint8))


# ----------------------------------------------------------------------------- pixels vs scikit-learn


def _hist(scores: np.ndarray, labels: np.ndarray):
    acc = AnomalyAccumulator()
    acc.add(0, labels, scores=scores)
    return acc.pos[0], acc.neg[0]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), levels=st.sampled_from([16, 256, 4096]), frac=st.floats(0.02, 0.6),
       tiny=st.booleans())
def test_pixel_metrics_equal_scikit_learn(seed, levels, frac, tiny):
    """On maps of float16 scores (the benchmark's precision; ties included, and with ``tiny``
    scores down to 1e-6, which a linear grid would merge), AUPRC is scikit-learn's average
    precision, AUROC its roc_auc_score, FPR95 roc_curve's FPR at the first TPR >= 0.95, best F1
    the maximum over precision_recall_curve; void pixels are left out of all of them."""
    rng = np.random.default_rng(seed)
    labels = (rng.random((24, 32)) < frac).astype(np.uint8)
    labels[rng.random(labels.shape) < 0.1] = VOID
    if not ((labels == 1).any() and (labels == 0).any()):
        labels[0, 0], labels[0, 1] = 1, 0
    k = np.clip(rng.normal(levels * 0.4, levels * 0.25, labels.shape) + (labels == 1) * levels * 0.2, 0, levels - 1)
    scores = np.floor(k) / (levels - 1)
    if tiny:
        scores = scores ** 6  # many scores near 0
    scores = scores.astype(np.float16).astype(np.float64)
    m = pixel_metrics(*_hist(scores, labels))
    roi = labels != VOID
    y, s = labels[roi] == 1, scores[roi]
    assert m["AUPRC"] == pytest.approx(average_precision_score(y, s), abs=1e-12)
    assert m["AUROC"] == pytest.approx(roc_auc_score(y, s), abs=1e-12)
    fpr, tpr, _ = roc_curve(y, s, drop_intermediate=False)
    assert m["FPR95"] == pytest.approx(fpr[np.nonzero(tpr >= 0.95)[0][0]], abs=1e-12)
    prec, rec, thr = precision_recall_curve(y, s)
    f1 = 2 * prec * rec / np.maximum(prec + rec, 1e-300)
    assert m["best_F1"] == pytest.approx(f1.max(), abs=1e-12)
    # the threshold is one of the scores and attains that F1 (on ties, the highest such threshold)
    hit = s >= m["threshold"]
    assert m["threshold"] in set(s.tolist())
    assert 2 * (hit & y).sum() / (hit.sum() + y.sum()) == pytest.approx(f1.max(), abs=1e-12)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), frames=st.integers(1, 12), bins=st.sampled_from([1, 7, 300]),
       sparse=st.floats(0.0, 0.95), resamples=st.integers(1, 20))
def test_resampled_pixel_metrics_equal_each_resamples_histogram_float_for_float(seed, frames, bins, sparse,
                                                                                 resamples):
    """The bootstrap's pixel metrics (every resample from one product of cumulative histograms)
    are :func:`pixel_metrics` of each resample's summed histograms, exactly: empty bins, frames
    without anomaly pixels and resamples with none (NaN) included."""
    rng = np.random.default_rng(seed)
    pos = rng.integers(0, 50, (frames, bins)) * (rng.random((frames, bins)) > sparse)
    neg = rng.integers(0, 500, (frames, bins)) * (rng.random((frames, bins)) > sparse)
    pos[rng.random(frames) < 0.3] = 0  # frames with no anomaly pixel
    w = rng.multinomial(frames, np.ones(frames) / frames, size=resamples)
    got = resampled_pixel_metrics(w, pos, neg)
    want = [pixel_metrics(p, q) for p, q in zip(w @ pos.astype(np.float64), w @ neg.astype(np.float64))]
    assert len(got) == resamples
    for g, e in zip(got, want):
        assert g.keys() == e.keys()
        assert all(g[k] == e[k] or (np.isnan(g[k]) and np.isnan(e[k])) for k in g), (g, e)


def test_scores_are_binned_at_float16_precision_in_order():
    values = np.array([0.0, -0.0, 6e-8, 1e-6, 1e-3, 0.5, 0.999, 1.0, 1.5, -2.0])
    b = quantise(values)
    assert b.dtype == np.uint16 and b.max() == F16_ONE and b[1] == 0 and b[-1] == 0 and b[-2] == F16_ONE
    assert (np.diff(b[:8].astype(int)) >= 0).all() and len(set(b[:8].tolist())) == 7  # 0 and -0.0 one bin
    assert np.array_equal(bin_value(b[:8]), np.clip(values[:8], 0, 1).astype(np.float16).astype(np.float64))


# ----------------------------------------------------------------------------- properties


@st.composite
def _frame(draw):
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    h, w = 20, 24
    labels = np.zeros((h, w), np.uint8)
    for _ in range(draw(st.integers(0, 3))):
        y, x = rng.integers(0, h - 4), rng.integers(0, w - 4)
        labels[y:y + rng.integers(2, 6), x:x + rng.integers(2, 6)] = 1
    labels[rng.random((h, w)) < 0.05] = VOID
    scores = np.clip(labels * 0.6 + rng.random((h, w)) * 0.5, 0, 1)
    return labels, scores


@settings(max_examples=30, deadline=None)
@given(frames=st.lists(_frame(), min_size=1, max_size=4))
def test_sious_lie_in_the_unit_interval_and_ignore_label_order(frames):
    for labels, scores in frames:
        gt, roi = ground_truth_components(labels, NO_FILTER)
        pred = components_from_scores(scores, labels, 0.5, NO_FILTER)
        g, p, prec = component_sious(gt, pred, roi)
        assert ((0 <= g) & (g <= 1)).all() and ((0 <= p) & (p <= 1)).all()
        assert ((p <= prec + 1e-12) & (prec <= 1)).all()  # a component's sIoU never exceeds its precision
        perm = np.concatenate([[0], np.random.default_rng(0).permutation(np.arange(1, pred.max() + 1))]) \
            if pred.max() else np.array([0])
        g2, p2, _ = component_sious(gt, perm[pred], roi)
        assert np.allclose(g, g2) and np.allclose(np.sort(p), np.sort(p2))


@settings(max_examples=20, deadline=None)
@given(frames=st.lists(_frame(), min_size=2, max_size=5), seed=st.integers(0, 1000))
def test_a_resample_equals_the_evaluation_of_the_frames_it_draws(frames, seed):
    """The bootstrap re-weights per-frame sums: weights drawn by resample_weights give the totals
    of an accumulator fed the drawn frames, duplicates included (the map's threshold held fixed
    at the full set's, as the benchmark chooses it once)."""
    acc = AnomalyAccumulator(NO_FILTER)
    for i, (labels, scores) in enumerate(frames):
        acc.add(i, labels, scores=scores, segment_components=components_from_scores(scores, labels, 0.5, NO_FILTER))
    w = resample_weights(len(frames), 1, seed)
    drawn = AnomalyAccumulator(NO_FILTER)
    for i, count in enumerate(w[0].astype(int)):
        for _ in range(count):
            labels, scores = frames[i]
            drawn.add(i, labels, scores=scores,
                      segment_components=components_from_scores(scores, labels, 0.5, NO_FILTER))
    rebuilt = AnomalyAccumulator.from_frames(acc.frames())  # no maps: their components at the set's threshold
    again = rebuilt.totals(w)
    got, want = acc.totals(w), drawn.report()
    assert set(again) == set(got) and all(np.allclose(again[k], got[k], equal_nan=True) for k in got)
    for k, v in want.items():
        if k.startswith("map/"):
            continue  # the drawn set may choose another threshold
        assert np.isnan(v) and np.isnan(got[k][0]) or got[k][0] == pytest.approx(v), k
    assert set(got) >= {"pixel/AUPRC", "segments/mean_F1"}


def test_the_thresholded_map_uses_the_best_f1_threshold():
    labels = np.zeros((16, 16), np.uint8)
    labels[2:8, 2:8] = 1
    scores = np.full(labels.shape, 0.1)
    scores[2:8, 2:8] = 0.8
    scores[10:14, 10:14] = 0.5  # a weaker blob: under the best-F1 threshold (0.8 as float16)
    acc = AnomalyAccumulator(NO_FILTER)
    acc.add(0, labels, scores=scores)
    r = acc.report()
    assert r["pixel/threshold"] == float(np.float16(0.8))
    assert r["map/mean_F1"] == pytest.approx(100.0) and r["pixel/best_F1"] == pytest.approx(100.0)
    assert len(SIOU_THRESHOLDS) == 11 and SIOU_THRESHOLDS[0] == 0.25 and SIOU_THRESHOLDS[-1] == 0.75

