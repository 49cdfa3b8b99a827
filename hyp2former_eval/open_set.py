"""Open-set panoptic quality from segment maps alone: no model, no catalog, no torch.

:class:`OpenSetAccumulator` takes one image at a time (GT and predicted segment-id maps with
their ``segments_info``, dataset category ids), keeps every image's sums and builds the report of
the point values; the intervals drawn from those sums are :mod:`.bootstrap`'s
(:func:`~.bootstrap.interval_report`), the gates :mod:`.gates`'. Its totals, named once here and
in the README:

======================  =====================================  ==============================
report total            classes averaged                       panopticapi ``pq_compute``
======================  =====================================  ==============================
``known``               known things + known stuff             (none: it leaves out unknown)
``known_things``        known things                           (none)
``known_stuff``         known stuff                            = ``Stuff``
``unknown``             the ``unknown`` category               per-class entry of unknown
``unknown_within``      unknown, GT of kind ``within`` only    (none)
``unknown_outside``     unknown, GT of kind ``outside`` only   (none)
``all``                 known + ``unknown``                    = ``All``
``things``              known things + ``unknown``             = ``Things``
``stuff``               known stuff                            = ``Stuff``
======================  =====================================  ==============================

``unknown_within`` / ``unknown_outside`` score the unknowns of one kind (GT segments carry
``unknown_kind``, or the kind comes from ``held_out_kinds`` through ``original_category_id``):
the GT unknowns of the other kind become crowd regions, so predictions on them are neither TP
nor FP (panopticapi's crowd rule).

Flat metric names (``PQ_known``, ``SQ_unk_within``, ... in :data:`FLAT_NAMES`) are percent;
``report["fraction"]`` holds the same values as fractions of 1. Besides PQ: per-class
PQ/SQ/RQ/TP/FP/FN, recall of each held-out class (GT ``original_category_id``), and the false
unknowns by what they lie on (stuff, clutter stuff, known things, unknowns matched elsewhere,
VOID), and the GT unknowns that a predicted *known* segment matches at IoU > 0.5
(``claimed_unknowns``: the known side took them).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .anomaly import AnomalyAccumulator, anomaly_labels, components_from_segments
from .ground_truth import check_ground_truth
from .pq import VOID, PQStat, match_image, overlaps
from .table import ALL_TOTALS

__all__ = ["FALSE_UNKNOWN_PLACES", "FLAT_NAMES", "KINDS", "TOTALS", "OpenSetAccumulator", "OpenSetSpec", "auroc",
           "mask_overlaps"]

TOTALS = {t.name: t.suffix for t in ALL_TOTALS}  # report total -> flat suffix
FLAT_NAMES = tuple(f"{m}_{s}" for s in TOTALS.values() for m in ("PQ", "SQ", "RQ"))
KINDS = ("within", "outside")
FALSE_UNKNOWN_PLACES = ("stuff", "clutter", "known_thing", "unknown_elsewhere", "void")


@dataclass(frozen=True)
class OpenSetSpec:
    """What the report needs to know about the categories (dataset ids).

    Attributes:
        things / stuff: known thing and stuff category ids.
        unknown: the ``unknown`` category id (``None``: a closed-world split).
        names: category id -> name (per-class entries are keyed by name).
        held_out: held-out class id -> name (``original_category_id`` of GT unknowns).
        held_out_kinds: held-out class id -> ``within`` / ``outside``.
        clutter: stuff ids that are amorphous clutter (false unknowns on them are counted apart).
    """

    things: frozenset[int]
    stuff: frozenset[int]
    unknown: int | None = None
    names: dict[int, str] = field(default_factory=dict)
    held_out: dict[int, str] = field(default_factory=dict)
    held_out_kinds: dict[int, str] = field(default_factory=dict)
    clutter: frozenset[int] = frozenset()

    @classmethod
    def from_categories(cls, categories: Sequence[dict], unknown: int | str | None = "unknown",
                        held_out: dict[int, str] | None = None, held_out_kinds: dict[int, str] | None = None,
                        clutter: Iterable[int] = ()) -> OpenSetSpec:
        """From a COCO panoptic ``categories`` list; ``unknown`` by id or by name (``None``:
        no unknown category; a name that no category has: none either)."""
        names = {int(c["id"]): c["name"] for c in categories}
        unk = None
        if isinstance(unknown, str):
            unk = next((i for i, n in names.items() if n == unknown), None)
        elif unknown is not None:
            if int(unknown) not in names:
                raise ValueError(f"unknown category id {unknown} is not in the categories {sorted(names)}")
            unk = int(unknown)
        things = frozenset(int(c["id"]) for c in categories if c["isthing"] and int(c["id"]) != unk)
        stuff = frozenset(int(c["id"]) for c in categories if not c["isthing"] and int(c["id"]) != unk)
        return cls(things, stuff, unk, names, dict(held_out or {}), dict(held_out_kinds or {}), frozenset(clutter))

    @property
    def known(self) -> frozenset[int]:
        return self.things | self.stuff

    @property
    def categories(self) -> frozenset[int]:
        """Every scored category: the known ones and ``unknown`` (when the split has it)."""
        return self.known | ({self.unknown} if self.unknown is not None else frozenset())


def _kind_of(seg: dict, spec: OpenSetSpec) -> str | None:
    if "unknown_kind" in seg:
        return seg["unknown_kind"]
    return spec.held_out_kinds.get(seg.get("original_category_id"))


class OpenSetAccumulator:
    """Accumulates one split image by image; :meth:`report` gives the totals above.

    Accumulators of disjoint image sets add up (``+=``), so images can be scored in worker
    processes and merged.
    """

    def __init__(self, spec: OpenSetSpec, anomaly: AnomalyAccumulator | None = None) -> None:
        self.spec = spec
        # SegmentMeIfYouCan's metrics of the same images (a split with unknowns; :mod:`.anomaly`)
        self.anomaly = anomaly if spec.unknown is not None else None
        self.stat = PQStat()
        self.kind_stat = {k: PQStat() for k in KINDS}
        self.kind_seen = {k: 0 for k in KINDS}
        self.recall: dict[int, list[int]] = {}  # held-out id -> [matched, total]
        self.false_unknowns = dict.fromkeys(FALSE_UNKNOWN_PLACES, 0)
        self.claimed = [0, 0]  # GT unknowns matched by a predicted known segment, GT unknowns
        self.images = 0
        # Per image, in the order added: (image id, {category: [tp, fp, fn, iou]}, {kind: [tp, fp,
        # fn, iou] of the unknown category}); the PQ sums are sums of these (bootstrap.py).
        self.per_image: list[tuple[object, dict[int, list], dict[str, list]]] = []
        # Per image, in the same order: which segments the counts above came from, for a results
        # page that marks them (:mod:`.page`): ``false_unknowns`` [[predicted id, place]],
        # ``claimed`` [GT unknown ids a predicted known segment took], ``held_out`` [[GT id,
        # held-out class id, matched]]; empty on a closed-world split.
        self.notes: list[dict[str, list]] = []

    def __iadd__(self, other: OpenSetAccumulator) -> OpenSetAccumulator:
        self.stat += other.stat
        for k in KINDS:
            self.kind_stat[k] += other.kind_stat[k]
            self.kind_seen[k] += other.kind_seen[k]
        for cid, (m, n) in other.recall.items():
            r = self.recall.setdefault(cid, [0, 0])
            r[0] += m
            r[1] += n
        for k, v in other.false_unknowns.items():
            self.false_unknowns[k] += v
        self.claimed = [a + b for a, b in zip(self.claimed, other.claimed)]
        self.images += other.images
        self.per_image += other.per_image
        self.notes += other.notes
        if self.anomaly is not None and other.anomaly is not None:
            self.anomaly += other.anomaly
        return self

    def add(self, gt_ids: np.ndarray, gt_segments: list[dict], pred_ids: np.ndarray,
            pred_segments: list[dict], image_id: object = None, gt_check: dict | None = None,
            anomaly_map: np.ndarray | None = None) -> None:
        """Score one image (``[H, W]`` id maps, 0 = VOID; dataset category ids); ``image_id``
        names it in the per-image statistics (default: its position among the images added).

        ``gt_check``: the arguments of :func:`~.ground_truth.check_ground_truth` (``png``,
        ``where``, ``size``, ...): the GT is checked against them, its areas against the pixels
        counted here, before the image is scored. ``anomaly_map``: the model's per-pixel
        unknown score ``[H, W]`` in ``[0, 1]``, for the anomaly metrics' pixel curves (with an
        ``anomaly`` accumulator; its components come from the predicted unknown segments)."""
        spec = self.spec
        if gt_check is not None:  # the GT's size, ids and categories before a pixel is counted
            check_ground_truth(gt_ids.shape, gt_segments, **gt_check)
        ov = overlaps(gt_ids, gt_segments, pred_ids, pred_segments)
        if gt_check is not None:  # its areas from the counts just made
            check_ground_truth(gt_ids.shape, gt_segments, pixels=ov.gt_png_area,
                               **{k: v for k, v in gt_check.items() if k in ("png", "where", "error")})
        m = match_image(gt_ids, gt_segments, pred_ids, pred_segments, ov)
        self.stat += m.stat
        kind_sums: dict[str, list] = {}
        self.per_image.append((self.images if image_id is None else image_id,
                               {k: [c.tp, c.fp, c.fn, c.iou] for k, c in m.stat.cats.items()}, kind_sums))
        self.images += 1
        notes: dict[str, list] = {"false_unknowns": [], "claimed": [], "held_out": []}
        self.notes.append(notes)
        if spec.unknown is None:
            return
        gt_unknowns = [s for s in gt_segments if s["category_id"] == spec.unknown]
        for seg in gt_unknowns:
            if "original_category_id" in seg and not seg.get("iscrowd", 0):
                cid = int(seg["original_category_id"])
                r = self.recall.setdefault(cid, [0, 0])
                matched = seg["id"] in m.gt_matched
                r[0] += matched
                r[1] += 1
                notes["held_out"].append([seg["id"], cid, bool(matched)])
        kinds = {s["id"]: _kind_of(s, spec) for s in gt_unknowns}
        if not spec.held_out_kinds and not any(kinds.values()):
            kinds = {}  # no kinds in this dataset: the per-kind totals stay empty
        for k in KINDS if kinds or spec.held_out_kinds else ():
            # The GT unknowns of the other kind become crowd: predictions on them are ignored.
            self.kind_seen[k] += any(v == k for v in kinds.values())
            segs = [{**s, "iscrowd": 1} if s["id"] in kinds and kinds[s["id"]] != k else s for s in gt_segments]
            c = match_image(gt_ids, segs, pred_ids, pred_segments, ov).stat.cats.get(spec.unknown)
            if c is not None:
                t = self.kind_stat[k].cats[spec.unknown]
                t.tp, t.fp, t.fn, t.iou = t.tp + c.tp, t.fp + c.fp, t.fn + c.fn, t.iou + c.iou
                kind_sums[k] = [c.tp, c.fp, c.fn, c.iou]
        notes["false_unknowns"] = self._count_false_unknowns(m, gt_segments, pred_segments)
        notes["claimed"] = self._count_claimed(ov, gt_unknowns, pred_segments)
        if self.anomaly is not None:
            labels = anomaly_labels(gt_ids, gt_segments, spec.unknown)
            unknown_ids = [s["id"] for s in pred_segments if s["category_id"] == spec.unknown]
            self.anomaly.add(self.per_image[-1][0], labels, anomaly_map,
                             components_from_segments(pred_ids, unknown_ids, labels))

    def _count_claimed(self, ov, gt_unknowns: list[dict], pred_segments: list[dict]) -> list[int]:
        """GT unknowns (not crowd) that a predicted *known* segment matches at IoU > 0.5 (PQ's
        IoU, VOID pixels of the prediction left out): the known side took them. Returns their ids."""
        known = {s["id"] for s in pred_segments if s["category_id"] in self.spec.known}
        claimed = []
        for g in gt_unknowns:
            if g.get("iscrowd", 0):
                continue
            self.claimed[1] += 1
            area = g.get("area", ov.gt_png_area.get(g["id"], 0))
            for (gid, p), n in ov.intersections.items():
                if gid != g["id"] or p not in known:
                    continue
                if n / (ov.pred_area[p] + area - n - ov.intersections.get((VOID, p), 0)) > 0.5:
                    self.claimed[0] += 1
                    claimed.append(g["id"])
                    break
        return claimed

    def _count_false_unknowns(self, m, gt_segments: list[dict], pred_segments: list[dict]) -> list[list]:
        """Counts each predicted ``unknown`` segment that is a false positive by the place its
        largest overlap lies on; returns ``[[predicted id, place], ...]``."""
        spec = self.spec
        found = []
        gt_cat = {s["id"]: s["category_id"] for s in gt_segments}
        best: dict[int, tuple[int, int]] = {}  # pred id -> (pixels, gt id) of its largest overlap
        for (g, p), n in m.intersections.items():
            if p in m.false_positives and (p not in best or n > best[p][0]):
                best[p] = (n, g)
        for ps in pred_segments:
            p = ps["id"]
            if ps["category_id"] != spec.unknown or p not in m.false_positives:
                continue
            g = best[p][1]
            cat = gt_cat.get(g)
            if g == VOID or cat is None:
                place = "void"
            elif cat == spec.unknown:
                place = "unknown_elsewhere"
            elif cat in spec.clutter:
                place = "clutter"
            elif cat in spec.stuff:
                place = "stuff"
            else:
                place = "known_thing"
            self.false_unknowns[place] += 1
            found.append([p, place])
        return found

    # ------------------------------------------------------------------ report
    def _groups(self) -> dict[str, tuple[PQStat, set[int]]]:
        spec = self.spec
        unk = {spec.unknown} if spec.unknown is not None else set()
        groups = {
            "known": (self.stat, set(spec.known)), "known_things": (self.stat, set(spec.things)),
            "known_stuff": (self.stat, set(spec.stuff)), "all": (self.stat, set(spec.known) | unk),
            "things": (self.stat, set(spec.things) | unk), "stuff": (self.stat, set(spec.stuff)),
        }
        if spec.unknown is not None:
            groups["unknown"] = (self.stat, unk)
            for k in KINDS:
                groups[f"unknown_{k}"] = (self.kind_stat[k], unk)
        return groups

    def report(self, anomaly: bool = True) -> dict:
        """The report of the point values (a JSON-able dict); see the module docstring for the
        names. ``anomaly``: with the anomaly metrics' block (:meth:`anomaly_block`). Intervals:
        :func:`~.bootstrap.interval_report`."""
        spec = self.spec
        fraction: dict[str, float] = {}
        totals: dict[str, dict] = {}
        for name, (stat, ids) in self._groups().items():
            avg = stat.average(ids)
            suffix = TOTALS[name]
            totals[name] = {"PQ": 100 * avg["pq"], "SQ": 100 * avg["sq"], "RQ": 100 * avg["rq"],
                            "categories": avg["n"]}
            for key in ("pq", "sq", "rq"):
                fraction[f"{key.upper()}_{suffix}"] = avg[key]
        ids = sorted(spec.categories)
        per_class = {}
        for cid, v in self.stat.per_category(ids).items():
            c = self.stat.cats[cid]
            per_class[spec.names.get(cid, str(cid))] = {
                "id": cid, "PQ": 100 * v["pq"], "SQ": 100 * v["sq"], "RQ": 100 * v["rq"],
                "TP": c.tp, "FP": c.fp, "FN": c.fn}
        recall = {}
        for cid, (m, n) in sorted(self.recall.items()):
            recall[spec.held_out.get(cid, str(cid))] = {
                "id": cid, "kind": spec.held_out_kinds.get(cid), "matched": m, "total": n,
                "recall_percent": 100.0 * m / n if n else 0.0}
        return {
            "images": self.images,
            "percent": {k: 100 * v for k, v in fraction.items()},
            "fraction": fraction,
            "totals_percent": totals,
            "per_class_percent": per_class,
            "unknown_recall": recall,
            "false_unknowns": dict(self.false_unknowns) if spec.unknown is not None else {},
            "claimed_unknowns": ({"claimed": self.claimed[0], "total": self.claimed[1]}
                                 if spec.unknown is not None else {}),
            "images_with_unknowns_of_kind": dict(self.kind_seen),
            "per_image": self.per_image_block(),
        } | (self.anomaly_block() if anomaly else {})

    def anomaly_block(self) -> dict:
        """``{"anomaly": {"rules", "values"}}`` on a split with ground-truth unknowns (``{}``
        otherwise): the anomaly metrics (percent)."""
        if self.anomaly is None or not self.claimed[1]:
            return {}
        a = self.anomaly
        return {"anomaly": {"rules": {"name": a.rules.name, "min_pred": a.rules.min_pred, "min_gt": a.rules.min_gt},
                            "values": a.report()}}

    def per_image_block(self) -> dict:
        """Every image's PQ sums, for confidence intervals (:mod:`.bootstrap`): ``image_ids``,
        ``category_ids``, ``groups`` (flat suffix -> the categories it averages and its
        ``source``: ``image`` or a kind of unknown), ``stats`` rows ``[image index, category
        index, TP, FP, FN, IoU sum]`` and ``kind_stats`` rows ``[image index, TP, FP, FN, IoU
        sum]`` of the unknown category per kind; only non-zero entries are listed."""
        spec = self.spec
        cats = sorted(spec.categories)
        index = {c: i for i, c in enumerate(cats)}
        groups = {}
        for name, (stat, ids) in self._groups().items():
            source = next((k for k in KINDS if stat is self.kind_stat[k]), "image")
            groups[TOTALS[name]] = {"source": source, "category_ids": sorted(ids)}
        stats, kind_stats = [], {k: [] for k in KINDS}
        for i, (_, per_cat, per_kind) in enumerate(self.per_image):
            for c, v in sorted(per_cat.items()):
                if c in index:  # a category outside the spec is in no total
                    stats.append([i, index[c], *v])
            for k, v in per_kind.items():
                kind_stats[k].append([i, *v])
        return {"format": 1, "image_ids": [img for img, _, _ in self.per_image], "category_ids": cats,
                "groups": groups, "columns": ["image", "category", "TP", "FP", "FN", "IoU"], "stats": stats,
                "kind_stats": kind_stats}


def mask_overlaps(masks: np.ndarray, gt_ids: np.ndarray, segments: Sequence[dict]
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every GT segment against every binary mask, from one matrix product.

    Args:
        masks: ``[N, H, W]`` bool.
        gt_ids: ``[H, W]`` GT segment ids (0 = VOID).
        segments: the GT segments (``id``) to compare with, ``S`` of them.

    Returns:
        ``inter [S, N]`` (pixels in common), ``iou [S, N]`` (VOID pixels left out of the union,
        as in PQ) and the masks' areas ``area [N]``; float32.
    """
    n = masks.shape[0]
    flat = masks.reshape(n, gt_ids.size).astype(np.float32)
    area = flat.sum(1)
    ids = np.array([0] + [s["id"] for s in segments])
    onehot = (gt_ids.reshape(-1)[None] == ids[:, None]).astype(np.float32)  # [S + 1, HW]
    inter = onehot @ flat.T  # [S + 1, N]: VOID first
    union = area[None] + onehot.sum(1)[1:, None] - inter[1:] - inter[:1]
    return inter[1:], inter[1:] / np.maximum(union, 1), area


def auroc(scores: Sequence[float], labels: Sequence[bool]) -> float:
    """Area under the ROC curve of ``scores`` for ``labels`` (Mann-Whitney U, ties count ½);
    NaN when one class is empty."""
    s = np.asarray(scores, np.float64)
    y = np.asarray(labels, bool)
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if n_pos == 0 or n_neg == 0:
        return math.nan
    order = np.argsort(s, kind="mergesort")
    ranks = np.empty(len(s), np.float64)
    sorted_s = s[order]
    # average ranks of ties
    i = 0
    while i < len(s):
        j = i
        while j + 1 < len(s) and sorted_s[j + 1] == sorted_s[i]:
            j += 1
        ranks[order[i:j + 1]] = (i + j) / 2 + 1
        i = j + 1
    u = ranks[y].sum() - n_pos * (n_pos + 1) / 2
    return float(u / (n_pos * n_neg))
