"""Confidence intervals of open-set PQ by resampling images (percentile bootstrap).

Every PQ / SQ / RQ total is a function of per-category sums of TP, FP, FN and IoU over the
images, so a bootstrap resample (``N`` images drawn with replacement from the ``N`` scored) is a
*re-weighting* of the per-image sums kept in a report's ``per_image`` block
(:meth:`~.open_set.OpenSetAccumulator.per_image_block`), not a re-evaluation: the
resampled sums of ``B`` resamples are one product ``W [B, N] @ X [N, C·4]``. A category enters a
resample's average only when it has a TP, FP or FN there (panopticapi's rule), so a resample
equals the evaluation of the image list it draws, duplicates included.

:class:`Bootstrap` is the one call every caller makes (both evaluators, the command line's
``--compare``, the paper tables' rows, the trade-off sweep, the zoo report): it draws the
resamples of each *split* (a set of images) once, and every report of that split is resampled
with the same draws, so any quantity built from several reports of one split (a difference, ΔPQ
across two passes, a frontier) is paired. Its methods:

* :meth:`Bootstrap.intervals`: the percentile interval of every total of one report;
* :meth:`Bootstrap.paired`: the interval of each difference between two reports of the *same
  images* (two models, or two settings), and the fraction of resamples whose difference has the
  other sign than the observed one;
* :meth:`Bootstrap.draw` / :meth:`Bootstrap.interval`: the resampled totals of a report and the
  interval of any array built from them.

:func:`intervals` and :func:`paired` are the one-report and two-report calls in one line;
:func:`interval_report` is an accumulator's report with its intervals.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .intervals import percentile_interval
from .open_set import KINDS, TOTALS, OpenSetAccumulator
from .user_errors import UserInputError

__all__ = ["Bootstrap", "BootstrapInputError", "ImageStats", "align", "anomaly_block", "interval_report", "intervals",
           "paired", "percentile_interval", "resample_weights", "totals"]

METRICS = ("PQ", "SQ", "RQ")
CHUNK = 256  # resamples per matrix product (bounds the memory of large reports)


class BootstrapInputError(UserInputError, ValueError):
    """A report without per-image statistics, or two reports of different images."""


@dataclass(frozen=True)
class ImageStats:
    """The per-image PQ sums of one report, dense.

    Attributes:
        image_ids: ``N`` image ids, in the report's order.
        sums: ``[N, S, 4]`` float64: TP, FP, FN and IoU sum per image and *slot*; the slots are
            the report's categories, then the unknown category once per kind of unknown.
        groups: flat suffix (``known``, ``unk_within``, ...) -> ``[S]`` bool, the slots it averages.
    """

    image_ids: tuple
    sums: np.ndarray
    groups: dict[str, np.ndarray]

    @classmethod
    def from_report(cls, report: dict, where: str = "the report") -> ImageStats:
        """From a report (or its ``per_image`` block alone)."""
        block = report.get("per_image", report if "stats" in report else None)
        if not isinstance(block, dict) or "stats" not in block:
            raise BootstrapInputError(
                f"{where} has no per-image statistics ('per_image' block), so it cannot be resampled; "
                "evaluate it again with this version of the evaluator")
        try:
            cats = list(block["category_ids"])
            kinds = sorted(block.get("kind_stats", {}))
            n, s = len(block["image_ids"]), len(cats) + len(kinds)
            sums = np.zeros((n, s, 4), np.float64)
            rows = np.asarray(block["stats"], np.float64).reshape(-1, 6)
            np.add.at(sums, (rows[:, 0].astype(np.int64), rows[:, 1].astype(np.int64)), rows[:, 2:])
            for j, k in enumerate(kinds):
                kr = np.asarray(block["kind_stats"][k], np.float64).reshape(-1, 5)
                np.add.at(sums, (kr[:, 0].astype(np.int64), len(cats) + j), kr[:, 1:])
            slot = {c: i for i, c in enumerate(cats)}
            groups = {}
            for suffix, g in block["groups"].items():
                mask = np.zeros(s, bool)
                if g["source"] == "image":
                    mask[[slot[c] for c in g["category_ids"]]] = True
                else:  # a kind's total: the unknown category's slot of that kind
                    mask[len(cats) + kinds.index(g["source"])] = bool(g["category_ids"])
                groups[suffix] = mask
        except (KeyError, TypeError, ValueError, IndexError) as e:
            raise BootstrapInputError(f"{where}: malformed 'per_image' block ({type(e).__name__}: {e})") from e
        return cls(tuple(block["image_ids"]), sums, groups)

    @classmethod
    def of(cls, source: ImageStats | OpenSetAccumulator | dict, where: str = "the report") -> ImageStats:
        """From an accumulator (its arrays, in this process), a report or its ``per_image`` block."""
        if isinstance(source, ImageStats):
            return source
        if isinstance(source, OpenSetAccumulator):
            return cls.from_accumulator(source)
        return cls.from_report(source, where)

    @classmethod
    def from_accumulator(cls, acc: OpenSetAccumulator) -> ImageStats:
        """The per-image sums an accumulator holds, with the slots and groups of its report's
        ``per_image`` block (:meth:`from_report` of that block gives the same)."""
        spec = acc.spec
        cats = sorted(spec.categories)
        kinds = sorted(KINDS)
        slot = {c: i for i, c in enumerate(cats)}
        sums = np.zeros((len(acc.per_image), len(cats) + len(kinds), 4), np.float64)
        for i, (_, per_cat, per_kind) in enumerate(acc.per_image):
            for c, v in per_cat.items():
                if c in slot:  # a category outside the spec is in no total
                    sums[i, slot[c]] = v
            for k, v in per_kind.items():
                sums[i, len(cats) + kinds.index(k)] = v
        groups = {}
        for name, (stat, ids) in acc._groups().items():
            mask = np.zeros(sums.shape[1], bool)
            kind = next((k for k in KINDS if stat is acc.kind_stat[k]), None)
            if kind is None:
                mask[[slot[c] for c in ids]] = True
            else:
                mask[len(cats) + kinds.index(kind)] = bool(ids)
            groups[TOTALS[name]] = mask
        return cls(tuple(img for img, _, _ in acc.per_image), sums, groups)

    @property
    def keys(self) -> list[str]:
        """The flat metric names (``PQ_known``, ...) this report's totals give."""
        return [f"{m}_{g}" for g in self.groups for m in METRICS]

    def subset(self, image_ids: Sequence) -> ImageStats:
        """The same statistics for ``image_ids`` (each once, in that order)."""
        pos = {img: i for i, img in enumerate(self.image_ids)}
        return ImageStats(tuple(image_ids), self.sums[[pos[i] for i in image_ids]], self.groups)


