"""The results page (``tools/results_page.py``, ``hyp2former_eval.page``): its per-image numbers
against the evaluator's, its pictures' marks, its command-line errors, and the page itself in a
real browser (Debian's Chromium driven by Selenium; skipped, naming what is missing, without it)."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from test_evaluate_cli import UNKNOWN, _case
from test_open_set_evaluator import CATS, _perturb, _write

from conftest import REPO
from hyp2former_eval.open_set import OpenSetAccumulator, OpenSetSpec
from hyp2former_eval.page import Run, build_page
from hyp2former_eval.page.browser import BrowserMissing, headless_chromium
from hyp2former_eval.page.data import image_pq, page_rows
from hyp2former_eval.page.draw import CLAIMED_BGR, FALSE_UNKNOWN_BGR, ImagePictures, Palette, draw_pictures
from hyp2former_eval.score import score_files
from hyp2former_runtime import id2rgb

SCREENSHOT = REPO / "output" / "tests" / "results_page.png"  # kept after the run (output/ is not tracked)


def _two_runs(tmp_path: Path, n: int = 12, seed: int = 3) -> tuple[tuple[str, str], list[Run], str]:
    """GT with unknowns of two held-out classes, two perturbed prediction sets and input images."""
    gts, _, (gj, gf, pj, pf) = _case(tmp_path, seed, n=n)
    rng = np.random.default_rng(seed + 100)
    pj2, pf2 = _write(tmp_path / "pred2", [_perturb(rng, ids, segs) for ids, segs in gts], "pred2")
    images = tmp_path / "images"
    images.mkdir()
    for i, (ids, _) in enumerate(gts):  # an input picture per GT image, of its size
        cv2.imwrite(str(images / f"{i}.jpg"), (rng.random(ids.shape + (3,)) * 255).astype(np.uint8))
    return (gj, gf), [Run("first", pj, pf), Run("second", pj2, pf2)], str(images)


def _alone(gj: str, gf: str, run: Run, image_id: int) -> dict:
    """The evaluator's report of one image scored on its own."""
    gt = json.loads(Path(gj).read_text())
    pred = json.loads(Path(run.pred_json).read_text())
    d = Path(gj).parent / f"alone_{image_id}"
    d.mkdir(exist_ok=True)
    one = {**gt, "annotations": [a for a in gt["annotations"] if a["image_id"] == image_id]}
    (d / "gt.json").write_text(json.dumps(one))
    (d / "pred.json").write_text(json.dumps({"annotations": [a for a in pred["annotations"]
                                                             if a["image_id"] == image_id]}))
    acc, _ = score_files(d / "gt.json", gf, d / "pred.json", run.pred_folder, workers=0)
    return acc.report()


def test_each_rows_numbers_are_the_evaluators_on_that_image_alone(tmp_path):
    (gj, gf), runs, _ = _two_runs(tmp_path)
    accs = [score_files(gj, gf, r.pred_json, r.pred_folder, workers=0)[0] for r in runs]
    rows = page_rows(accs, {})
    assert len(rows) == 12
    checked_unknown = 0
    for row in rows:
        for k, run in enumerate(runs):
            rep = _alone(gj, gf, run, row["id"])
            per = rep["per_class_percent"]
            unk = per.get("unknown")
            present = unk is not None and unk["TP"] + unk["FP"] + unk["FN"] > 0
            assert (row["runs"][k]["PQ_unk"] is None) == (not present)
            if present:
                checked_unknown += 1
                assert row["runs"][k]["PQ_unk"] == pytest.approx(unk["PQ"], abs=1e-9)
                assert [row["runs"][k][f"{m}_unk"] for m in ("TP", "FP", "FN")] == [unk["TP"], unk["FP"], unk["FN"]]
            known = [v["PQ"] for name, v in per.items() if name != "unknown" and v["TP"] + v["FP"] + v["FN"] > 0]
            if known:
                assert row["runs"][k]["PQ_known"] == pytest.approx(np.mean(known))
            else:
                assert row["runs"][k]["PQ_known"] is None
            assert sum(row["runs"][k]["false_unknowns"].values()) == sum(rep["false_unknowns"].values())
            assert row["runs"][k]["claimed"] == rep["claimed_unknowns"]["claimed"]
        a, b = row["runs"][0]["PQ_unk"], row["runs"][1]["PQ_unk"]
        expected = None if a is None and b is None else (100 if b is None else b) - (100 if a is None else a)
        assert row["d_unk"] == pytest.approx(expected)
    assert checked_unknown > 5
    # the per-image notes add up to the split's totals
    total = accs[1].report()
    assert sum(sum(r["runs"][1]["false_unknowns"].values()) for r in rows) == sum(total["false_unknowns"].values())
    assert sum(r["runs"][1]["claimed"] for r in rows) == total["claimed_unknowns"]["claimed"]
    found = sum(len(r["runs"][1]["found"]) for r in rows)
    assert found == sum(v["matched"] for v in total["unknown_recall"].values())
    assert {c for r in rows for c in r["classes"]} <= {"h31", "h32"}


