"""SegmentMeIfYouCan's road-anomaly metrics: pixel AUPRC / FPR95 / AUROC and component sIoU / PPV / F1.

The road-anomaly field scores a per-pixel anomaly map, not panoptic segments. This module scores
it as the public benchmark code does (``SegmentMeIfYouCan/road-anomaly-benchmark``,
``road_anomaly_benchmark/metrics/``; the facts below are read from it, the code is ours):

* **Labels** (``process_frame`` docstring): 0 = in-distribution (road), 1 = anomaly / obstacle,
  255 = void; every metric is computed inside the region of interest, the non-void pixels
  (``mask_roi = label_pixel_gt < 255``). :func:`anomaly_labels` derives them from a panoptic
  ground truth: pixels of ``unknown`` segments are 1, of any other segment 0, VOID 255 (on
  Lost&Found: road 0, obstacles 1, the rest void, as the benchmark's ``LostAndFound`` labels).
* **Pixel metrics** (``pixel_classification_curves.curves_from_cmats``): the precision-recall and
  ROC curves over thresholds from high to low; FPR at 95 % TPR is the false-positive rate at the
  first threshold whose TPR reaches 0.95 (1.0 when none does); the best-F1 threshold is the
  argmax of pixel F1. Scores are taken at float16 precision, as the benchmark stores them
  (``Evaluation.save_output``: ``anomaly_p.astype(np.float16)``): the 15,361 float16 values of
  [0, 1] are the histogram bins (:func:`~.score_bins.quantise`, the value's bit pattern, which orders
  non-negative floats). We sweep every distinct score instead of a fixed grid and
  give AUPRC as average precision (``sum (R_n - R_{n-1}) P_n``, scikit-learn's
  ``average_precision_score``) and AUROC as the trapezoidal area with ``(0, 0)`` prepended
  (scikit-learn's ``roc_auc_score``); the tests hold both equal to scikit-learn's.
* **Components** (``instance_segmentation.default_instancer`` / ``segment_metrics`` /
  ``MetricSegment``): the ground truth's components are the 8-connected components of its
  anomaly pixels (``structure = np.ones((3, 3))``); ground-truth components under
  ``min_gt`` pixels become void; the prediction is the map above the best-F1 threshold
  (``anomaly_p > thresh_p``) with void pixels removed, its 8-connected components under
  ``min_pred`` pixels dropped; both are then restricted to the region of interest. For a ground
  truth component ``k`` and the predicted components ``K̂`` that meet it, sIoU = ``|k ∩ K̂| /
  (|K̂| + |k| - |k ∩ K̂| - |K̂ ∩ other GT components|)``. A predicted component ``p`` is scored
  by its **precision**, the share of its pixels that lie on ground-truth components
  (``segment_metrics``: ``prec_pred = intersection / |p|``), and FP = predicted components with
  precision < ``t`` (``fp = count_nonzero(prec_pred < t)``, since the benchmark's commit "use
  precision for determine false positive components"; before it, the same rule as the ground
  truth's with the roles swapped, ``sIoU_pred``, which we keep as the extra column
  ``sIoU_pred``). At each sIoU threshold ``t`` of 0.25, 0.30, ..., 0.75: TP = ground-truth
  components with sIoU >= t, FN = the others, FP as above, summed over the frames; F1(t) = 2 TP
  / (2 TP + FN + FP); mean F1 is the average over the 11 thresholds (``MetricSegment.aggregate``).
  The mean sIoU pools every ground-truth component of every frame, and PPV, the leaderboard's
  column (``fields_for_table``: ``prec_pred``), every predicted component's precision. Size
  filters (``MetricSegment.configs``): ``SegEval-ObstacleTrack`` 50 / 10 pixels
  (:data:`OBSTACLE_TRACK`, Lost&Found's and RoadObstacle's), ``SegEval-AnomalyTrack`` 500 / 100 (:data:`ANOMALY_TRACK`).
* **From segments** (no threshold): an open-set panoptic model already gives instances, so its
  predicted ``unknown`` segments can be scored as the components directly, as the benchmark
  scores a submitted mask (``anomaly_instances_from_mask``: void removed, the ground truth's
  filter, no filter on predictions). The benchmark labels a submitted binary mask's connected
  components; here each segment stays one component (two touching unknown instances stay two),
  unless ``merge_touching`` asks for the benchmark's reading.

Every total is a sum over frames, so the percentile bootstrap over images re-weights per-frame
sums (``weights [B, N]``), as :mod:`.bootstrap` does for PQ.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from .intervals import percentile_interval
from .pq import segment_positions
from .score_bins import F16_ONE, bin_value, quantise
from .user_errors import UserInputError

__all__ = [
    "ANOMALY_TRACK", "OBSTACLE_TRACK", "RULES", "SIOU_THRESHOLDS", "VOID", "AnomalyAccumulator", "AnomalyInputError",
    "ComponentRules", "ComponentScores", "anomaly_labels", "component_sious", "components_from_scores",
    "components_from_segments", "format_anomaly_table", "ground_truth_components", "pixel_metrics",
    "resampled_pixel_metrics",
]

VOID = 255
SIOU_THRESHOLDS = tuple(float(t) for t in np.linspace(0.25, 0.75, 11))  # MetricSegment: np.linspace(.25, .75, 11)
BINS = F16_ONE + 1  # histogram bins: every float16 value of [0, 1]


class AnomalyInputError(UserInputError, ValueError):
    """An anomaly map or label map that cannot be scored (shape, dtype, range)."""


@dataclass(frozen=True)
class ComponentRules:
    """The benchmark's component size filters (``MetricSegment.configs``).

    Attributes:
        name: the benchmark's config name.
        min_pred: predicted components with fewer pixels are dropped (``thresh_segsize``).
        min_gt: ground-truth components with fewer pixels become void (``thresh_instsize``).
    """

    name: str
    min_pred: int
    min_gt: int


OBSTACLE_TRACK = ComponentRules("SegEval-ObstacleTrack", 50, 10)
ANOMALY_TRACK = ComponentRules("SegEval-AnomalyTrack", 500, 100)
RULES = {r.name: r for r in (OBSTACLE_TRACK, ANOMALY_TRACK)}  # by the benchmark's config name


# ----------------------------------------------------------------------------- labels


def anomaly_labels(gt_ids: np.ndarray, segments: Sequence[dict], unknown_id: int) -> np.ndarray:
    """``[H, W]`` uint8 labels of a panoptic ground truth: 1 on segments whose ``category_id`` is
    ``unknown_id``, 0 on every other listed segment, :data:`VOID` elsewhere (id 0, unlisted ids).
    One table lookup per pixel (:func:`~.pq.segment_positions`)."""
    ids = np.asarray(gt_ids)
    keys = np.array(sorted({int(s["id"]) for s in segments}), np.int64)
    if not keys.size:
        return np.full(ids.shape, VOID, np.uint8)
    table = np.zeros(len(keys) + 1, np.uint8)
    table[0] = VOID
    table[1 + np.searchsorted(keys, [int(s["id"]) for s in segments if s["category_id"] == unknown_id])] = 1
    return table[segment_positions(ids.reshape(-1), keys)].reshape(ids.shape)


def _check_pair(scores: np.ndarray | None, labels: np.ndarray) -> None:
    if labels.ndim != 2:
        raise AnomalyInputError(f"a label map is [H, W], got shape {labels.shape}")
    if labels.dtype != np.uint8:
        raise AnomalyInputError(f"a label map is uint8 (0 / 1 / {VOID}), got {labels.dtype}")
    counts = np.bincount(labels.ravel(), minlength=256)  # a counting pass, no sort
    counts[[0, 1, VOID]] = 0
    if counts.any():
        raise AnomalyInputError(f"label values are 0 (in-distribution), 1 (anomaly) and {VOID} (void); got "
                                f"{np.nonzero(counts)[0][:5].tolist()}")
    if scores is not None:
        if scores.shape != labels.shape:
            raise AnomalyInputError(f"the anomaly map is {scores.shape}, its labels {labels.shape}: one score per "
                                    "pixel")
        if not np.isfinite(scores).all():
            raise AnomalyInputError("the anomaly map has NaN or infinite scores")


# ----------------------------------------------------------------------------- pixels


def _curve(pos: np.ndarray, neg: np.ndarray) -> tuple[np.ndarray, ...]:
    """(tp, fp, bin) at each distinct threshold, high to low: pixels with bin >= the threshold's."""
    tp, fp = np.cumsum(pos[::-1]), np.cumsum(neg[::-1])
    used = (pos[::-1] + neg[::-1]) > 0
    return tp[used], fp[used], (len(pos) - 1 - np.arange(len(pos)))[used]


