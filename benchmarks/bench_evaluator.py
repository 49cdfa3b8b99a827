#!/usr/bin/env python
"""Open-set evaluator speed: ``python -m hyp2former_eval`` against panopticapi's ``pq_compute`` and
hotcoco's (a Rust PQ; a test dependency), each run as a command in its own process on the same
synthetic COCO-format image pairs, with equal results checked; and the floor, decoding the PNGs.

    python benchmarks/bench_evaluator.py [--images 1000] [--size 512x1024] [--workers 2]
        [--rounds 3] [--json output/bench/evaluator.json]

Each image has about 20 random rectangular segments of 133 categories (things, stuff, crowd,
VOID, an ``unknown`` category); the prediction shifts, relabels, drops and adds segments. Each
tool runs ``--rounds`` times in alternating order; the table shows the median wall time, the
median CPU time (the command and its worker processes), images/s and the ratios to panopticapi's
wall time and hotcoco's CPU time. Every tool gets the same number of worker processes
(hotcoco: its own threads). ``decode floor``: one process reading every GT and prediction PNG
with OpenCV and nothing else (what any evaluator of these files must at least spend).
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks_common import help_first


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=1000)
    ap.add_argument("--size", default="512x1024", help="HxW")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", default="")
    return ap


help_first(parser)  # --help answers here, before the heavy imports below

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hyp2former_eval import jsonio
from hyp2former_runtime.panoptic_codec import id2rgb

# COCO's shape: 80 things, 53 stuff, and the open-set unknown
CATS = [{"id": i, "name": f"thing{i}", "isthing": 1, "supercategory": "t"} for i in range(1, 81)] + \
       [{"id": i, "name": f"stuff{i}", "isthing": 0, "supercategory": "s"} for i in range(81, 134)] + \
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


# Each tool is a command: it scores the files and writes {"All", "Things", "Stuff"} PQ fractions.
OURS = """import json, sys
from hyp2former_eval.cli import main
assert main(['--gt-json', sys.argv[1], '--gt-folder', sys.argv[2], '--pred-json', sys.argv[3], '--pred-folder',
             sys.argv[4], '--workers', sys.argv[5], '--output', sys.argv[6] + '.report']) == 0
f = json.load(open(sys.argv[6] + '.report'))['fraction']
json.dump({'All': f['PQ_all'], 'Things': f['PQ_things'], 'Stuff': f['PQ_stuff']}, open(sys.argv[6], 'w'))
"""
PANOPTICAPI = """import contextlib, io, json, sys
from panopticapi import evaluation
evaluation.multiprocessing.cpu_count = lambda: int(sys.argv[5])  # pq_compute uses one process per core
with contextlib.redirect_stdout(io.StringIO()):
    res = evaluation.pq_compute(sys.argv[1], sys.argv[3], sys.argv[2], sys.argv[4])
json.dump({k: res[k]['pq'] for k in ('All', 'Things', 'Stuff')}, open(sys.argv[6], 'w'))
"""
HOTCOCO = """import contextlib, io, json, sys
from hotcoco import panoptic
with contextlib.redirect_stdout(io.StringIO()):
    res = panoptic.pq_compute(sys.argv[1], sys.argv[3], sys.argv[2], sys.argv[4])
json.dump({k: res[k]['pq'] for k in ('All', 'Things', 'Stuff')}, open(sys.argv[6], 'w'))
"""
DECODE = """import json, sys
from pathlib import Path
import cv2
n = 0
for folder in (sys.argv[2], sys.argv[4]):
    for p in sorted(Path(folder).glob('*.png')):
        n += cv2.imread(str(p), cv2.IMREAD_COLOR) is not None
json.dump({'decoded': n}, open(sys.argv[6], 'w'))
"""
TOOLS = {"python -m hyp2former_eval": OURS, "panopticapi pq_compute": PANOPTICAPI, "hotcoco pq_compute": HOTCOCO,
         "decode floor (cv2.imread)": DECODE}


def run_command(code: str, paths: tuple[str, ...], workers: int, out: Path) -> tuple[float, float, dict]:
    """(wall s, CPU s of the command and its workers, its result) of one run in a fresh process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", code, *paths, str(workers), str(out)], check=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, json.loads(out.read_text())


def main() -> int:
    args = parser().parse_args()
    h, w = map(int, args.size.split("x"))
    tools = dict(TOOLS)
    try:
        import hotcoco  # noqa: F401
    except ImportError:
        print("hotcoco is not installed: its row is left out (pip install hotcoco)")
        tools.pop("hotcoco pq_compute")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        paths = make_data(Path(tmp), args.images, h, w)
        print(f"wrote {args.images} GT/prediction pairs of {h}x{w} in {time.perf_counter() - t0:.1f} s")
        walls: dict[str, list[float]] = {k: [] for k in tools}
        cpus: dict[str, list[float]] = {k: [] for k in tools}
        results: dict[str, dict] = {}
        order = list(tools)
        for r in range(args.rounds):
            for name in (order if r % 2 == 0 else order[::-1]):
                wall, cpu, results[name] = run_command(tools[name], paths, args.workers, Path(tmp) / "out.json")
                walls[name].append(wall)
                cpus[name].append(cpu)
                print(f"round {r + 1}/{args.rounds} {name}: {wall:.2f} s wall, {cpu:.2f} s CPU", flush=True)
    ref = results["panopticapi pq_compute"]
    ref_wall = statistics.median(walls["panopticapi pq_compute"])
    ref_cpu = statistics.median(cpus["hotcoco pq_compute"]) if "hotcoco pq_compute" in cpus else float("nan")
    rows = []
    for name in tools:
        wall, cpu = statistics.median(walls[name]), statistics.median(cpus[name])
        scored = "All" in results[name]
        diff = max(abs(results[name][k] - ref[k]) for k in ref) if scored else float("nan")
        rows.append({"tool": name, "wall_s": wall, "cpu_s": cpu, "images_per_s": args.images / wall,
                     "wall_to_panopticapi": wall / ref_wall, "cpu_to_hotcoco": cpu / ref_cpu,
                     "max_abs_pq_difference": diff, "PQ_all": results[name].get("All")})
    print(f"\n{args.images} images {h}x{w}, {args.workers} worker processes, median of {args.rounds} rounds")
    print(f"{'tool':28s} {'wall s':>7s} {'CPU s':>7s} {'img/s':>7s} {'wall × panopticapi':>19s} "
          f"{'CPU × hotcoco':>14s} {'max |ΔPQ|':>10s}")
    for r in rows:
        print(f"{r['tool']:28s} {r['wall_s']:7.2f} {r['cpu_s']:7.2f} {r['images_per_s']:7.1f} "
              f"{r['wall_to_panopticapi']:19.3f} {r['cpu_to_hotcoco']:14.3f} {r['max_abs_pq_difference']:10.2e}")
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