def test_image_pq_leaves_out_categories_absent_from_the_image():
    known = frozenset({1, 2, 7})
    per = {1: [1, 0, 0, 0.8], 2: [0, 0, 0, 0.0], 7: [0, 1, 1, 0.0], UNKNOWN: [1, 1, 0, 0.6]}
    pq_known, pq_unk = image_pq(per, known, UNKNOWN)
    assert pq_known == pytest.approx((80 + 0) / 2)  # category 2 has no TP, FP or FN here
    assert pq_unk == pytest.approx(100 * 0.6 / 1.5)
    assert image_pq({1: [0, 0, 1, 0.0]}, known, UNKNOWN) == (0.0, None)


def test_the_run_table_pairs_the_runs_on_the_same_resamples(tmp_path):
    (gj, gf), runs, images = _two_runs(tmp_path)
    info = build_page(gj, gf, runs, str(tmp_path / "page"), images=images, bootstrap=200, drawer="opencv", workers=0)
    data = json.loads((tmp_path / "page" / "page.json").read_text())
    t = data["table"]
    assert info["images"] == 12 and t["bootstrap"]["resamples"] == 200
    assert [k for k, _ in t["keys"]][:3] == ["PQ_all", "PQ_known", "PQ_known_th"]  # the table's order, kept
    for key, _ in t["keys"]:
        first, second = t["runs"][0]["values"][key], t["runs"][1]["values"][key]
        assert t["paired"][key]["difference"] == pytest.approx(second - first)
        lo, hi = t["runs"][1]["intervals"][key]
        assert lo <= second <= hi
    # every row has its four pictures on disk, of the size the page gives them
    for row in data["rows"]:
        assert set(row["pictures"]) == {"input", "gt", "run0", "run1"}
        for name in row["pictures"].values():
            im = cv2.imread(str(tmp_path / "page" / "pictures" / name))
            assert im is not None and list(im.shape[:2]) == row["size"]
    html = (tmp_path / "page" / "index.html").read_text()
    inline = json.loads(re.search(r'<script type="application/json" id="data">(.*?)</script>', html, re.S).group(1))
    assert inline == data  # the page carries its data inline: it opens from disk