def _nan_metrics() -> dict[str, float]:
    return {k: float("nan") for k in ("AUPRC", "AUROC", "FPR95", "best_F1", "threshold")}


def _curve_metrics(tp: np.ndarray, fp: np.ndarray, b: np.ndarray, p_total: float, n_total: float) -> dict[str, float]:
    """The metrics of :func:`pixel_metrics` from the curve ``(tp, fp, bin)`` at each distinct
    threshold, high to low (:func:`_curve`), of ``p_total`` anomaly and ``n_total`` other pixels."""
    precision, recall = tp / (tp + fp), tp / p_total
    tpr, fpr = recall, fp / n_total
    ap = float(np.sum(np.diff(np.concatenate([[0.0], recall])) * precision))
    auroc = float(np.trapz(np.concatenate([[0.0], tpr]), np.concatenate([[0.0], fpr])))
    reach = np.nonzero(tpr >= 0.95)[0]
    fpr95 = float(fpr[reach[0]]) if reach.size else 1.0
    f1 = 2 * tp / (2 * tp + fp + (p_total - tp))
    best = int(np.argmax(f1))
    return {"AUPRC": ap, "AUROC": auroc, "FPR95": fpr95, "best_F1": float(f1[best]),
            "threshold": float(bin_value(b[best]))}


