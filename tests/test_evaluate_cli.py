"""The standalone open-set evaluator (report, files, CLI gates) against panopticapi."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys

import numpy as np
import pytest
from test_open_set_evaluator import CATS, _perturb, _random_image, _write

from conftest import REPO
from hyp2former_eval.cli import main as evaluate_main
from hyp2former_eval.files import PanopticFilesError
from hyp2former_eval.open_set import OpenSetAccumulator, OpenSetSpec, auroc
from hyp2former_eval.score import evaluate_files

UNKNOWN = 100


def _case(tmp_path, seed: int, n: int = 8, kinds: bool = False):
    rng = np.random.default_rng(seed)
    gts, preds = [], []
    for i in range(n):
        ids, segs = _random_image(rng)
        for s in segs:
            if s["category_id"] == UNKNOWN:
                s["original_category_id"] = int(rng.choice([31, 32]))
                if kinds:
                    s["unknown_kind"] = "within" if s["original_category_id"] == 31 else "outside"
        gts.append((ids, segs))
        preds.append((np.zeros_like(ids), []) if i == 2 else _perturb(rng, ids, segs))
    gj, gf = _write(tmp_path / "gt", gts, "gt")
    pj, pf = _write(tmp_path / "pred", preds, "pred")
    data = json.loads(open(gj).read())
    data["held_out_categories"] = [{"id": 31, "name": "h31", "kind": "within"},
                                   {"id": 32, "name": "h32", "kind": "outside"}]
    open(gj, "w").write(json.dumps(data))
    return gts, preds, (gj, gf, pj, pf)


@pytest.mark.parametrize("seed", range(5))
def test_report_totals_equal_pq_compute_both_conventions(tmp_path, seed):
    from panopticapi.evaluation import pq_compute

    _, _, (gj, gf, pj, pf) = _case(tmp_path, seed)
    ref = pq_compute(gj, pj, gf, pf)
    rep = evaluate_files(gj, gf, pj, pf, workers=2, chunk=3)
    frac = rep["fraction"]
    # panopticapi's All / Things / Stuff include `unknown` (a thing category) ...
    for name, ours in (("All", "all"), ("Things", "things"), ("Stuff", "stuff")):
        for m in ("pq", "sq", "rq"):
            assert frac[f"{m.upper()}_{ours}"] == pytest.approx(ref[name][m], abs=1e-12), (name, m)
    # ... our `known` totals leave it out: the mean over the known categories' per-class values.
    per = ref["per_class"]
    for ours, cats in (("known", [1, 2, 7, 9]), ("known_th", [1, 2]), ("known_st", [7, 9]), ("unk", [UNKNOWN])):
        got = {v["id"]: v["PQ"] / 100 for v in rep["per_class_percent"].values() if v["id"] in cats}
        for c, v in got.items():  # the categories that occur, each equal to panopticapi's
            assert v == pytest.approx(per[c]["pq"], abs=1e-12)
        assert frac[f"PQ_{ours}"] == pytest.approx(np.mean(list(got.values())) if got else 0.0, abs=1e-12)
    assert rep["percent"]["PQ_all"] == pytest.approx(100 * frac["PQ_all"])


@pytest.mark.parametrize("seed", range(3))
def test_unknown_kinds_are_scored_with_the_other_kind_as_crowd(tmp_path, seed):
    from panopticapi.evaluation import pq_compute

    gts, preds, (gj, gf, pj, pf) = _case(tmp_path, seed, kinds=True)
    rep = evaluate_files(gj, gf, pj, pf, workers=0)
    for kind in ("within", "outside"):
        crowd = [(ids, [{**s, "iscrowd": 1} if s["category_id"] == UNKNOWN and s["unknown_kind"] != kind else s
                        for s in segs]) for ids, segs in gts]
        kj, kf = _write(tmp_path / f"gt_{kind}", crowd, f"gt_{kind}")
        ref = pq_compute(kj, pj, kf, pf)["per_class"].get(UNKNOWN, {"pq": 0.0})
        assert rep["fraction"][f"PQ_unk_{kind}"] == pytest.approx(ref["pq"], abs=1e-12), kind


def test_recall_and_false_unknowns_on_a_hand_made_image():
    spec = OpenSetSpec(frozenset({1}), frozenset({7, 8}), UNKNOWN, {1: "a", 7: "s", 8: "clutter", UNKNOWN: "unknown"},
                       {31: "h31"}, {31: "within"}, frozenset({8}))
    gt = np.zeros((10, 10), np.int64)
    gt[:, :5], gt[:, 5:] = 1, 2  # stuff s | clutter
    gt[0:3, 0:3] = 3  # an unknown (held-out 31)
    gt[6:9, 6:9] = 4  # a known thing
    gt_segs = [{"id": 1, "category_id": 7}, {"id": 2, "category_id": 8},
               {"id": 3, "category_id": UNKNOWN, "original_category_id": 31, "unknown_kind": "within"},
               {"id": 4, "category_id": 1}]
    pred = np.zeros_like(gt)
    pred[0:3, 0:3] = 1  # the unknown, found
    pred[4:6, 0:4] = 2  # unknown on stuff
    pred[0:2, 6:9] = 3  # unknown on clutter
    pred[6:9, 6:9] = 4  # unknown on the known thing
    pred_segs = [{"id": i, "category_id": UNKNOWN} for i in (1, 2, 3, 4)]
    acc = OpenSetAccumulator(spec)
    acc.add(gt, gt_segs, pred, pred_segs)
    rep = acc.report()
    assert rep["unknown_recall"]["h31"]["matched"] == 1 and rep["unknown_recall"]["h31"]["recall_percent"] == 100
    assert rep["false_unknowns"] == {"stuff": 1, "clutter": 1, "known_thing": 1, "unknown_elsewhere": 0, "void": 0}
    c = rep["per_class_percent"]["unknown"]
    assert (c["TP"], c["FP"], c["FN"]) == (1, 3, 0)


def test_claimed_unknowns_count_gt_unknowns_taken_by_known_segments():
    spec = OpenSetSpec(frozenset({1, 2}), frozenset({7}), UNKNOWN, {1: "a", 2: "b", 7: "s", UNKNOWN: "unknown"},
                       {}, {}, frozenset())
    gt = np.full((10, 10), 1, np.int64)  # stuff
    gt[0:4, 0:4] = 2  # unknown A (16 px)
    gt[5:9, 5:9] = 3  # unknown B (16 px)
    gt[0:2, 6:10] = 4  # unknown C (8 px), crowd: never counted
    gt_segs = [{"id": 1, "category_id": 7}, {"id": 2, "category_id": UNKNOWN}, {"id": 3, "category_id": UNKNOWN},
               {"id": 4, "category_id": UNKNOWN, "iscrowd": 1}]
    pred = np.zeros_like(gt)
    pred[0:4, 0:3] = 1  # known class 1 on 12 of A's 16 px: IoU 0.75, claimed
    pred[5:9, 5:7] = 2  # known class 2 on 8 of B's 16 px: IoU 0.5, not above 0.5
    pred[5:9, 7:9] = 3  # unknown on B's other half
    pred[0:2, 6:10] = 4  # known on the crowd unknown
    pred_segs = [{"id": 1, "category_id": 1}, {"id": 2, "category_id": 2}, {"id": 3, "category_id": UNKNOWN},
                 {"id": 4, "category_id": 2}]
    acc = OpenSetAccumulator(spec)
    acc.add(gt, gt_segs, pred, pred_segs)
    assert acc.report()["claimed_unknowns"] == {"claimed": 1, "total": 2}
    pred[0:4, 0:4] = 1  # A fully covered; B: its unknown half grows over the known half
    pred[5:9, 5:9] = 3
    pred_segs = [s for s in pred_segs if s["id"] != 2]
    other = OpenSetAccumulator(spec)
    other.add(gt, gt_segs, pred, pred_segs)
    assert other.report()["claimed_unknowns"] == {"claimed": 1, "total": 2}
    acc += other
    assert acc.report()["claimed_unknowns"] == {"claimed": 2, "total": 4}
    pred_segs = [{**s, "category_id": UNKNOWN} for s in pred_segs]  # nothing known: nothing claimed
    none = OpenSetAccumulator(spec)
    none.add(gt, gt_segs, pred, pred_segs)
    assert none.report()["claimed_unknowns"] == {"claimed": 0, "total": 2}


@pytest.mark.parametrize("seed", range(20))
def test_auroc_equals_pairwise_count(seed):
    rng = np.random.default_rng(seed)
    s = rng.integers(0, 5, 30).astype(float)  # ties
    y = rng.random(30) < 0.4
    pairs = [(a, b) for a, b in itertools.product(s[y], s[~y])]
    ref = sum(1.0 if a > b else 0.5 if a == b else 0.0 for a, b in pairs) / len(pairs)
    assert auroc(s, y) == pytest.approx(ref)
    assert np.isnan(auroc(s, np.zeros(30, bool)))


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hyp2former_eval", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=300)


def test_cli_writes_a_report_and_enforces_gates(tmp_path):
    _, _, (gj, gf, pj, pf) = _case(tmp_path, 0)
    base = ["--gt-json", gj, "--gt-folder", gf, "--pred-json", pj, "--pred-folder", pf, "--workers", "1"]
    out = tmp_path / "report.json"
    assert evaluate_main([*base, "--output", str(out)]) == 0
    rep = json.loads(out.read_text())
    pq_all = rep["percent"]["PQ_all"]
    assert rep["fraction"]["PQ_all"] == pytest.approx(pq_all / 100)
    r = _cli(*base, "--min", f"PQ_all={pq_all - 1}", "--min", f"PQ_known={rep['percent']['PQ_known'] + 5}")
    assert r.returncode == 1
    assert "gate failed: PQ_known" in r.stderr
    assert "gate failed: PQ_all" not in r.stderr
    assert "panopticapi All" in r.stdout
    # --compare against a stored report with a higher PQ fails beyond the tolerance only.
    stored = {"percent": {**rep["percent"], "PQ_all": pq_all + 2.0}}
    (tmp_path / "stored.json").write_text(json.dumps(stored))
    assert evaluate_main([*base, "--compare", str(tmp_path / "stored.json"), "--tolerance", "2.5"]) == 0
    assert evaluate_main([*base, "--compare", str(tmp_path / "stored.json"), "--tolerance", "1.0"]) == 1
    # A closed-world report adds ΔPQ on the known classes.
    closed = {"percent": {"PQ_known": rep["percent"]["PQ_known"] + 3.0}}
    (tmp_path / "closed.json").write_text(json.dumps(closed))
    assert evaluate_main([*base, "--closed-report", str(tmp_path / "closed.json"), "--output", str(out)]) == 0
    assert json.loads(out.read_text())["percent"]["delta_PQ_known"] == pytest.approx(3.0)


def test_cli_rejects_bad_inputs_with_status_2(tmp_path):
    _, _, (gj, gf, pj, pf) = _case(tmp_path, 1)
    base = ["--gt-json", gj, "--gt-folder", gf, "--pred-folder", pf, "--workers", "1"]
    r = _cli(*base, "--pred-json", str(tmp_path / "missing.json"))
    assert r.returncode == 2 and "missing.json" in r.stderr
    data = json.loads(open(pj).read())
    data["annotations"] = data["annotations"][:3]
    (tmp_path / "few.json").write_text(json.dumps(data))
    r = _cli(*base, "--pred-json", str(tmp_path / "few.json"))
    assert r.returncode == 2 and "no prediction for GT image" in r.stderr
    assert _cli(*base, "--pred-json", str(tmp_path / "few.json"), "--subset").returncode == 0
    with pytest.raises(SystemExit):
        evaluate_main([*base, "--pred-json", pj, "--min", "PQ_unk"])
    data = json.loads(open(pj).read())
    data["annotations"][0]["segments_info"].append({"id": 999, "category_id": 5})
    (tmp_path / "badcat.json").write_text(json.dumps(data))
    with pytest.raises(PanopticFilesError, match="categories"):
        evaluate_files(gj, gf, str(tmp_path / "badcat.json"), pf, workers=0)


def test_spec_names_unknown_by_id_or_name():
    cats = [dict(c) for c in CATS]
    assert OpenSetSpec.from_categories(cats, "unknown").unknown == UNKNOWN
    assert OpenSetSpec.from_categories(cats, UNKNOWN).things == frozenset({1, 2})
    assert OpenSetSpec.from_categories(cats, None).unknown is None
    with pytest.raises(ValueError, match="not in the categories"):
        OpenSetSpec.from_categories(cats, 555)


def _bad_inputs(tmp_path, gj: str, pj: str) -> dict[str, tuple[list[str], str]]:
    """Each malformed input -> (the CLI arguments that replace the defaults, a word the one-line
    error must contain)."""
    pred = json.loads(open(pj).read())
    gt = json.loads(open(gj).read())

    def write(name: str, data) -> str:
        path = tmp_path / name
        path.write_text(json.dumps(data))
        return str(path)

    no_segments = json.loads(json.dumps(pred))
    del no_segments["annotations"][1]["segments_info"]
    no_cat = json.loads(json.dumps(pred))
    del no_cat["annotations"][0]["segments_info"][0]["category_id"]
    wrong_area = json.loads(json.dumps(gt))
    seg = wrong_area["annotations"][0]["segments_info"][0]
    seg["area"] = int(seg["area"]) + 7
    gt_cat = json.loads(json.dumps(gt))  # a GT segment of a category the GT does not list
    gt_cat["annotations"][0]["segments_info"][0]["category_id"] = 777
    gt_dup = json.loads(json.dumps(gt))  # one GT segment id twice
    segs = gt_dup["annotations"][0]["segments_info"]
    segs.append(dict(segs[0]))
    gt_size = json.loads(json.dumps(gt))  # the images entry disagrees with the PNG
    gt_size.setdefault("images", [{"id": a["image_id"], "file_name": a["file_name"]} for a in gt["annotations"]])
    for img in gt_size["images"]:
        img["height"], img["width"] = 5, 6
    return {
        "segment of the GT with a category the GT lacks": (["--gt-json", write("gtcat.json", gt_cat)], "777"),
        "segment id twice in the GT": (["--gt-json", write("gtdup.json", gt_dup)], "more than once"),
        "GT images entry of another size than its PNG": (["--gt-json", write("gtsize.json", gt_size)], "6x5"),
        "unknown id not among the categories": (["--unknown", "999"], "999"),
        "unknown name not among the categories": (["--unknown", "foo"], "foo"),
        "prediction JSON is a list": (["--pred-json", write("list.json", pred["annotations"])], "list"),
        "misspelt --min key": (["--min", "PQ_unkk=1"], "PQ_unkk"),
        "annotation without segments_info": (["--pred-json", write("noseg.json", no_segments)], "segments_info"),
        "segment without category_id": (["--pred-json", write("nocat.json", no_cat)], "category_id"),
        "GT area disagrees with its PNG": (["--gt-json", write("area.json", wrong_area)], "area"),
        "--compare file is a list": (["--compare", write("cmp.json", [1, 2])], "--compare"),
        "--closed-report without PQ_known": (["--closed-report", write("closed.json", {"percent": {"PQ": 1.0}})],
                                             "PQ_known"),
        "prediction JSON is not JSON": (["--pred-json", str(tmp_path / "broken.json")], "not valid JSON"),
    }


def test_every_bad_input_exits_2_with_one_line_naming_it(tmp_path, capsys):
    """In this process (an exception would fail the test: no traceback reaches a user), and the
    first case once more through the command line."""
    _, _, (gj, gf, pj, pf) = _case(tmp_path, 2)
    (tmp_path / "broken.json").write_text("{not json")
    defaults = {"--gt-json": gj, "--gt-folder": gf, "--pred-json": pj, "--pred-folder": pf, "--workers": "1"}
    assert evaluate_main([x for kv in defaults.items() for x in kv]) == 0  # the intact inputs pass
    capsys.readouterr()
    cases = _bad_inputs(tmp_path, gj, pj)
    for case, (extra, word) in cases.items():
        args = dict(defaults)
        gates = []
        for flag, value in zip(extra[::2], extra[1::2]):
            if flag == "--min":
                gates += [flag, value]
            else:
                args[flag] = value
        code = evaluate_main([x for kv in args.items() for x in kv] + gates)
        lines = capsys.readouterr().err.strip().splitlines()
        assert code == 2, (case, code, lines)
        assert len(lines) == 1, (case, lines)
        assert word in lines[0], (case, lines[0])
        if case.startswith(("annotation", "segment", "GT area")):
            assert "image" in lines[0], (case, lines[0])  # names the image
    extra, word = cases["unknown id not among the categories"]
    r = _cli(*[x for kv in defaults.items() for x in kv], *extra)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and word in r.stderr, r.stderr


def test_gt_area_check_accepts_the_real_coco_annotations():
    from conftest import TEST_DATA
    from hyp2former_eval.files import read_id_png
    from hyp2former_eval.ground_truth import check_ground_truth

    coco = TEST_DATA / "coco_panoptic_sample"
    gt = json.loads((coco / "annotations" / "panoptic_val2017.json").read_text())
    assert gt["annotations"]
    for ann in gt["annotations"]:
        ids = read_id_png(coco / "panoptic_val2017" / ann["file_name"])
        check_ground_truth(ids.shape, ann["segments_info"], png=ann["file_name"], pixels=ids)  # raises on a mismatch
        seg = dict(ann["segments_info"][0], area=ann["segments_info"][0]["area"] + 1)
        with pytest.raises(PanopticFilesError, match="area"):
            check_ground_truth(ids.shape, [seg], png=ann["file_name"], pixels=ids)


def test_cli_bootstrap_intervals_paired_compare_and_interval_gate(tmp_path, capsys):
    gts, preds, (gj, gf, pj, pf) = _case(tmp_path, 3, n=8, kinds=True)
    base = ["--gt-json", gj, "--gt-folder", gf, "--workers", "1"]
    good, worse, empty = (tmp_path / f"{n}.json" for n in ("good", "worse", "empty"))
    assert evaluate_main([*base, "--pred-json", pj, "--pred-folder", pf, "--output", str(good),
                          "--bootstrap", "300", "--seed", "4"]) == 0
    rep = json.loads(good.read_text())
    assert "intervals: 95 % percentile bootstrap over 8 images, 300 resamples, seed 4" in capsys.readouterr().out
    iv = rep["intervals"]["percent"]
    assert {f"{m}_{s}" for s in ("known", "known_th", "known_st", "unk", "unk_within", "unk_outside", "all")
            for m in ("PQ", "SQ", "RQ")} <= set(iv)
    for k, v in iv.items():
        assert v["low"] <= v["high"] and v["value"] == pytest.approx(rep["percent"][k], abs=1e-9), k
    assert len(rep["per_image"]["image_ids"]) == 8
    # against itself: every paired difference is exactly 0, and the interval gate passes
    assert evaluate_main([*base, "--pred-json", pj, "--pred-folder", pf, "--compare", str(good), "--bootstrap",
                          "200", "--gate-by-interval", "--output", str(tmp_path / "self.json")]) == 0
    pair = json.loads((tmp_path / "self.json").read_text())["paired"]["percent"]
    assert all((v["difference"], v["low"], v["high"]) == (0.0, 0.0, 0.0) for v in pair.values())
    # one image's prediction emptied: a drop the plain gate fails on, the interval does not call real
    one = [(np.zeros_like(ids), []) if i == 0 else p for i, (p, (ids, _)) in enumerate(zip(preds, gts))]
    pj1, pf1 = _write(tmp_path / "pred_one", one, "pred_one")
    args1 = [*base, "--pred-json", pj1, "--pred-folder", pf1, "--compare", str(good)]
    assert evaluate_main([*args1, "--output", str(worse)]) == 1
    assert evaluate_main([*args1, "--bootstrap", "500", "--gate-by-interval"]) == 0
    # every prediction emptied: a real drop, the interval gate fails and names it
    pj0, pf0 = _write(tmp_path / "pred_empty", [(np.zeros_like(ids), []) for ids, _ in gts], "pred_empty")
    capsys.readouterr()
    assert evaluate_main([*base, "--pred-json", pj0, "--pred-folder", pf0, "--compare", str(good),
                          "--bootstrap", "500", "--gate-by-interval", "--output", str(empty)]) == 1
    err = capsys.readouterr().err
    assert "PQ_known dropped by" in err and "entirely below" in err
    assert json.loads(empty.read_text())["paired"]["percent"]["PQ_known"]["sign_changes"] == 0.0
    # ΔPQ's interval, paired with a closed-world report of the same images
    assert evaluate_main([*base, "--pred-json", pj1, "--pred-folder", pf1, "--closed-report", str(good),
                          "--bootstrap", "200", "--output", str(worse)]) == 0
    d = json.loads(worse.read_text())
    dv = d["intervals"]["percent"]["delta_PQ_known"]
    assert dv["value"] == pytest.approx(d["percent"]["delta_PQ_known"]) and dv["low"] <= dv["value"] <= dv["high"]
    # a stored report without per-image statistics cannot be paired: one error line, exit 2
    (tmp_path / "flat.json").write_text(json.dumps({"percent": rep["percent"]}))
    capsys.readouterr()
    assert evaluate_main([*base, "--pred-json", pj, "--pred-folder", pf, "--compare", str(tmp_path / "flat.json"),
                          "--bootstrap", "50"]) == 2
    assert "per-image statistics" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        evaluate_main([*base, "--pred-json", pj, "--pred-folder", pf, "--gate-by-interval"])


@pytest.mark.parametrize("seed", range(4))
def test_known_pq_and_every_category_count_equal_hotcoco(tmp_path, seed):
    """hotcoco (an independent Rust PQ, a test dependency) on the same files: every category's
    TP / FP / FN and IoU sum equal, and our known-class PQ equal to the mean of its per-class PQ
    over the known categories that occur."""
    import contextlib
    import io

    from hotcoco import panoptic

    _, _, (gj, gf, pj, pf) = _case(tmp_path, seed)
    ev = panoptic.PanopticEval(gj, pj, gt_folder=gf, pred_folder=pf)
    with contextlib.redirect_stdout(io.StringIO()):
        ev.run()
    ref = ev.results()
    rep = evaluate_files(gj, gf, pj, pf, workers=2, chunk=3)
    ours = {v["id"]: v for v in rep["per_class_percent"].values()}
    theirs = {c: v for c, v in ref["per_class"].items() if v["tp"] + v["fp"] + v["fn"] > 0}
    assert set(ours) == set(theirs)
    for c, v in theirs.items():
        assert (ours[c]["TP"], ours[c]["FP"], ours[c]["FN"]) == (v["tp"], v["fp"], v["fn"]), c
        assert ours[c]["PQ"] / 100 == pytest.approx(v["pq"], abs=1e-12), c
    known = [v["pq"] for c, v in theirs.items() if c != UNKNOWN]
    assert rep["fraction"]["PQ_known"] == pytest.approx(np.mean(known) if known else 0.0, abs=1e-12)
    for name, flat in (("All", "all"), ("Things", "things"), ("Stuff", "stuff")):
        assert rep["fraction"][f"PQ_{flat}"] == pytest.approx(ref[name]["pq"], abs=1e-12), name


def test_cli_anomaly_metrics_beside_pq_with_intervals_and_gates(tmp_path, capsys):
    """``--anomaly-maps``: the pixel and component metrics of the maps written by
    write_anomaly_png, equal to an accumulator fed the same frames directly, with the PQ
    intervals' resamples; ``--min`` gates them; a wrong-size map is one line, exit 2."""
    from hyp2former_eval.anomaly import OBSTACLE_TRACK, AnomalyAccumulator, anomaly_labels, components_from_segments
    from hyp2former_eval.files import read_anomaly_png, write_anomaly_png

    gts, preds, (gj, gf, pj, pf) = _case(tmp_path, 1)
    maps = tmp_path / "maps"
    rng = np.random.default_rng(5)
    direct = AnomalyAccumulator(OBSTACLE_TRACK)
    for i, ((gids, gsegs), (pids, psegs)) in enumerate(zip(gts, preds)):
        labels = anomaly_labels(gids, gsegs, UNKNOWN)
        score = np.clip((labels == 1) * 0.5 + rng.random(labels.shape) * 0.6, 0, 1)
        write_anomaly_png(maps / f"{i}.png", score)
        unknown = [s["id"] for s in psegs if s["category_id"] == UNKNOWN]
        direct.add(i, labels, read_anomaly_png(maps / f"{i}.png"), components_from_segments(pids, unknown, labels))
    base = ["--gt-json", gj, "--gt-folder", gf, "--pred-json", pj, "--pred-folder", pf, "--workers", "2"]
    out = tmp_path / "r.json"
    capsys.readouterr()
    assert evaluate_main([*base, "--anomaly-maps", str(maps), "--bootstrap", "50", "--output", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "SegmentMeIfYouCan's metrics (SegEval-ObstacleTrack" in printed and "| Pixels (anomaly map) |" in printed
    rep = json.loads(out.read_text())
    want = direct.report()
    assert set(rep["anomaly"]["values"]) == set(want)
    for k, v in want.items():
        assert rep["anomaly"]["values"][k] == pytest.approx(v, nan_ok=True), k
        assert rep["percent"][f"anomaly/{k}"] == pytest.approx(v, nan_ok=True)
    iv = rep["anomaly"]["intervals"]["pixel/AUPRC"]
    assert iv["low"] <= iv["value"] <= iv["high"]
    key = "anomaly/pixel/AUPRC"
    assert evaluate_main([*base, "--anomaly-maps", str(maps), "--min", f"{key}={want['pixel/AUPRC'] + 1}"]) == 1
    # without maps, --anomaly scores the unknown segments only
    assert evaluate_main([*base, "--anomaly", "--output", str(out)]) == 0
    assert set(json.loads(out.read_text())["anomaly"]["values"]) == {k for k in want if k.startswith("segments/")}
    write_anomaly_png(maps / "3.png", np.zeros((5, 5)))
    capsys.readouterr()
    assert evaluate_main([*base, "--anomaly-maps", str(maps)]) == 2
    err = capsys.readouterr().err
    assert "the anomaly map" in err and "3.png is 5x5" in err and err.count("\n") == 1