def align(a: ImageStats, b: ImageStats, names: tuple[str, str] = ("the report", "the other report")
          ) -> tuple[ImageStats, ImageStats]:
    """``a`` and ``b`` in one image order; they must hold the same images."""
    if set(a.image_ids) != set(b.image_ids) or len(a.image_ids) != len(b.image_ids):
        only_a = sorted(map(str, set(a.image_ids) - set(b.image_ids)))[:3]
        only_b = sorted(map(str, set(b.image_ids) - set(a.image_ids)))[:3]
        raise BootstrapInputError(
            f"a paired interval needs the same images in both: {names[0]} has {len(a.image_ids)} "
            f"(e.g. only there: {only_a}), {names[1]} {len(b.image_ids)} (only there: {only_b})")
    return a, b.subset(a.image_ids)


def resample_weights(n: int, resamples: int, seed: int) -> np.ndarray:
    """``[B, N]`` float64: how often each of ``n`` images is drawn in each of ``B`` resamples
    (``n`` draws with replacement each; row sums are ``n``)."""
    rng = np.random.default_rng(seed)
    out = np.empty((resamples, n), np.float64)
    for start in range(0, resamples, CHUNK):
        b = min(CHUNK, resamples - start)
        draws = rng.integers(0, n, size=(b, n)) + (np.arange(b) * n)[:, None]
        out[start:start + b] = np.bincount(draws.ravel(), minlength=b * n).reshape(b, n)
    return out