def pixel_metrics(pos: np.ndarray, neg: np.ndarray) -> dict[str, float]:
    """AUPRC (average precision), AUROC, FPR at 95 % TPR, the best pixel F1 and its threshold
    from score histograms of anomaly (``pos``) and in-distribution (``neg``) pixels (``[BINS]``).

    The threshold is a float16 score: a pixel is predicted anomalous when its (float16) score is
    at least ``threshold``. NaN when one class has no pixel."""
    p_total, n_total = float(pos.sum()), float(neg.sum())
    if p_total == 0 or n_total == 0:
        return _nan_metrics()
    return _curve_metrics(*_curve(pos.astype(np.float64), neg.astype(np.float64)), p_total, n_total)


def resampled_pixel_metrics(weights: np.ndarray, pos: np.ndarray, neg: np.ndarray) -> list[dict[str, float]]:
    """:func:`pixel_metrics` of the weighted sums of per-frame histograms, one per row of the
    integer ``weights [B, N]`` (a frame's count in each bootstrap resample) over ``pos`` and
    ``neg [N, BINS]``: equal, float for float, to ``pixel_metrics(w @ pos, w @ neg)`` row by row.

    The frames' cumulative histograms are weighted instead (one product gives every resample's
    curve: the counts are integers, so every sum is exact in float64 in any order), and each
    resample's distinct thresholds are the bins where its cumulative counts grow."""
    w = np.asarray(weights, np.float64)
    cum_pos = w @ np.cumsum(np.asarray(pos, np.float64)[:, ::-1], axis=1)  # [B, BINS], high to low
    cum_neg = w @ np.cumsum(np.asarray(neg, np.float64)[:, ::-1], axis=1)
    bins = pos.shape[1] - 1 - np.arange(pos.shape[1])
    out = []
    for tp, fp in zip(cum_pos, cum_neg):
        p_total, n_total = float(tp[-1]), float(fp[-1])
        if p_total == 0 or n_total == 0:
            out.append(_nan_metrics())
            continue
        used = (np.diff(tp, prepend=0.0) + np.diff(fp, prepend=0.0)) > 0
        out.append(_curve_metrics(tp[used], fp[used], bins[used], p_total, n_total))
    return out


# ----------------------------------------------------------------------------- components


def _components(mask: np.ndarray) -> np.ndarray:
    """8-connected component labels of a boolean mask (0: background), int32."""
    if not mask.any():
        return np.zeros(mask.shape, np.int32)
    _, lab = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8, ltype=cv2.CV_32S)
    return lab


