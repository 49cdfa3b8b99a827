"""The dense anomaly maps side by side on the same network and images
(``MODEL.HYP2FORMER.MINING.ANOMALY_MAP``, :mod:`hyp2former.modeling.postprocess.anomaly`).

For a model and a split, one :func:`~.protocol.evaluate` pass per map (the network runs once per
image for all of them: its outputs are memoised), each map's SegmentMeIfYouCan metrics with
their 95 % percentile intervals, and each map minus the reference map (RbA's, the field's usual
baseline) with the paired interval of the same resamples of the same images. On a tuning split,
:func:`choose` picks the map by a stated rule; ``tools/compare_anomaly_maps.py --choose`` records
every map it tried and the choice, which :data:`.defaults.ANOMALY_MAP` must equal (a test
checks).
"""

from __future__ import annotations

import time

import numpy as np

from .defaults import ANOMALY_MAP_RULE, ANOMALY_MAP_RULE_KEY

__all__ = ["REFERENCE", "choose", "compare", "maps_for", "markdown"]

REFERENCE = "rba"  # the map the others are paired against


def maps_for(model: str, mode: str) -> list[str]:
    """The dense maps ``model`` with mining ``mode`` can give, the reference first (``hierarchy``
    needs the hierarchy mining; ``dense`` an open-world mining mode)."""
    from ..modeling.postprocess.anomaly import DENSE_MAPS

    maps = [REFERENCE] + [m for m in DENSE_MAPS if m != REFERENCE]
    if mode != "hierarchy":
        maps.remove("hierarchy")
    if mode == "closed":
        maps.remove("dense")
    return maps


def compare(model: str, mode: str, dataset: str, maps: list[str] | None = None, resamples: int = 1000,
            seed: int = 0) -> dict:
    """Every map's metrics (:data:`COLUMNS`, percent, with ``low`` / ``high``) on ``dataset``,
    and against the first map the paired ``difference``.

    Returns ``{"model", "mode", "dataset", "images", "reference", "maps": {map: row},
    "s_per_image": {map: post-processing seconds per image}}``.
    """
    from . import protocol
    from .zoo_report import anomaly_paired_to_first

    maps = list(maps or maps_for(model, mode))
    passes = []
    for i, kind in enumerate(maps):
        start = time.perf_counter()
        passes.append(protocol.evaluate(model, mode, dataset, mining_opts={"ANOMALY_MAP": kind}, loader_workers=0))
        print(f"[anomaly maps] {model} {mode} {dataset}: {i + 1}/{len(maps)} {kind} in "
              f"{time.perf_counter() - start:.1f} s", flush=True)
    rows = anomaly_paired_to_first(passes, resamples, seed, tuple(k for k, _ in COLUMNS))
    return {"model": model, "mode": mode, "dataset": dataset, "images": passes[0]["images"], "reference": maps[0],
            "resamples": resamples, "seed": seed, "maps": dict(zip(maps, rows)),
            "anomaly_pixels_at_zero": {k: floor_share(p["anomaly_frames"]) for k, p in zip(maps, passes)},
            "s_per_image": {k: p["s_per_image"] for k, p in zip(maps, passes)}}


def floor_share(frames: dict) -> float:
    """Percent of the anomaly pixels whose map value is 0 at the metrics' float16 precision: above
    5 %, no threshold reaches 95 % TPR without taking every pixel at 0 (FPR95 is then the share of
    in-distribution pixels above 0 plus all at 0: 100 where the map is 0 on most of them)."""
    pos = np.asarray(frames["pos"], np.float64)
    total = pos.sum()
    return float("nan") if total == 0 else round(100.0 * pos[:, 0].sum() / total, 2)


def choose(result: dict) -> str:
    """The map of a :func:`compare` result on a tuning split by :data:`.defaults.ANOMALY_MAP_RULE`
    (the highest ``ANOMALY_MAP_RULE_KEY``; ties: the earlier map)."""
    best, best_v = "", float("-inf")
    for kind, row in result["maps"].items():
        v = row[ANOMALY_MAP_RULE_KEY]["value"]
        if v == v and v > best_v:
            best, best_v = kind, v
    if not best:
        raise ValueError(f"no map has a finite {ANOMALY_MAP_RULE_KEY} ({ANOMALY_MAP_RULE})")
    return best


COLUMNS = (("pixel/AUPRC", "AUPRC"), ("pixel/FPR95", "FPR95"), ("pixel/AUROC", "AUROC"), ("map/sIoU", "sIoU"),
           ("map/PPV", "PPV"), ("map/mean_F1", "mean F1"))


def markdown(results: list[dict]) -> str:
    """One table per result: each map's pixel metrics and its thresholded components, value
    [95 % interval], and the paired difference to the reference map below it."""

    def cell(v: dict | None) -> str:
        if v is None:
            return "—"
        return f"{v['value']:.1f} [{v['low']:.1f}, {v['high']:.1f}]"

    def diff(v: dict | None) -> str:
        d = (v or {}).get("difference")
        if d is None:
            return ""
        return f"{d['difference']:+.1f} [{d['low']:+.1f}, {d['high']:+.1f}]"

    lines: list[str] = []
    for r in results:
        lines += [f"**{r['model']}**, {r['mode']} mining, `{r['dataset']}` ({r['images']} images; the map's "
                  f"components at its best pixel-F1 threshold; below each map: minus `{r['reference']}`, paired "
                  f"95 % interval of {r['resamples']} resamples)", "",
                  "| `ANOMALY_MAP` | " + " | ".join(c for _, c in COLUMNS) + " | anomaly pixels at 0 (%) |",
                  "|---" * (len(COLUMNS) + 2) + "|"]
        for kind, row in r["maps"].items():
            zero = r.get("anomaly_pixels_at_zero", {}).get(kind, float("nan"))
            lines.append(f"| `{kind}` | " + " | ".join(cell((row or {}).get(k)) for k, _ in COLUMNS) +
                         f" | {zero:.1f} |")
            if kind != r["reference"] and row is not None:
                lines.append(f"| − `{r['reference']}` | " + " | ".join(diff(row.get(k)) for k, _ in COLUMNS) + " | |")
        lines.append("")
    return "\n".join(lines)