def totals(stats: ImageStats, weights: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Every PQ / SQ / RQ total (percent) under image ``weights [B, N]`` (``None``: each image
    once, the report's own values, as ``[1]``): ``{"PQ_known": [B], ...}``."""
    n, s, _ = stats.sums.shape
    if weights is None:
        weights = np.ones((1, n))
    out = {k: np.empty(len(weights)) for k in stats.keys}
    flat = stats.sums.reshape(n, s * 4)
    for start in range(0, len(weights), CHUNK):
        w = weights[start:start + CHUNK]
        tp, fp, fn, iou = np.moveaxis((w @ flat).reshape(len(w), s, 4), 2, 0)  # [b, S] each
        denom = tp + 0.5 * fp + 0.5 * fn
        present = denom > 0
        safe = np.where(present, denom, 1.0)
        per = {"PQ": iou / safe, "SQ": np.where(tp > 0, iou / np.where(tp > 0, tp, 1.0), 0.0), "RQ": tp / safe}
        for g, mask in stats.groups.items():
            use = present & mask
            count = use.sum(1)
            for m in METRICS:
                total = np.where(use, per[m], 0.0).sum(1)
                out[f"{m}_{g}"][start:start + len(w)] = 100 * np.where(count > 0, total / np.maximum(count, 1), 0.0)
    return out


def _check(resamples: int, ci: float) -> None:
    if resamples < 1:
        raise BootstrapInputError(f"the bootstrap needs at least one resample, got {resamples}")
    if not 0 < ci < 1:
        raise BootstrapInputError(f"the interval's coverage must lie in (0, 1), e.g. 0.95; got {ci}")


def sign_changes(point: float, resampled: np.ndarray) -> float:
    """The fraction of resampled differences whose sign is not the observed difference's (for
    an observed 0: the fraction that is not 0)."""
    if point == 0:
        return float(np.mean(resampled != 0))
    return float(np.mean(np.sign(resampled) != np.sign(point)))


class Bootstrap:
    """A percentile bootstrap over images: ``resamples`` draws per split, the coverage ``ci``.

    Split ``k`` (an integer naming a set of images: ``0`` for one split, ``0`` / ``1`` for the
    closed and open validation images) is drawn from the seed ``seed + k``, once: the first
    report of a split fixes its image order and every later one is aligned to it (the same
    images, or :class:`BootstrapInputError`), so reports of one split share their resamples.

    Args:
        resamples: ``B``, at least 1.
        seed: the seed of split 0.
        ci: the central coverage of every interval, in (0, 1).
    """

    def __init__(self, resamples: int = 1000, seed: int = 0, ci: float = 0.95) -> None:
        _check(resamples, ci)
        self.resamples, self.seed, self.ci = int(resamples), int(seed), float(ci)
        self._splits: dict[int, tuple[tuple, np.ndarray]] = {}

    def _align(self, stats: ImageStats, split: int, names: tuple[str, str]) -> tuple[ImageStats, np.ndarray]:
        if split not in self._splits:
            self._splits[split] = (stats.image_ids, resample_weights(len(stats.image_ids), self.resamples,
                                                                     self.seed + split))
        ids, weights = self._splits[split]
        if stats.image_ids != ids:
            _, stats = align(ImageStats(ids, stats.sums[:0], stats.groups), stats, names)
        return stats, weights

    def weights(self, image_ids: Sequence, split: int = 0) -> np.ndarray:
        """``[B, N]`` the resample weights of ``split`` in the order of ``image_ids`` (drawn now for
        a split not seen yet; else the same images as its first report, or
        :class:`BootstrapInputError`): other statistics of the same images (the anomaly metrics)
        resample with the PQ totals' draws."""
        ids = tuple(image_ids)
        if split not in self._splits:
            self._splits[split] = (ids, resample_weights(len(ids), self.resamples, self.seed + split))
        first, w = self._splits[split]
        if ids == first:
            return w
        where = {img: i for i, img in enumerate(first)}
        if len(ids) != len(first) or set(ids) != set(where):
            raise BootstrapInputError(f"split {split}: these {len(ids)} images are not the {len(first)} images the "
                                      "split was drawn for")
        return w[:, [where[i] for i in ids]]

    def draw(self, source: ImageStats | OpenSetAccumulator | dict, split: int = 0,
             names: tuple[str, str] = ("the split's first report", "this report")) -> dict[str, np.ndarray]:
        """Every total of ``source`` (an accumulator, a report or its statistics) in each
        resample of ``split``: ``{"PQ_known": [B], ...}`` (percent)."""
        stats, weights = self._align(ImageStats.of(source), split, names)
        return totals(stats, weights)

    @staticmethod
    def point(source: ImageStats | OpenSetAccumulator | dict) -> dict[str, np.ndarray]:
        """Every total of ``source`` itself (each image once), as ``[1]`` arrays."""
        return totals(ImageStats.of(source))

    def interval(self, values: np.ndarray) -> tuple[float, float]:
        """The central ``ci`` percentile interval of resampled ``values``."""
        return percentile_interval(values, self.ci)

    def _header(self, method: str, images: int) -> dict:
        return {"method": method, "resamples": self.resamples, "seed": self.seed, "ci": self.ci, "images": images}

    def intervals(self, source: ImageStats | OpenSetAccumulator | dict, split: int = 0) -> dict:
        """The percentile interval of every total: ``{"method", "resamples", "seed", "ci",
        "images", "percent": {key: {"value", "low", "high"}}}`` (percent; ``value``: the report's)."""
        stats = ImageStats.of(source)
        point, boot = totals(stats), self.draw(stats, split)
        pct = {}
        for k in stats.keys:
            lo, hi = self.interval(boot[k])
            pct[k] = {"value": float(point[k][0]), "low": lo, "high": hi}
        return {**self._header("percentile bootstrap over images", len(stats.image_ids)), "percent": pct}

    def paired(self, current: ImageStats | OpenSetAccumulator | dict, other: ImageStats | OpenSetAccumulator | dict,
               split: int = 0, names: tuple[str, str] = ("the report", "the compared report")) -> dict:
        """The paired interval of ``current − other`` for every total both have: each resample
        draws the same images for both. ``{"method", "resamples", "seed", "ci", "images",
        "percent": {key: {"difference", "low", "high", "sign_changes"}}}``."""
        a, b = ImageStats.of(current, names[0]), ImageStats.of(other, names[1])
        a, b = align(a, b, names)
        keys = [k for k in a.keys if k in set(b.keys)]
        ba, bb = self.draw(a, split, names), self.draw(b, split, names)
        pa, pb = totals(a), totals(b)
        pct = {}
        for k in keys:
            d = float(pa[k][0] - pb[k][0])
            diff = ba[k] - bb[k]
            lo, hi = self.interval(diff)
            pct[k] = {"difference": d, "low": lo, "high": hi, "sign_changes": sign_changes(d, diff)}
        return {**self._header("paired percentile bootstrap over images", len(a.image_ids)), "percent": pct}


def intervals(stats: ImageStats | OpenSetAccumulator | dict, resamples: int = 1000, seed: int = 0,
              ci: float = 0.95) -> dict:
    """:meth:`Bootstrap.intervals` of one report."""
    return Bootstrap(resamples, seed, ci).intervals(stats)


def paired(current: ImageStats, other: ImageStats, resamples: int = 1000, seed: int = 0, ci: float = 0.95,
           names: tuple[str, str] = ("the report", "the compared report")) -> dict:
    """:meth:`Bootstrap.paired` of two reports of the same images."""
    return Bootstrap(resamples, seed, ci).paired(current, other, names=names)


def interval_report(acc: OpenSetAccumulator, bootstrap: Bootstrap | None = None, anomaly: bool = True) -> dict:
    """``acc``'s report (:meth:`~.open_set.OpenSetAccumulator.report`) and, with a ``bootstrap``,
    the intervals of its totals (``intervals``) and of its anomaly metrics (``anomaly.intervals``:
    drawn from the same resamples of the split, so paired with the PQ intervals)."""
    report = acc.report(anomaly=False)
    if bootstrap is not None:
        report["intervals"] = bootstrap.intervals(acc)
    if anomaly:
        report.update(anomaly_block(acc, bootstrap))
    return report


def anomaly_block(acc: OpenSetAccumulator, bootstrap: Bootstrap | None = None) -> dict:
    """:meth:`~.open_set.OpenSetAccumulator.anomaly_block` with, given a ``bootstrap``, the
    metrics' intervals from its resamples of the split."""
    block = acc.anomaly_block()
    if block and bootstrap is not None:
        a = acc.anomaly
        block["anomaly"]["intervals"] = a.intervals(bootstrap.weights(tuple(a.image_ids)), bootstrap.ci)
    return block