def test_false_and_claimed_unknowns_are_marked_on_the_run_that_made_them(tmp_path):
    gt = np.zeros((40, 60), np.int64)
    gt[:, :30], gt[:, 30:] = 1, 2  # stuff 7 | stuff 9
    gt[5:20, 5:20] = 3  # a GT unknown that the run labels known (claimed)
    gt_segs = [{"id": 1, "category_id": 7, "iscrowd": 0}, {"id": 2, "category_id": 9, "iscrowd": 0},
               {"id": 3, "category_id": UNKNOWN, "iscrowd": 0, "original_category_id": 31}]
    pred = gt.copy()
    pred[25:38, 40:55] = 4  # an unknown on stuff: a false unknown
    pred_segs = [{"id": 1, "category_id": 7}, {"id": 2, "category_id": 9}, {"id": 3, "category_id": 1},
                 {"id": 4, "category_id": UNKNOWN}]
    spec = OpenSetSpec.from_categories(CATS, held_out={31: "h31"})
    acc = OpenSetAccumulator(spec)
    acc.add(gt, gt_segs, pred, pred_segs)
    notes = acc.notes[0]
    assert notes["false_unknowns"] == [[4, "stuff"]] and notes["claimed"] == [3]
    assert notes["held_out"] == [[3, 31, False]]
    for name, ids in (("gt.png", gt), ("pred.png", pred)):
        cv2.imwrite(str(tmp_path / name), id2rgb(ids.astype(np.uint32))[..., ::-1])
    item = ImagePictures("x", None, str(tmp_path / "gt.png"), gt_segs, [(str(tmp_path / "pred.png"), pred_segs, notes)])
    palette = Palette.from_categories(CATS, UNKNOWN, {31: "h31"})
    drawn = draw_pictures(item, str(tmp_path), palette, size=240, drawer="opencv")
    assert drawn["size"] == [160, 240]
    run = cv2.imread(str(tmp_path / drawn["files"]["run0"])).astype(int)

    def near(color, box):
        y0, y1, x0, x1 = (4 * v for v in box)
        patch = run[max(0, y0 - 4):y1 + 4, max(0, x0 - 4):x1 + 4]
        return (np.abs(patch - np.array(color)).sum(-1) < 90).sum()

    assert near(FALSE_UNKNOWN_BGR, (25, 38, 40, 55)) > 40  # the yellow outline of the false unknown
    assert near(CLAIMED_BGR, (5, 20, 5, 20)) > 40  # the magenta outline of the claimed GT unknown
    assert near(FALSE_UNKNOWN_BGR, (5, 20, 5, 20)) == 0 and near(CLAIMED_BGR, (25, 38, 40, 55)) == 0


def _build_elsewhere(tmp_path: Path, n: int, drawer: str, workers: int, prelude: str = "",
                     then: str = "print(info['images'])") -> list[str]:
    """``build_page`` in a fresh interpreter (after ``prelude``); the lines it printed."""
    (gj, gf), runs, images = _two_runs(tmp_path, n=n)
    code = (f"import sys; {prelude}from hyp2former_eval.page import Run, build_page; "
            f"info = build_page({gj!r}, {gf!r}, [Run(*r) for r in {[tuple(vars(r).values()) for r in runs]!r}], "
            f"{str(tmp_path / 'page')!r}, images={images!r}, drawer={drawer!r}, workers={workers}, bootstrap=10); "
            + then)
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip().splitlines()


def test_the_opencv_drawer_needs_neither_torch_nor_detectron2(tmp_path):
    out = _build_elsewhere(tmp_path, 3, "opencv", 0,
                           then="print(sorted(m for m in ('torch', 'detectron2', 'hyp2former') if m in sys.modules))")
    assert out[-1] == "[]"
    assert (tmp_path / "page" / "index.html").is_file()


def test_the_drawing_workers_start_after_torch_has_run_its_threads(tmp_path):
    """Worker processes are spawned: forked from a process whose OpenMP threads ran, they hung."""
    pytest.importorskip("detectron2")
    out = _build_elsewhere(tmp_path, 4, "detectron2", 2,
                           prelude="import torch; torch.set_num_threads(2); a = torch.randn(256, 256); (a @ a).sum(); ")
    assert out[-1] == "4"


def test_detectron2s_visualizer_draws_the_same_rows(tmp_path):
    pytest.importorskip("detectron2")
    (gj, gf), runs, images = _two_runs(tmp_path, n=3)
    info = build_page(gj, gf, runs, str(tmp_path / "page"), images=images, bootstrap=0, drawer="detectron2",
                      workers=0, size=96)
    data = json.loads((tmp_path / "page" / "page.json").read_text())
    assert info["drawer"] == "detectron2" and len(data["rows"]) == 3 and data["table"]["paired"] is None
    for row in data["rows"]:
        im = cv2.imread(str(tmp_path / "page" / "pictures" / row["pictures"]["run1"]))
        assert list(im.shape[:2]) == row["size"] and max(row["size"]) == 96