def _drop_small(lab: np.ndarray, minimum: int) -> np.ndarray:
    """``lab`` with components of fewer than ``minimum`` pixels set to 0, renumbered 1..n."""
    sizes = np.bincount(lab.ravel())
    keep = sizes >= minimum
    keep[0] = False
    new = np.zeros(len(sizes), np.int32)
    new[keep] = np.arange(1, int(keep.sum()) + 1)
    return new[lab]


def ground_truth_components(labels: np.ndarray, rules: ComponentRules) -> tuple[np.ndarray, np.ndarray]:
    """(component labels ``[H, W]``, numbered 1..n, and the region of interest ``[H, W]`` bool) of
    a label map: the 8-connected components of its anomaly pixels; those under ``rules.min_gt``
    pixels are void (out of the region, no component)."""
    _check_pair(None, labels)
    lab = _components(labels == 1)
    kept = _drop_small(lab, rules.min_gt)
    roi = labels != VOID
    if rules.min_gt > 1:
        roi &= ~((lab > 0) & (kept == 0))
    return kept, roi


def components_from_scores(scores: np.ndarray, labels: np.ndarray, threshold: float,
                           rules: ComponentRules) -> np.ndarray:
    """Predicted components ``[H, W]`` of an anomaly map: bin(score) >= bin(``threshold``)
    (``threshold`` from :func:`pixel_metrics`), void pixels removed, 8-connected components under
    ``rules.min_pred`` pixels dropped."""
    _check_pair(scores, labels)
    mask = (quantise(scores) >= quantise(threshold)) & (labels != VOID)
    return _drop_small(_components(mask), rules.min_pred)


def components_from_segments(pred_ids: np.ndarray, unknown_segment_ids: Sequence[int], labels: np.ndarray,
                             merge_touching: bool = False) -> np.ndarray:
    """Predicted components ``[H, W]`` from predicted ``unknown`` segments: each segment one
    component (``merge_touching``: the 8-connected components of their union, as the benchmark
    reads a submitted mask), void pixels removed, no size filter."""
    _check_pair(None, labels)
    ids = np.asarray(pred_ids)
    if ids.shape != labels.shape:
        raise AnomalyInputError(f"the prediction is {ids.shape}, its labels {labels.shape}")
    keys = np.array(sorted({int(i) for i in unknown_segment_ids}), np.int64)
    if not keys.size:
        return np.zeros(ids.shape, np.int32)
    out = segment_positions(ids.reshape(-1), keys).reshape(ids.shape).astype(np.int32)  # 1..n by id, 0 elsewhere
    out[labels == VOID] = 0
    return _components(out > 0) if merge_touching else out


class ComponentScores(NamedTuple):
    """One frame's component scores (module docstring): ``siou_gt [G]`` of each ground-truth
    component, ``siou_pred [P]`` and ``precision [P]`` of each predicted one."""

    siou_gt: np.ndarray
    siou_pred: np.ndarray
    precision: np.ndarray


def component_sious(gt: np.ndarray, pred: np.ndarray, roi: np.ndarray) -> ComponentScores:
    """The sIoU of each ground-truth component ``[G]``, and the sIoU and the precision of each
    predicted component ``[P]``, taken inside ``roi`` (module docstring). Labels are component
    numbers ``0..n`` (0: none); a number with no pixel in the ROI is no component. One
    ``bincount`` of the label pairs."""
    ng, np_ = int(gt.max(initial=0)) + 1, int(pred.max(initial=0)) + 1
    code = gt.astype(np.int64) * np_ + pred
    code[~roi] = ng * np_  # outside the ROI: one extra bin, dropped
    c = np.bincount(code.ravel(), minlength=ng * np_ + 1)[:-1].reshape(ng, np_).astype(np.float64)
    gi = np.concatenate([[0], np.nonzero(c[1:].sum(1) > 0)[0] + 1])
    pj = np.concatenate([[0], np.nonzero(c[:, 1:].sum(0) > 0)[0] + 1])
    c = c[np.ix_(gi, pj)]
    size_g, size_p = c.sum(1), c.sum(0)
    meet = c[1:, 1:] > 0  # [G, P]: components that intersect
    inter_g = c[1:, 1:].sum(1)  # |k ∩ K̂(k)|: every predicted pixel on k belongs to a component meeting k
    union_p = meet @ size_p[1:]
    adjust_g = meet @ (size_p[1:] - c[0, 1:]) - inter_g  # K̂(k) pixels on other GT components
    siou_gt = inter_g / (union_p + size_g[1:] - inter_g - adjust_g)
    inter_p = c[1:, 1:].sum(0)
    union_g = meet.T @ size_g[1:]
    adjust_p = meet.T @ (size_g[1:] - c[1:, 0]) - inter_p
    siou_pred = inter_p / (union_g + size_p[1:] - inter_p - adjust_p)
    return ComponentScores(siou_gt, siou_pred, inter_p / size_p[1:])


