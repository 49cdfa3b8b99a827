#!/usr/bin/env python
"""Open-set evaluator speed: ``hyp2former.evaluation.evaluate_files`` against panopticapi's
``pq_compute`` (and hotcoco's, if installed: ``pip install hotcoco``) on the same synthetic
COCO-size image pairs, side by side in one process, with equal results checked.

    python benchmarks/bench_evaluator.py [--images 1000] [--size 480x640] [--workers 2]
        [--rounds 2] [--json output/bench/evaluator.json]

Each image has about 20 random rectangular segments (things, stuff, crowd, VOID, an
``unknown`` category); the prediction shifts, relabels, drops and adds segments. Each tool
runs ``--rounds`` times in ABBA order; the table shows the median seconds, images/s and the
ratio to panopticapi. Every tool gets the same number of worker processes.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hyp2former import jsonio  # noqa: E402
from hyp2former.data.panoptic_codec import id2rgb  # noqa: E402
from hyp2former.evaluation.panoptic_files import evaluate_files  # noqa: E402

CATS = [{"id": i, "name": f"thing{i}", "isthing": 1, "supercategory": "t"} for i in range(1, 11)] + \
       [{"id": i, "name": f"stuff{i}", "isthing": 0, "supercategory": "s"} for i in range(11, 16)] + \
       [{"id": 201, "name": "unknown", "isthing": 1, "supercategory": "unknown"}]


def _png(path: Path, ids: np.ndarray) -> None:
    cv2.imwrite(str(path), id2rgb(ids)[..., ::-1])


def make_data(root: Path, n: int, h: int, w: int, seed: int = 0) -> tuple[str, str, str, str]:
    rng = np.random.default_rng(seed)
    for d in ("gt", "pred"):
        (root / d).mkdir(parents=True, exist_ok=True)
    gt_js = {"images": [], "annotations": [], "categories": CATS}
    pr_js = {"images": [], "annotations": [], "categories": CATS}
    cat_ids = [c["id"] for c in CATS]
    for i in range(n):
        ids = np.zeros((h, w), np.int64)
        for k in range(1, 21):
            y, x = rng.integers(0, h - 20), rng.integers(0, w - 20)
            ids[y:y + rng.integers(20, h // 2), x:x + rng.integers(20, w // 2)] = k
        segs = [{"id": int(k), "category_id": int(rng.choice(cat_ids)), "iscrowd": int(rng.random() < 0.05),
                 "area": int((ids == k).sum())} for k in np.unique(ids) if k]
        pred = np.roll(ids, int(rng.integers(-8, 9)), axis=int(rng.integers(0, 2)))
        pred[rng.integers(0, h // 2):, : rng.integers(0, w // 4)] = 99
        psegs = []
        for k in np.unique(pred):
            if k == 0:
                continue
            src = next((s for s in segs if s["id"] == k), None)
            cat = src["category_id"] if src is not None and rng.random() < 0.8 else int(rng.choice(cat_ids))
            psegs.append({"id": int(k), "category_id": cat})
        name = f"{i:06d}.png"
        _png(root / "gt" / name, ids)
        _png(root / "pred" / name, pred)
        for js, s in ((gt_js, segs), (pr_js, psegs)):
            js["images"].append({"id": i, "file_name": name, "height": h, "width": w})
            js["annotations"].append({"image_id": i, "file_name": name, "segments_info": s})
    (root / "gt.json").write_text(json.dumps(gt_js))
    (root / "pred.json").write_text(json.dumps(pr_js))
    return str(root / "gt.json"), str(root / "gt"), str(root / "pred.json"), str(root / "pred")


def run_ours(paths, workers):
    rep = evaluate_files(*paths, unknown="unknown", workers=workers)
    f = rep["fraction"]
    return {"All": f["PQ_all"], "Things": f["PQ_things"], "Stuff": f["PQ_stuff"]}


def run_panopticapi(paths, workers):
    from panopticapi import evaluation

    gj, gf, pj, pf = paths
    with contextlib.redirect_stdout(io.StringIO()):
        evaluation.multiprocessing.cpu_count = lambda: workers  # pq_compute uses one process per core
        res = evaluation.pq_compute(gj, pj, gf, pf)
    return {k: res[k]["pq"] for k in ("All", "Things", "Stuff")}


def run_hotcoco(paths, workers):
    from hotcoco import panoptic

    gj, gf, pj, pf = paths
    with contextlib.redirect_stdout(io.StringIO()):
        res = panoptic.pq_compute(gj, pj, gf, pf)
    return {k: res[k]["pq"] for k in ("All", "Things", "Stuff")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=1000)
    ap.add_argument("--size", default="480x640", help="HxW")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--json", default="")
    args = ap.parse_args()
    h, w = map(int, args.size.split("x"))
    tools = {"hyp2former.evaluate": run_ours, "panopticapi pq_compute": run_panopticapi}
    try:
        import hotcoco  # noqa: F401

        tools["hotcoco pq_compute"] = run_hotcoco
    except ImportError:
        print("hotcoco is not installed: its row is left out (pip install hotcoco)")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        paths = make_data(Path(tmp), args.images, h, w)
        print(f"wrote {args.images} GT/prediction pairs of {h}x{w} in {time.perf_counter() - t0:.1f} s")
        times: dict[str, list[float]] = {k: [] for k in tools}
        results: dict[str, dict] = {}
        order = list(tools)
        for r in range(args.rounds):
            for name in (order if r % 2 == 0 else order[::-1]):
                start = time.perf_counter()
                results[name] = tools[name](paths, args.workers)
                times[name].append(time.perf_counter() - start)
    ref = results["panopticapi pq_compute"]
    rows = []
    for name in tools:
        med = statistics.median(times[name])
        diff = max(abs(results[name][k] - ref[k]) for k in ref)
        rows.append({"tool": name, "median_s": med, "images_per_s": args.images / med,
                     "ratio_to_panopticapi": med / statistics.median(times["panopticapi pq_compute"]),
                     "max_abs_pq_difference": diff, "PQ_all": results[name]["All"]})
    print(f"\n{args.images} images {h}x{w}, {args.workers} worker processes, median of {args.rounds} rounds (ABBA)")
    print(f"{'tool':26s} {'s':>8s} {'img/s':>8s} {'× panopticapi':>14s} {'max |ΔPQ|':>10s}")
    for r in rows:
        print(f"{r['tool']:26s} {r['median_s']:8.2f} {r['images_per_s']:8.1f} {r['ratio_to_panopticapi']:14.3f} "
              f"{r['max_abs_pq_difference']:10.2e}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(jsonio.dumps({"images": args.images, "size": [h, w], "workers": args.workers,
                                               "rounds": args.rounds, "rows": rows}, indent=2))
    bad = [r["tool"] for r in rows if r["max_abs_pq_difference"] > 1e-9]
    if bad:
        print(f"results differ from panopticapi: {bad}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
