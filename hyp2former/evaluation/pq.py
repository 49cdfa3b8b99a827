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

__all__ = ["PQStat", "pq_image", "OFFSET", "VOID"]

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


def pq_image(
    gt_ids: np.ndarray,
    gt_segments: list[dict],
    pred_ids: np.ndarray,
    pred_segments: list[dict],
) -> tuple[PQStat, set[int]]:
    """PQ statistics of one image.

    Args:
        gt_ids / pred_ids: ``[H, W]`` segment-id maps (0 = VOID).
        gt_segments: ``id``, ``category_id``, ``iscrowd`` (dataset category ids).
        pred_segments: ``id``, ``category_id``.

    Returns:
        The image's :class:`PQStat` and the ids of matched GT segments.

    Raises:
        ValueError: a map holds a segment id that its segment list lacks, or vice versa.
    """
    if gt_ids.shape != pred_ids.shape:  # panopticapi would fail too
        raise ValueError(f"GT {gt_ids.shape} and prediction {pred_ids.shape} sizes differ")
    gt_ids = gt_ids.astype(np.int64)
    pred_ids = pred_ids.astype(np.int64)
    gt = {s["id"]: s for s in gt_segments}
    pred = {s["id"]: s for s in pred_segments}
    gt_u, gt_a = np.unique(gt_ids, return_counts=True)
    pr_u, pr_a = np.unique(pred_ids, return_counts=True)
    # As panopticapi: GT areas come from segments_info ("area"; the PNG count if absent), GT ids
    # missing from segments_info are ignored, and every unmatched non-crowd GT segment is a FN.
    png_area = dict(zip(gt_u.tolist(), gt_a.tolist()))
    gt_area = {g: s.get("area", png_area.get(g, 0)) for g, s in gt.items()}
    pred_area = dict(zip(pr_u.tolist(), pr_a.tolist()))
    missing = [i for i in pred_area if i != VOID and i not in pred]
    if missing:
        raise ValueError(f"predicted segment ids {missing} are in the map but not in segments_info")
    absent = [i for i in pred if i not in pred_area]
    if absent:
        raise ValueError(f"predicted segment ids {absent} are in segments_info but have no pixels")

    joint = gt_ids * OFFSET + pred_ids
    ju, jc = np.unique(joint, return_counts=True)
    inter = {(int(k // OFFSET), int(k % OFFSET)): int(c) for k, c in zip(ju, jc)}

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
    return stat, gt_matched