# ----------------------------------------------------------------------------- the accumulator


class AnomalyAccumulator:
    """Per-frame sums of the pixel and component metrics of one dataset.

    ``add(labels, scores=..., segments=...)`` once per frame: ``scores`` (an anomaly map,
    ``[H, W]`` in [0, 1]) feeds the pixel curves and, once the best-F1 threshold of the whole
    set is known (:meth:`totals`), the components of the map thresholded there;
    ``segment_components`` (from :func:`components_from_segments`) feeds the components scored
    without a threshold. Either may be left out. Memory: the score histograms of every frame
    (``2 x 15,361`` int32 each, one per float16 score) and, for the thresholded components, each frame's labels and
    quantised map as lossless PNG bytes (a smooth map compresses well). The threshold is chosen
    once, on the whole set, as the benchmark does; the bootstrap resamples the frames at it.
    """

    def __init__(self, rules: ComponentRules = OBSTACLE_TRACK) -> None:
        self.rules, self.bins = rules, BINS
        self.image_ids: list = []
        self.pos: list[np.ndarray] = []
        self.neg: list[np.ndarray] = []
        self._maps: list[tuple[bytes, bytes] | None] = []
        self.segments: list[ComponentScores | None] = []
        # (threshold, per-frame sIoUs of the maps thresholded there): the last computed, or, in an
        # accumulator rebuilt by from_frames (no maps), the ones it was given
        self._thresholded: tuple[float, list[ComponentScores | None]] | None = None
        self._has_scores = False  # an accumulator rebuilt by from_frames: its frames had maps

    def add(self, image_id, labels: np.ndarray, scores: np.ndarray | None = None,
            segment_components: np.ndarray | None = None) -> None:
        """One frame: ``labels [H, W]`` (0 / 1 / 255), an optional anomaly map ``[H, W]`` and
        optional predicted components ``[H, W]`` (0: none)."""
        labels = np.asarray(labels)
        _check_pair(None if scores is None else np.asarray(scores, np.float64), labels)
        self.image_ids.append(image_id)
        if scores is None:
            self.pos.append(np.zeros(self.bins, np.int32))
            self.neg.append(np.zeros(self.bins, np.int32))
            self._maps.append(None)
        else:
            q = quantise(scores)
            code = q.astype(np.int32) + self.bins * (labels == 1)  # [0, bins): in-distribution, [bins, 2 bins): anomaly
            code[labels == VOID] = 2 * self.bins
            hist = np.bincount(code.ravel(), minlength=2 * self.bins + 1).astype(np.int32)
            self.neg.append(hist[:self.bins])
            self.pos.append(hist[self.bins:2 * self.bins])
            self._maps.append((_encode(labels.astype(np.uint8)), _encode(q.astype(np.uint16))))
        if segment_components is None:
            self.segments.append(None)
        else:
            gt, roi = ground_truth_components(labels, self.rules)
            self.segments.append(component_sious(gt, np.asarray(segment_components), roi))

    def threshold_components(self, threshold: float) -> list[ComponentScores | None]:
        """The per-frame component sIoUs of the maps thresholded at ``threshold`` (kept for the
        next call at the same threshold)."""
        if self._thresholded is not None and self._thresholded[0] == threshold:
            return self._thresholded[1]
        if any(m is None for m in self._maps) and self._thresholded is not None:
            raise AnomalyInputError(f"this accumulator holds the maps' components at threshold "
                                    f"{self._thresholded[0]}, not {threshold} (rebuilt without its maps)")
        out: list[ComponentScores | None] = []
        for m in self._maps:
            if m is None:
                out.append(None)
                continue
            labels, q = _decode(m[0]), _decode(m[1])
            gt, roi = ground_truth_components(labels, self.rules)
            mask = (q >= quantise(threshold)) & (labels != VOID)
            pred = _drop_small(_components(mask), self.rules.min_pred)
            out.append(component_sious(gt, pred, roi))
        self._thresholded = (threshold, out)
        return out

    def map_threshold(self) -> float:
        """The best pixel-F1 threshold of the whole set (NaN without maps)."""
        if not self.has_scores:
            return float("nan")
        return pixel_metrics(np.sum(self.pos, axis=0), np.sum(self.neg, axis=0))["threshold"]

    def frames(self) -> dict:
        """Every frame's statistics, without the maps (NumPy arrays; picklable), from which
        :meth:`from_frames` rebuilds an accumulator that gives the same totals under any
        weights: the paired intervals of two models on the same images, computed elsewhere."""
        t = self.map_threshold()
        return {"rules": self.rules, "image_ids": list(self.image_ids),
                "pos": np.stack(self.pos) if self.pos else np.zeros((0, self.bins), np.int32),
                "neg": np.stack(self.neg) if self.neg else np.zeros((0, self.bins), np.int32),
                "has_scores": self.has_scores, "segments": list(self.segments), "map_threshold": t,
                "map": self.threshold_components(t) if np.isfinite(t) else None}

    @classmethod
    def from_frames(cls, frames: dict) -> AnomalyAccumulator:
        """The accumulator of :meth:`frames`' statistics (its maps' components held at the
        threshold they were taken at)."""
        acc = cls(frames["rules"])
        acc.image_ids = list(frames["image_ids"])
        acc.pos, acc.neg = list(frames["pos"]), list(frames["neg"])
        acc.segments = list(frames["segments"])
        acc._maps = [None] * len(acc.image_ids)
        acc._has_scores = bool(frames["has_scores"])
        if frames.get("map") is not None:
            acc._thresholded = (frames["map_threshold"], list(frames["map"]))
        return acc

    def __iadd__(self, other: AnomalyAccumulator) -> AnomalyAccumulator:
        """Append ``other``'s frames (another worker's share), in its order."""
        if other.rules != self.rules:
            raise AnomalyInputError("accumulators of other component rules cannot be merged")
        self.image_ids += other.image_ids
        self.pos += other.pos
        self.neg += other.neg
        self._maps += other._maps
        self.segments += other.segments
        self._thresholded = None
        return self

    @property
    def has_scores(self) -> bool:
        return self._has_scores or any(m is not None for m in self._maps)

    @property
    def has_segments(self) -> bool:
        return any(f is not None for f in self.segments)

    def totals(self, weights: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Every total under image ``weights [B, N]`` (``None``: each frame once, as ``[1]``):
        pixel ``AUPRC``, ``AUROC``, ``FPR95``, ``best_F1``, ``threshold`` (percent but the
        threshold), and per component source (``map`` at the full set's best-F1 threshold,
        ``segments``) ``sIoU``, ``PPV`` (mean precision of the predicted components), ``sIoU_pred``,
        ``mean_F1``, ``F1_25`` / ``F1_50`` / ``F1_75``."""
        n = len(self.image_ids)
        w = np.ones((1, n)) if weights is None else np.asarray(weights, np.float64)
        out: dict[str, np.ndarray] = {}
        if self.has_scores:
            rows = resampled_pixel_metrics(w, np.stack(self.pos), np.stack(self.neg))
            for k in ("AUPRC", "AUROC", "FPR95", "best_F1"):
                out[f"pixel/{k}"] = 100 * np.array([r[k] for r in rows])
            out["pixel/threshold"] = np.array([r["threshold"] for r in rows])
            full = self.map_threshold()
            if np.isfinite(full):
                out.update(_component_totals(self.threshold_components(full), w, "map"))
        if self.has_segments:
            out.update(_component_totals(self.segments, w, "segments"))
        return out

    def report(self) -> dict[str, float]:
        """The totals of the frames as they are (each once)."""
        return {k: float(v[0]) for k, v in self.totals().items()}

    def intervals(self, weights: np.ndarray, ci: float = 0.95) -> dict[str, dict[str, float]]:
        """``{key: {"value", "low", "high"}}``: each total and its central ``ci`` percentile
        interval over the resamples ``weights [B, N]`` (:func:`~.bootstrap.resample_weights`;
        the same draws as the PQ intervals of the same images, so the two are paired)."""
        point, boot = self.report(), self.totals(weights)
        out = {}
        for k, v in point.items():
            finite = boot[k][np.isfinite(boot[k])]  # (a resample without an anomaly pixel has none)
            lo, hi = percentile_interval(finite, ci) if finite.size else (np.nan, np.nan)
            out[k] = {"value": v, "low": lo, "high": hi}
        return out


TABLE_ROWS = (  # (label, key prefix, metrics)
    ("Pixels (anomaly map)", "pixel", ("AUPRC", "FPR95", "AUROC")),
    ("Components (map at best pixel F1)", "map", ("sIoU", "PPV", "mean_F1")),
    ("Components (unknown segments)", "segments", ("sIoU", "PPV", "mean_F1")),
)
TABLE_COLUMNS = ("AUPRC", "FPR95", "AUROC", "sIoU", "PPV", "mean_F1")


def format_anomaly_table(values: dict[str, float], intervals: dict | None = None, digits: int = 1) -> str:
    """A pipe table of the anomaly metrics (percent): one row per source present in ``values``
    (pixels, thresholded-map components, segment components), each cell with its interval
    ``[low, high]`` when ``intervals`` (from :meth:`AnomalyAccumulator.intervals`) has it."""
    head = "| source | " + " | ".join(c.replace("_", " ") for c in TABLE_COLUMNS) + " |"
    lines = [head, "|:--|" + "--:|" * len(TABLE_COLUMNS)]
    for label, prefix, metrics in TABLE_ROWS:
        if not any(f"{prefix}/{m}" in values for m in metrics):
            continue
        cells = []
        for c in TABLE_COLUMNS:
            key = f"{prefix}/{c}"
            if c not in metrics or key not in values:
                cells.append("")
                continue
            cell = f"{values[key]:.{digits}f}"
            iv = (intervals or {}).get(key)
            if iv is not None and np.isfinite(iv["low"]):
                cell += f" [{iv['low']:.{digits}f}, {iv['high']:.{digits}f}]"
            cells.append(cell)
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _encode(image: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise AnomalyInputError("could not encode a frame's map")
    return buf.tobytes()


def _decode(data: bytes) -> np.ndarray:
    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)


def _component_totals(frames: list[ComponentScores | None], w: np.ndarray, source: str) -> dict[str, np.ndarray]:
    """Component totals of per-frame sIoUs under weights ``[B, N]`` (frames without any: weight 0)."""
    t = np.array(SIOU_THRESHOLDS)
    n = len(frames)
    tp, fn, fp = np.zeros((n, len(t))), np.zeros((n, len(t))), np.zeros((n, len(t)))
    s_gt, n_gt, s_pr, s_prec, n_pr = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    for i, f in enumerate(frames):
        if f is None:
            continue
        tp[i] = (f.siou_gt[:, None] >= t).sum(0)
        fn[i] = (f.siou_gt[:, None] < t).sum(0)
        fp[i] = (f.precision[:, None] < t).sum(0)  # the benchmark's rule: a component's precision
        s_gt[i], n_gt[i] = f.siou_gt.sum(), len(f.siou_gt)
        s_pr[i], s_prec[i], n_pr[i] = f.siou_pred.sum(), f.precision.sum(), len(f.precision)
    TP, FN, FP = w @ tp, w @ fn, w @ fp  # [B, T]
    denom = 2 * TP + FN + FP
    with np.errstate(invalid="ignore", divide="ignore"):
        f1 = np.where(denom > 0, 2 * TP / np.where(denom > 0, denom, 1), np.nan)
        out = {f"{source}/sIoU": 100 * (w @ s_gt) / (w @ n_gt), f"{source}/PPV": 100 * (w @ s_prec) / (w @ n_pr),
               f"{source}/sIoU_pred": 100 * (w @ s_pr) / (w @ n_pr), f"{source}/mean_F1": 100 * f1.mean(1)}
    for k, thr in ((25, 0.25), (50, 0.5), (75, 0.75)):
        out[f"{source}/F1_{k}"] = 100 * f1[:, int(np.argmin(np.abs(t - thr)))]
    return out