def _cli(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO / "tools" / "results_page.py"), *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_the_command_and_the_evaluators_option_write_the_page(tmp_path):
    (gj, gf), runs, images = _two_runs(tmp_path, n=5)
    a, b = runs
    r = _cli("--gt-json", gj, "--gt-folder", gf, "--images", images, "--run", a.name, a.pred_json, a.pred_folder,
             "--run", b.name, b.pred_json, b.pred_folder, "--output", str(tmp_path / "page"), "--drawer", "opencv",
             "--bootstrap", "100")
    assert r.returncode == 0, r.stderr
    assert "wrote" in r.stdout and "5 images, 2 run(s)" in r.stdout
    assert (tmp_path / "page" / "index.html").is_file()
    ev = subprocess.run([sys.executable, "-m", "hyp2former_eval", "--gt-json", gj, "--gt-folder", gf, "--pred-json",
                         b.pred_json, "--pred-folder", b.pred_folder, "--page", str(tmp_path / "page2"),
                         "--page-name", "second", "--page-against", a.name, a.pred_json, a.pred_folder,
                         "--page-drawer", "opencv", "--page-images", images],
                        cwd=REPO, capture_output=True, text=True, timeout=300)
    assert ev.returncode == 0, ev.stderr
    one = json.loads((tmp_path / "page" / "page.json").read_text())
    two = json.loads((tmp_path / "page2" / "page.json").read_text())
    assert two["runs"] == ["first", "second"]
    assert [r["d_unk"] for r in two["rows"]] == [r["d_unk"] for r in one["rows"]]
    assert two["table"]["paired"]["PQ_unk"]["difference"] == pytest.approx(
        one["table"]["paired"]["PQ_unk"]["difference"])


def test_bad_page_inputs_exit_2_with_one_line(tmp_path):
    (gj, gf), runs, images = _two_runs(tmp_path, n=4)
    a, b = runs
    short = json.loads(Path(b.pred_json).read_text())
    short["annotations"] = short["annotations"][:2]
    Path(tmp_path / "short.json").write_text(json.dumps(short))
    base = ["--gt-json", gj, "--gt-folder", gf, "--run", a.name, a.pred_json, a.pred_folder]
    empty = tmp_path / "empty"
    empty.mkdir()
    cases = {
        "no prediction for GT image": base + ["--run", "b", str(tmp_path / "short.json"), b.pred_folder,
                                              "--output", str(tmp_path / "p0")],
        "other images": base + ["--run", "b", str(tmp_path / "short.json"), b.pred_folder, "--output",
                                str(tmp_path / "p1"), "--subset"],
        "is one of the inputs": base + ["--output", a.pred_folder],
        "no input image": base + ["--images", str(empty), "--output", str(tmp_path / "p2")],
        "two runs named": base + ["--run", a.name, b.pred_json, b.pred_folder, "--output", str(tmp_path / "p3")],
    }
    for needle, args in cases.items():
        r = _cli(*args, "--drawer", "opencv")
        assert r.returncode == 2, (needle, r.stdout, r.stderr)
        lines = [x for x in r.stderr.splitlines() if x.strip()]
        assert len(lines) == 1 and lines[0].startswith("error:") and needle in lines[0], (needle, r.stderr)
    r = _cli(*base, "--run", "b", b.pred_json, b.pred_folder, "--run", "c", b.pred_json, b.pred_folder,
             "--output", str(tmp_path / "p4"))
    assert r.returncode == 2 and "one or two" in r.stderr


def _browser():
    """Headless Chromium driven by Selenium, or a skip naming what is missing."""
    try:
        return headless_chromium()
    except BrowserMissing as e:
        if os.environ.get("HYP2FORMER_REQUIRE_BROWSER") == "1":  # .ci/run: the browser test must run
            pytest.fail(f"HYP2FORMER_REQUIRE_BROWSER=1 but {e} missing")
        pytest.skip(f"no browser to test the page in: {e} missing (Debian: apt-get install chromium "
                    "chromium-driver; .ci/run installs them)")


def _shown(driver) -> list[str]:
    return [tr.get_attribute("data-id") for tr in driver.find_elements("css selector", "#body tr")]


