"""What the results page shows, as JSON-able data: one row per image (its known and unknown PQ
in each run, their paired difference, the false and claimed unknowns, the held-out classes)
and the run-level table with intervals (:mod:`.page` draws and writes it).

Per image, a run's ``PQ_unk`` is the unknown category's PQ on that image (``IoU sum / (TP +
FP / 2 + FN / 2)``, percent) and its ``PQ_known`` the mean PQ of the known categories present
in the GT or the run's prediction; ``None`` where the image has none of them (no GT unknown and
no predicted unknown: nothing to find and nothing claimed falsely). A difference (the second
prediction set − the first) counts such a ``None`` as 100 when the other run has a value, so a false unknown on
an image without unknowns is a drop, and is ``None`` when both are.
"""

from __future__ import annotations

from collections.abc import Sequence

from ..bootstrap import Bootstrap, ImageStats, interval_report
from ..open_set import FALSE_UNKNOWN_PLACES, OpenSetAccumulator
from ..table import ALL_TOTALS

__all__ = ["TABLE_KEYS", "image_pq", "page_rows", "run_table"]

# The run-level table's rows (metric, total's suffix), labelled from the one list of totals
_SHORT = {t.suffix: t.short for t in ALL_TOTALS}
TABLE_KEYS = {f"{m}_{suffix}": f"{m} {_SHORT[suffix]}" for m, suffix in (
    ("PQ", "all"), ("PQ", "known"), ("PQ", "known_th"), ("PQ", "known_st"), ("PQ", "unk"), ("SQ", "unk"),
    ("RQ", "unk"), ("PQ", "unk_within"), ("PQ", "unk_outside"))}


def _pq(v: Sequence[float]) -> float | None:
    tp, fp, fn, iou = v
    den = tp + fp / 2 + fn / 2
    return None if den == 0 else 100.0 * iou / den


def image_pq(per_category: dict[int, list], known: frozenset[int], unknown: int | None) -> tuple[float | None,
                                                                                             float | None]:
    """``(PQ_known, PQ_unk)`` of one image (percent; ``None`` where undefined, see the module
    docstring) from its ``{category: [TP, FP, FN, IoU sum]}``."""
    known_pq = [q for c, v in per_category.items() if c in known for q in [_pq(v)] if q is not None]
    unk = _pq(per_category[unknown]) if unknown is not None and unknown in per_category else None
    return (sum(known_pq) / len(known_pq) if known_pq else None), unk


def _difference(a: float | None, b: float | None) -> float | None:
    if a is None and b is None:
        return None
    return (100.0 if b is None else b) - (100.0 if a is None else a)


def page_rows(accs: Sequence[OpenSetAccumulator], file_names: dict) -> list[dict]:
    """One row per image, in the first run's order.

    Args:
        accs: one accumulator per run, of the same images (:func:`~.files.score_files`).
        file_names: image id -> its GT PNG's file name.

    Returns:
        ``[{"id", "name", "classes": [held-out class names], "runs": [{"PQ_known", "PQ_unk",
        "TP_unk", "FP_unk", "FN_unk", "false_unknowns": {place: n}, "claimed": n, "found":
        [held-out names matched]}, ...], "d_unk", "d_known"}]`` (differences: the second prediction set − the first).
    """
    spec = accs[0].spec
    index = [{img: i for i, (img, _, _) in enumerate(a.per_image)} for a in accs]
    rows = []
    for img, _, _ in accs[0].per_image:
        runs = []
        classes: list[str] = []
        for k, (acc, where) in enumerate(zip(accs, index)):
            i = where[img]
            per_cat, notes = acc.per_image[i][1], acc.notes[i]
            known, unk = image_pq(per_cat, spec.known, spec.unknown)
            counts = per_cat.get(spec.unknown, [0, 0, 0, 0.0]) if spec.unknown is not None else [0, 0, 0, 0.0]
            places = dict.fromkeys(FALSE_UNKNOWN_PLACES, 0)
            for _, place in notes.get("false_unknowns", []):
                places[place] += 1
            held = notes.get("held_out", [])
            if k == 0:
                classes = sorted({spec.held_out.get(c, str(c)) for _, c, _ in held})
            runs.append({"PQ_known": known, "PQ_unk": unk, "TP_unk": int(counts[0]), "FP_unk": int(counts[1]),
                         "FN_unk": int(counts[2]), "false_unknowns": {p: n for p, n in places.items() if n},
                         "claimed": len(notes.get("claimed", [])),
                         "found": sorted(spec.held_out.get(c, str(c)) for _, c, m in held if m)})
        rows.append({"id": img, "name": str(file_names.get(img, img)), "classes": classes, "runs": runs,
                     "d_unk": _difference(runs[0]["PQ_unk"], runs[-1]["PQ_unk"]) if len(runs) > 1 else None,
                     "d_known": _difference(runs[0]["PQ_known"], runs[-1]["PQ_known"]) if len(runs) > 1 else None})
    return rows


def run_table(accs: Sequence[OpenSetAccumulator], names: Sequence[str], bootstrap: Bootstrap | None) -> dict:
    """The run-level table: ``{"keys": [[key, label], ...] of TABLE_KEYS present, "runs": [{"name", "values": {key: v},
    "intervals": {key: [low, high]}, "recall": {class: [matched, total]}, "false_unknowns",
    "claimed": [n, total]}], "paired": {key: {"difference", "low", "high", "sign_changes"}} or
    None, "bootstrap": {...} or None}`` (percent; paired: the second prediction set − the first, same resamples)."""
    reports = [interval_report(a, bootstrap, anomaly=False) for a in accs]
    keys = {k: v for k, v in TABLE_KEYS.items() if k in reports[0]["percent"]}
    if accs[0].spec.unknown is None or not sum(reports[0]["images_with_unknowns_of_kind"].values()):
        keys = {k: v for k, v in keys.items() if not k.endswith(("_within", "_outside"))}
    runs = []
    for name, rep in zip(names, reports):
        iv = (rep.get("intervals") or {}).get("percent", {})
        runs.append({"name": name, "values": {k: rep["percent"][k] for k in keys},
                     "intervals": {k: [iv[k]["low"], iv[k]["high"]] for k in keys if k in iv},
                     "recall": {c: [r["matched"], r["total"]] for c, r in rep["unknown_recall"].items()},
                     "false_unknowns": rep["false_unknowns"],
                     "claimed": [rep["claimed_unknowns"].get("claimed", 0), rep["claimed_unknowns"].get("total", 0)]})
    paired = None
    if bootstrap is not None and len(accs) > 1:
        p = bootstrap.paired(ImageStats.of(accs[-1]), ImageStats.of(accs[0]), names=(names[-1], names[0]))
        paired = {k: p["percent"][k] for k in keys if k in p["percent"]}
    header = None if bootstrap is None else {"resamples": bootstrap.resamples, "seed": bootstrap.seed,
                                             "ci": bootstrap.ci, "images": reports[0]["images"]}
    return {"keys": [[k, v] for k, v in keys.items()], "runs": runs, "paired": paired, "bootstrap": header}
