"""Mining diagnostics: the per-image candidate kinds on a hand-built case whose answers are
known, and ``tools/diagnose_mining.py`` on a zoo model."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from conftest import REPO
from hyp2former.experiments.mining_diagnostics import FEATURES, KINDS, classify_candidates
from hyp2former_eval.open_set import OpenSetSpec

U = 99  # the unknown category


def _box(r0, r1, c0, c1, shape=(8, 12)):
    m = np.zeros(shape, bool)
    m[r0:r1, c0:c1] = True
    return m


def _case():
    boxes = {1: (0, 4, 0, 4), 2: (0, 4, 4, 8), 3: (4, 8, 0, 4), 4: (4, 8, 4, 8), 5: (0, 4, 8, 12), 6: (4, 8, 8, 12)}
    gt_ids = np.zeros((8, 12), np.int64)
    for sid, b in boxes.items():
        gt_ids[_box(*b)] = sid
    segments = [{"id": 1, "category_id": 1}, {"id": 2, "category_id": 2},
                {"id": 3, "category_id": U, "original_category_id": 100},
                {"id": 4, "category_id": U, "original_category_id": 101},
                {"id": 5, "category_id": 10}, {"id": 6, "category_id": 11}]
    spec = OpenSetSpec(things=frozenset({1, 2}), stuff=frozenset({10, 11}), unknown=U,
                       held_out_kinds={100: "within", 101: "outside"}, clutter=frozenset({11}))
    # Kept: a known segment on thing 1, and a known segment on the outside unknown (claims it).
    kept = np.stack([_box(*boxes[1]), _box(*boxes[4])])
    kept_known = np.array([True, True])
    cands = np.stack([_box(*boxes[3]), _box(*boxes[4]), _box(*boxes[1]), _box(*boxes[2]), _box(*boxes[5]),
                      _box(*boxes[6]), np.zeros((8, 12), bool), _box(0, 2, 0, 4), _box(0, 4, 8, 10)])
    return gt_ids, segments, spec, kept, kept_known, cands


def test_candidate_kinds_on_a_hand_built_case():
    res = classify_candidates(*_case())
    assert res["kinds"] == ["unknown_within", "unknown_outside", "duplicate", "missed_known", "stuff", "clutter",
                            "nothing", "duplicate", "stuff"]
    assert res["true"] == [True, True] + [False] * 7
    assert res["gt_unknowns"] == 2 and res["claimed"] == 1
    assert res["best_unknown_iou"][:2] == [1.0, 1.0] and res["best_unknown_iou"][2] == 0.0
    assert set(res["kinds"]) <= set(KINDS)


def test_candidate_kinds_negative_controls():
    gt_ids, segments, spec, kept, kept_known, cands = _case()
    # Without the kept segment on thing 1, its candidate is a missed known object, not a duplicate;
    # with the kept segment on the outside unknown called unknown (not known), nothing is claimed.
    res = classify_candidates(gt_ids, segments, spec, kept[1:], kept_known[1:], cands)
    assert res["kinds"][2] == "missed_known" and res["claimed"] == 1
    res = classify_candidates(gt_ids, segments, spec, kept, np.array([True, False]), cands)
    assert res["claimed"] == 0 and res["kinds"][1] == "unknown_outside"


def test_diagnose_mining_tool_on_the_zoo_model(tmp_path):
    r = subprocess.run([sys.executable, "-W", "ignore", "tools/diagnose_mining.py", "--config-file",
                        "zoo://shapes_ow/hyp2former_mnv2", "--split", "shapes_ow_first32_val_open", "--limit", "4",
                        "--output", str(tmp_path)], cwd=REPO, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    rep = json.loads((tmp_path / "shapes_ow_first32_val_open.json").read_text())
    assert rep["images"] == 4 and sum(rep["kinds"].values()) == rep["candidates"] > 0
    assert set(rep["auroc"]) == set(FEATURES) and set(rep["pq_unknown_per_k"]) == {"s", "random", "perfect"}
    assert 0 <= rep["claimed_by_kept_known"] <= rep["gt_unknowns"]
    assert (tmp_path / "shapes_ow_first32_val_open.png").stat().st_size > 1000
    assert "claimed by kept known" in (tmp_path / "shapes_ow_first32_val_open.md").read_text()
    # A split without GT unknowns is refused with a clear message.
    r = subprocess.run([sys.executable, "-W", "ignore", "tools/diagnose_mining.py", "--config-file",
                        "zoo://shapes_ow/hyp2former_mnv2", "--split", "shapes_ow_first32_val_closed", "--limit", "1",
                        "--output", str(tmp_path)], cwd=REPO, capture_output=True, text=True, timeout=900)
    assert r.returncode != 0 and "unknown" in r.stderr
