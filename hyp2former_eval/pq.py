"""Panoptic quality, with panopticapi's exact definitions (``pq_compute``), in memory.

Per image: a GT segment and a prediction of the same category match when IoU > 0.5, where the
union excludes the prediction's pixels on VOID (id 0) GT; crowd GT segments never match;
an unmatched prediction is a false positive unless more than half of it lies on VOID or on a
crowd region of its own category. Per category ``PQ = Σ IoU / (TP + FP/2 + FN/2)``,
``SQ = Σ IoU / TP``, ``RQ = TP / (TP + FP/2 + FN/2)``; averages skip categories with no TP, FP
or FN. Matches panopticapi number for number (see tests/test_open_set_evaluator.py).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

__all__ = ["ImageMatch", "Overlaps", "PQStat", "match_image", "overlaps", "pq_image", "segment_positions", "OFFSET",
           "VOID"]

OFFSET = 256 * 256 * 256
VOID = 0


@dataclass
class _Cat:
    tp: int = 0
    fp: int = 0
    fn: int = 0
    iou: float = 0.0


@dataclass
class PQStat:
    """Accumulated TP/FP/FN/IoU per category id, plus matched GT segments (for recall)."""

    cats: dict[int, _Cat] = field(default_factory=lambda: defaultdict(_Cat))

    def __iadd__(self, other: PQStat) -> PQStat:
        for k, v in other.cats.items():
            c = self.cats[k]
            c.tp, c.fp, c.fn, c.iou = c.tp + v.tp, c.fp + v.fp, c.fn + v.fn, c.iou + v.iou
        return self

    def per_category(self, cat_ids) -> dict[int, dict[str, float]]:
        out = {}
        for k in cat_ids:
            c = self.cats.get(k, _Cat())
            denom = c.tp + 0.5 * c.fp + 0.5 * c.fn
            if denom == 0:
                continue
            out[k] = {"pq": c.iou / denom, "sq": c.iou / c.tp if c.tp else 0.0, "rq": c.tp / denom}
        return out

    def average(self, cat_ids) -> dict[str, float]:
        """Mean PQ/SQ/RQ over ``cat_ids`` that occur (``n``: how many); zeros when none do."""
        per = self.per_category(cat_ids)
        n = len(per)
        if n == 0:
            return {"pq": 0.0, "sq": 0.0, "rq": 0.0, "n": 0}
        return {k: sum(v[k] for v in per.values()) / n for k in ("pq", "sq", "rq")} | {"n": n}


@dataclass
class ImageMatch:
    """Everything :func:`match_image` learns about one image.

    Attributes:
        stat: the image's TP/FP/FN/IoU per category.
        gt_matched / pred_matched: ids of the matched GT / predicted segments.
        false_positives: ids of the predicted segments counted as FP.
        intersections: ``{(gt_id, pred_id): pixels}`` for every overlapping pair (gt_id 0 = VOID).
        pred_area: ``{pred_id: pixels}``.
    """

    stat: PQStat
    gt_matched: set[int]
    pred_matched: set[int]
    false_positives: set[int]
    intersections: dict[tuple[int, int], int]
    pred_area: dict[int, int]


def pq_image(
    gt_ids: np.ndarray,
    gt_segments: list[dict],
    pred_ids: np.ndarray,
    pred_segments: list[dict],
) -> tuple[PQStat, set[int]]:
    """PQ statistics of one image: the :class:`PQStat` and the ids of matched GT segments
    (:func:`match_image` has the details)."""
    m = match_image(gt_ids, gt_segments, pred_ids, pred_segments)
    return m.stat, m.gt_matched


@dataclass
class Overlaps:
    """Pixel counts of one GT / prediction pair: ``intersections[(gt_id, pred_id)]`` (gt_id 0 =
    VOID; GT pixels of ids missing from segments_info are left out), ``gt_png_area`` and
    ``pred_area`` per id."""

    intersections: dict[tuple[int, int], int]
    gt_png_area: dict[int, int]
    pred_area: dict[int, int]


ID_LIMIT = 1 << 24  # COCO panoptic ids are 24-bit (three 8-bit channels)
_LUT: list[np.ndarray] = []  # one [2^24] uint16 lookup table per process, all zeros between calls


def _lut() -> np.ndarray:
    if not _LUT:  # 32 MiB of zero pages: only those of the ids looked up are ever touched
        _LUT.append(np.zeros(ID_LIMIT, np.uint16))
    return _LUT[0]


def segment_positions(ids: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """``[H·W]`` position of each pixel's id among the sorted ``keys``, plus one (0: an id that is
    not a key), from a lookup table: one gather per pixel, no search and no sort. Ids or keys
    outside ``[0, 2^24)``, or 2^16 keys or more, take a binary search instead."""
    if ids.dtype.kind not in "iu":
        ids = ids.astype(np.int64)
    small = len(keys) < np.iinfo(np.uint16).max and keys[0] >= 0 and keys[-1] < ID_LIMIT and ids.size > 0
    if small and ids.dtype != np.uint32:  # decoded PNGs are uint32 below 2^24 by construction
        small = bool(ids.min() >= 0 and ids.max() < ID_LIMIT)
    if not small:
        pos = np.minimum(np.searchsorted(keys, ids), len(keys) - 1)
        return np.where(keys[pos] == ids, pos + 1, 0)
    lut = _lut()
    lut[keys] = np.arange(1, len(keys) + 1, dtype=np.uint16)
    try:
        return lut[ids]
    finally:
        lut[keys] = 0


def overlaps(gt_ids: np.ndarray, gt_segments: list[dict], pred_ids: np.ndarray,
             pred_segments: list[dict]) -> Overlaps:
    """Count every (GT segment, predicted segment) overlap in one pass: each pixel's id is looked
    up among the listed segments (a table, :func:`segment_positions`) and the pairs are counted with
    one ``bincount``; no pixel is sorted or searched.

    Raises:
        ValueError: the maps' sizes differ, or a predicted id is in the map but not in
            ``pred_segments`` (or listed without pixels).
    """
    if gt_ids.shape != pred_ids.shape:  # panopticapi would fail too
        raise ValueError(f"GT {gt_ids.shape} and prediction {pred_ids.shape} sizes differ")
    gkeys = np.unique(np.array([VOID] + [s["id"] for s in gt_segments], np.int64))
    pkeys = np.unique(np.array([VOID] + [s["id"] for s in pred_segments], np.int64))
    g = segment_positions(gt_ids.reshape(-1), gkeys)  # 0: a GT id missing from segments_info
    p = segment_positions(pred_ids.reshape(-1), pkeys)
    cols = len(pkeys) + 1
    cells = (len(gkeys) + 1) * cols
    pair = g.astype(np.uint16 if cells <= 1 << 16 else np.int64)
    pair *= cols
    pair += p
    counts = np.bincount(pair, minlength=cells).reshape(len(gkeys) + 1, cols)
    if counts[:, 0].any():
        unlisted = np.unique(pred_ids.reshape(-1)[p == 0]).tolist()
        raise ValueError(f"predicted segment ids {unlisted} are in the map but not in segments_info")
    counts = counts[:, 1:]
    pred_area = dict(zip(pkeys.tolist(), counts.sum(0).tolist()))
    absent = [s["id"] for s in pred_segments if pred_area.get(s["id"], 0) == 0]
    if absent:
        raise ValueError(f"predicted segment ids {absent} are in segments_info but have no pixels")
    pred_area = {k: v for k, v in pred_area.items() if v > 0}
    listed = counts[1:]
    gt_png_area = dict(zip(gkeys.tolist(), listed.sum(1).tolist()))
    rows, cols_ = np.nonzero(listed)
    inter = {(int(gkeys[r]), int(pkeys[c])): int(listed[r, c]) for r, c in zip(rows.tolist(), cols_.tolist())}
    return Overlaps(inter, gt_png_area, pred_area)


def match_image(
    gt_ids: np.ndarray,
    gt_segments: list[dict],
    pred_ids: np.ndarray,
    pred_segments: list[dict],
    precomputed: Overlaps | None = None,
) -> ImageMatch:
    """Match one image's prediction to its GT with panopticapi's rules.

    Args:
        gt_ids / pred_ids: ``[H, W]`` segment-id maps (0 = VOID).
        gt_segments: ``id``, ``category_id``, ``iscrowd`` (dataset category ids).
        pred_segments: ``id``, ``category_id``.
        precomputed: :func:`overlaps` of the same maps (e.g. to score the image again with
            other ``iscrowd`` flags without counting pixels again).

    Raises:
        ValueError: a map holds a segment id that its segment list lacks, or vice versa.
    """
    ov = precomputed if precomputed is not None else overlaps(gt_ids, gt_segments, pred_ids, pred_segments)
    gt = {s["id"]: s for s in gt_segments}
    pred = {s["id"]: s for s in pred_segments}
    # As panopticapi: GT areas come from segments_info ("area"; the PNG count if absent), GT ids
    # missing from segments_info are ignored, and every unmatched non-crowd GT segment is a FN.
    gt_area = {g: s.get("area", ov.gt_png_area.get(g, 0)) for g, s in gt.items()}
    pred_area = ov.pred_area
    inter = ov.intersections

    stat = PQStat()
    gt_matched, pred_matched = set(), set()
    for (g, p), n in inter.items():
        if g not in gt or p == VOID:
            continue
        gs, ps = gt[g], pred[p]
        if gs.get("iscrowd", 0) or gs["category_id"] != ps["category_id"]:
            continue
        union = pred_area[p] + gt_area[g] - n - inter.get((VOID, p), 0)
        iou = n / union
        if iou > 0.5:
            c = stat.cats[gs["category_id"]]
            c.tp += 1
            c.iou += iou
            gt_matched.add(g)
            pred_matched.add(p)

    crowd_by_cat = {}
    for g, gs in gt.items():
        if g in gt_matched:
            continue
        if gs.get("iscrowd", 0):
            crowd_by_cat[gs["category_id"]] = g  # panopticapi keeps one crowd id per category
            continue
        stat.cats[gs["category_id"]].fn += 1
    false_positives = set()
    for p, ps in pred.items():
        if p in pred_matched:
            continue
        ignored = inter.get((VOID, p), 0)
        crowd = crowd_by_cat.get(ps["category_id"])
        if crowd is not None:
            ignored += inter.get((crowd, p), 0)
        if ignored / pred_area[p] > 0.5:
            continue
        stat.cats[ps["category_id"]].fp += 1
        false_positives.add(p)
    return ImageMatch(stat, gt_matched, pred_matched, false_positives, inter, pred_area)
