#!/usr/bin/env python
"""Throughput of the shapes recipe on CPU, side by side in one run.

    python benchmarks/bench_throughput.py [--iters 20] [--images 40] [--json output/bench/throughput.json]

* training images/s (detectron2's time per iteration of the loop, start-up excluded) with 1
  process and with 2 processes (gloo, ``hyp2former.engine.launch``),
  the same global batch (8) and the same number of iterations; scaling efficiency =
  (images/s with 2) / (2 × images/s with 1), each process with 1 thread, and the 1-process run
  also with 2 threads (the fair single-process baseline on 2 cores);
* inference images/s of the zoo recipe (random weights) at batch 1 and batch 4 on 128 px images;
* peak resident memory of each (``ru_maxrss`` of the process and its children).

Each training case runs in its own subprocess (``tests/train_worker.py`` on a small generated
copy of ``shapes_ow``, 64 px, Q = 20), so their peak memories are separate.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))


def _train_case(root: Path, out: Path, iters: int, processes: int, threads: int) -> dict:
    code = f"""
import resource, sys, time
sys.argv = ["train_worker.py", {str(root)!r}, {str(out)!r}, {str(iters)!r}, "--processes", "{processes}",
            "MODEL.MASK_FORMER.NUM_OBJECT_QUERIES", "20", "SOLVER.IMS_PER_BATCH", "8", "INPUT.IMAGE_SIZE", "64"]
import runpy
t = time.perf_counter()
try:
    runpy.run_path({str(REPO / 'tests' / 'train_worker.py')!r}, run_name="__main__")  # the script, as a command
except SystemExit as e:
    if e.code:
        raise
print("SECONDS", time.perf_counter() - t)
r = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
print("MAXRSS_KB", r)
"""
    env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
    r = subprocess.run([sys.executable, "-W", "ignore", "-c", code], cwd=REPO, env=env, capture_output=True, text=True)
    if r.returncode:
        raise RuntimeError(r.stderr[-3000:])
    vals = dict(line.split() for line in r.stdout.splitlines() if line.startswith(("SECONDS", "MAXRSS_KB")))
    # detectron2's own figure: time per iteration of the training loop, start-up excluded.
    speed = re.findall(r"Overall training speed: (\d+) iterations in \S+ \(([\d.]+) s / it\)",
                       r.stdout + r.stderr)
    s_per_it = float(speed[-1][1])
    return {"processes": processes, "threads_per_process": threads, "iterations": iters, "global_batch": 8,
            "s_per_iter": s_per_it, "images_per_s": round(8 / s_per_it, 2),
            "wall_s_with_startup": round(float(vals["SECONDS"]), 1),
            "peak_rss_mb": round(int(vals["MAXRSS_KB"]) / 1024, 1)}


def _inference_case(batch: int, images: int) -> dict:
    import torch
    from detectron2.modeling import build_model

    import hyp2former

    cfg = hyp2former.load_config(str(REPO / "configs/shapes_ow/hyp2former_mnv2.yaml"),
                                 ["MODEL.MOBILENET_V2.PRETRAINED", "", "MODEL.HYP2FORMER.MINING.MODE", "hierarchy",
                                  "DATASETS.TRAIN", "('shapes_ow_train',)"])
    model = build_model(cfg).eval()
    g = torch.Generator().manual_seed(0)
    data = [{"image": torch.randint(0, 255, (3, 128, 128), dtype=torch.uint8, generator=g)} for _ in range(images)]
    with torch.inference_mode():
        model(data[:batch])
        start = time.perf_counter()
        for i in range(0, images, batch):
            model(data[i:i + batch])
        seconds = time.perf_counter() - start
    return {"batch": batch, "images": images, "images_per_s": round(images / seconds, 2),
            "threads": torch.get_num_threads(),
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iters", type=int, default=20)
    ap.add_argument("--images", type=int, default=40)
    ap.add_argument("--json", default="")
    args = ap.parse_args()
    from detectron2.data import DatasetCatalog

    from hyp2former.data import register_shapes_ow
    from hyp2former.testing import TINY_PREFIX, TINY_SPEC  # the copy tests/train_worker.py trains on

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "data"
        register_shapes_ow(TINY_PREFIX, root=root, spec=TINY_SPEC)
        DatasetCatalog.get(f"{TINY_PREFIX}_train")
        train = [_train_case(root, Path(tmp) / f"p{p}t{t}", args.iters, p, t) for p, t in ((1, 1), (2, 1), (1, 2))]
    one, two = train[0], train[1]
    eff = two["images_per_s"] / (2 * one["images_per_s"])
    infer = [_inference_case(b, args.images) for b in (1, 4)]
    print(f"{'training':34s} {'img/s':>8s} {'peak RSS MB':>12s}")
    for t in train:
        print(f"{t['processes']} process(es) x {t['threads_per_process']} thread(s){'':14s} "
              f"{t['images_per_s']:8.2f} {t['peak_rss_mb']:12.1f}")
    print(f"scaling efficiency 2 processes vs 1 (1 thread each): {eff:.2f}")
    print(f"{'inference (128 px, hierarchy mining)':34s} {'img/s':>8s} {'peak RSS MB':>12s}")
    for r in infer:
        print(f"batch {r['batch']}{'':28s} {r['images_per_s']:8.2f} {r['peak_rss_mb']:12.1f}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"training": train, "scaling_efficiency": eff, "inference": infer},
                                              indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
