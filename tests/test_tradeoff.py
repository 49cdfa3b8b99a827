"""The trade-off frontiers: Pareto points, interpolation at matched known PQ, and the sweep chosen on
the tuning split only, its report points with intervals and paired differences."""

import json
import math

import numpy as np
import pytest

from hyp2former.experiments import protocol, tradeoff, tuning


def test_pareto_keeps_the_non_dominated_points_in_known_order():
    pts = [{"PQ_known": k, "PQ_unk": u, "id": i} for i, (k, u) in
           enumerate([(50, 10), (55, 8), (52, 12), (55, 8), (40, 11), (60, 2), (58, 2)])]
    front = tradeoff.pareto(pts)
    assert [(p["PQ_known"], p["PQ_unk"]) for p in front] == [(52, 12), (55, 8), (60, 2)]
    assert [p["id"] for p in front] == [2, 1, 5]  # of equal points, the first setting stands


def test_interpolate_is_linear_between_neighbours_and_flat_beyond():
    known = np.array([[50.0, 50.0], [60.0, 40.0]])  # two resamples: the second's points reversed in known
    unknown = np.array([[10.0, 10.0], [20.0, 30.0]])
    assert tradeoff.interpolate(55.0, known, unknown).tolist() == [15.0, 10.0]
    assert tradeoff.interpolate(70.0, known, unknown).tolist() == [20.0, 10.0]


def _block(known: float, unknown: float, n: int, wobble: float) -> dict:
    """A per-image block whose known PQ is about ``known`` and unknown PQ about ``unknown``."""
    rows = []
    for i in range(n):
        e = wobble * math.sin(7.0 * i)
        rows.append([i, 0, 1, 0, 0, min(max(known / 100 + e, 0.0), 1.0)])
        rows.append([i, 1, 1, 0, 0, min(max(unknown / 100 + e, 0.0), 1.0)])
    image = {"source": "image"}
    return {"image_ids": list(range(n)), "category_ids": [1, 100], "stats": rows, "kind_stats": {},
            "groups": {"known": {**image, "category_ids": [1]}, "unk": {**image, "category_ids": [100]}}}


def test_sweep_chooses_on_the_tuning_split_and_reports_intervals_and_pairs(monkeypatch, tmp_path):
    seen = []

    def fake(model, mode, dataset, cache_dir=None, top_k=None, object_threshold=None, mining_opts=None, **kw):
        seen.append((model, mode, dataset, object_threshold, top_k, tuple(sorted((mining_opts or {}).items()))))
        t = object_threshold
        known = 40 + 40 * t  # a higher threshold: better known PQ, fewer unknowns
        unknown = 30 - 25 * t + (0 if top_k is None else top_k) + (2.0 if mining_opts else 0.0)
        if model == "hyp":
            unknown += 1.0
        wobble = 0.0 if dataset == tradeoff.TUNE else 0.05
        n = 40 if dataset == tradeoff.CLOSED else 60
        return {"metrics": {"PQ": known, "PQ_unk": unknown}, "per_image": _block(known, unknown, n, wobble)}

    class Cfg:  # the shipped settings the fake models' configs give
        class MODEL:
            class MASK_FORMER:
                class TEST:
                    OBJECT_MASK_THRESHOLD = 0.7

            class HYP2FORMER:
                class MINING:
                    TOP_K = 2
                    TOP_K_SCOPE = "segments"

    monkeypatch.setattr(protocol, "evaluate", fake)
    monkeypatch.setattr(protocol, "model_config", lambda name: Cfg)
    monkeypatch.setattr(tuning, "check_split", lambda name: None)
    rows = (tradeoff.ROWS[0], {**tradeoff.ROWS[0], "row": "same as the first"}, tradeoff.ROWS[2], tradeoff.ROWS[3])
    res = tradeoff.run(tmp_path, {"baseline": "base", "hyp2former": "hyp"}, rows=rows, resamples=300, seed=1,
                       log=lambda *a: None)
    tune = [s for s in seen if s[2] == tradeoff.TUNE]
    report = [s for s in seen if s[2] != tradeoff.TUNE]
    assert {s[2] for s in seen} == {tradeoff.TUNE, tradeoff.CLOSED, tradeoff.OPEN}
    # every report pass is a Pareto setting of its row on the tuning split, or its shipped one
    first = res["rows"][0]
    assert len(first["trials"]) == len(tradeoff.THRESHOLDS) and len(tune) == sum(len(r["trials"]) for r in res["rows"])
    for row in res["rows"]:
        front = tradeoff.pareto(row["trials"])
        for p in row["points"]:
            s = p["setting"]
            assert p["shipped"] or any(f["object_threshold"] == s["object_threshold"] and f["top_k"] == s["top_k"]
                                       for f in front)
            lo, hi = p["PQ_known_interval"]
            assert lo < p["PQ_known"] < hi  # images differ on the report splits: a real spread
    assert sum(p["shipped"] for p in first["points"]) == 1
    assert all(s[3] in tradeoff.THRESHOLDS for s in report)
    # the hierarchy row's K: each threshold's best K dominates, so its frontier uses K = 6 only
    hier = res["rows"][2]
    assert {p["setting"]["top_k"] for p in hier["points"] if not p["shipped"]} == {max(tuning.TOP_K_GRID)}
    # a row against its twin: exactly 0 at every level; the better row: a real, positive difference
    twin = next(p for p in res["pairs"] if p["rows"] == [rows[0]["row"], rows[1]["row"]])
    assert all((lv["difference"], lv["low"], lv["high"]) == (0.0, 0.0, 0.0) for lv in twin["levels"])
    better = next(p for p in res["pairs"] if p["rows"] == [rows[0]["row"], rows[2]["row"]])
    assert better["levels"] and all(lv["difference"] < 0 and lv["real"] for lv in better["levels"])
    assert (tmp_path / "frontier.png").stat().st_size > 10_000
    md = (tmp_path / "tradeoff.md").read_text()
    assert "★" in md and "**" in md and "same as the first" in md
    assert json.loads((tmp_path / "tradeoff.json").read_text())["bootstrap"]["resamples"] == 300
    # the records alone give the intervals again, with other resamples, evaluating nothing
    seen.clear()
    again = tradeoff.rerender(tmp_path, resamples=120, seed=5)
    assert not seen and again["bootstrap"]["resamples"] == 120
    twin = next(p for p in again["pairs"] if p["rows"] == [rows[0]["row"], rows[1]["row"]])
    assert all((lv["low"], lv["high"]) == (0.0, 0.0) for lv in twin["levels"])
    assert json.loads((tmp_path / "tradeoff.json").read_text())["bootstrap"]["seed"] == 5


def test_the_rows_are_table5_and_the_extensions():
    labels = [r["row"] for r in tradeoff.ROWS]
    assert labels[:3] == ["no hierarchy, all remaining", "hierarchy, all remaining", "hierarchy, hierarchy mining"]
    assert sum(r.startswith("extension") for r in labels) == 3
    with pytest.raises(ValueError, match="knob"):
        tradeoff.sweep_grid({"knob": "nope"}, "m")