def _expected(rows: list[dict], key, descending: bool) -> list[str]:
    """The page's order: by ``key`` (undefined values last either way), ties in the data's order."""
    defined = [(i, r) for i, r in enumerate(rows) if key(r) is not None]
    order = sorted(defined, key=lambda x: (-key(x[1]) if descending else key(x[1]), x[0]))
    return [str(r["id"]) for _, r in order] + [str(r["id"]) for r in rows if key(r) is None]


def test_the_page_sorts_filters_pages_and_loads_its_pictures_in_a_real_browser(tmp_path):
    (gj, gf), runs, images = _two_runs(tmp_path, n=30, seed=5)
    out = tmp_path / "page"
    build_page(gj, gf, runs, str(out), images=images, bootstrap=100, drawer="opencv", workers=0, page_size=10,
               size=64)
    data = json.loads((out / "page.json").read_text())
    rows = data["rows"]
    driver = _browser()
    try:
        from selenium.webdriver.support.ui import Select, WebDriverWait

        driver.get((out / "index.html").as_uri())
        wait = WebDriverWait(driver, 20)
        wait.until(lambda d: d.execute_script("return document.body.dataset.ready") == "1")
        # the rows: the first page of the default view, the paired ΔPQ_unk, largest first
        assert driver.execute_script("return document.body.dataset.shown") == "30"
        assert _shown(driver) == _expected(rows, lambda r: r["d_unk"], descending=True)[:10]
        # the pictures of the rows in view load (lazily: the page holds 10 rows of 30)
        wait.until(lambda d: d.execute_script(
            "const im = [...document.querySelectorAll('#body tr:first-child img')];"
            "return im.length === 4 && im.every((i) => i.complete && i.naturalWidth > 0);"))
        assert driver.execute_script("return window.picturesFailed") == []
        assert len(driver.find_elements("css selector", "#body img")) == 40
        driver.save_screenshot(str(tmp_path / "first.png"))
        # sort: clicking the difference column's header twice gives ascending order
        header = driver.find_element("css selector", "#head th[data-sort='d_unk']")
        header.click()
        assert _shown(driver) == _expected(rows, lambda r: r["d_unk"], descending=False)[:10]
        # sort by the first run's false unknowns from the select; the next page continues the order
        Select(driver.find_element("id", "sort")).select_by_value("fu0")
        if driver.find_element("id", "dir").text == "ascending":
            driver.find_element("id", "dir").click()
        order = _expected(rows, lambda r: sum(r["runs"][0]["false_unknowns"].values()), descending=True)
        assert _shown(driver) == order[:10]
        driver.find_element("id", "next").click()
        assert _shown(driver) == order[10:20]
        assert "page=1" in driver.current_url
        # filter: one held-out class, then also false unknowns; the count and the rows agree
        cls = data["classes"][0]
        Select(driver.find_element("id", "cls")).select_by_value(cls)
        with_cls = [str(r["id"]) for r in rows if cls in r["classes"]]
        assert driver.execute_script("return document.body.dataset.shown") == str(len(with_cls))
        assert set(_shown(driver)) <= set(with_cls) and _shown(driver)
        driver.find_element("id", "fu").click()
        both = [i for i, r in zip((str(r["id"]) for r in rows), rows)
                if cls in r["classes"] and any(sum(x["false_unknowns"].values()) for x in r["runs"])]
        assert driver.execute_script("return document.body.dataset.shown") == str(len(both))
        assert set(_shown(driver)) == set(both[:10]) | set(_shown(driver)) and set(_shown(driver)) <= set(both)
        # the view is in the address: reopening it gives the same rows
        url, shown = driver.current_url, _shown(driver)
        driver.get("about:blank")
        driver.get(url)
        wait.until(lambda d: d.execute_script("return document.body.dataset.ready") == "1")
        assert _shown(driver) == shown
        # the run-level table: a row per total, the paired column
        text = driver.find_element("id", "summary").text
        assert "PQ unknown" in text and "(paired)" in text and "percentile bootstrap over 30 images" in text
        assert "unknown recall per held-out class (2)" in text
        SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(tmp_path / "first.png", SCREENSHOT)
        assert cv2.imread(str(SCREENSHOT)).shape[1] == 1400
    finally:
        driver.quit()
