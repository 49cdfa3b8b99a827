#!/usr/bin/env python
"""OpenMP's wait policy on a shared CPU: each workload idle and beside a two-thread job, with the
default policy and with ``OMP_WAIT_POLICY=PASSIVE``, side by side in one run.

    python benchmarks/bench_threads.py [--workloads train,predictor,demo] [--reps 1] [--json FILE]

Workloads (each a fresh process, so the policy is read when torch loads):

* ``train``: ``tools/train_net.py`` on the shapes_ow MobileNetV2 recipe (batch 8, 128 px), 8
  iterations on the 32 images of ``shapes_ow_first32_val_closed`` (a short start-up, the same
  step); the median of detectron2's per-iteration ``time`` after the first 2 (s/it).
* ``predictor``: ``hyp2former.predictor.Predictor`` (``DefaultPredictor``) in a user script on the
  zoo model, 6 shapes_ow images; median s/image after one warm-up.
* ``demo``: ``tools/demo.py`` on the zoo model over 4 images; wall seconds of the whole command.
* ``runtime``: ``python -m hyp2former_runtime`` on the zoo model's TorchScript export (made once
  by ``tools/export_model.py --format torchscript``, not timed) over 8 images; wall seconds of the
  whole command.

The other job: a second process multiplying 800 x 800 matrices on 2 torch threads with the
default policy (what a colleague's job looks like). Prints a table and the ratio default ÷ passive.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
BUSY = "import torch\ntorch.set_num_threads(2)\na = torch.randn(800, 800)\nwhile True:\n    a @ a\n"
PREDICT = """
import json, statistics, sys, time
import hyp2former, numpy as np
from detectron2.data import DatasetCatalog
from hyp2former.predictor import Predictor
from hyp2former.data.dataset_mappers.dataset_mapper import read_image_checked
cfg = hyp2former.load_config("zoo://shapes_ow/hyp2former_mnv2", ["MODEL.DEVICE", "cpu"])
p = Predictor(cfg)
recs = DatasetCatalog.get("shapes_ow_first32_val_open")[:7]
times = []
for r in recs:
    img = read_image_checked(r["file_name"], "BGR")
    t = time.perf_counter(); p(img); times.append(time.perf_counter() - t)
print(json.dumps({"value": statistics.median(times[1:])}))
"""


def _env(policy: str) -> dict:
    """``default``: libgomp's own policy. The tools set PASSIVE when the variable is unset
    (tools/thread_policy.py), so it is set, to a value libgomp does not take (it then keeps its
    default, after one notice on stderr)."""
    env = dict(os.environ)
    env["OMP_WAIT_POLICY"] = "" if policy == "default" else policy
    return env


def _images(folder: Path, n: int) -> Path:
    """``folder`` with the first ``n`` images of ``shapes_ow_first32_val_open`` (copied once)."""
    if not folder.is_dir():
        folder.mkdir()
        src = sorted((Path(os.environ.get("DETECTRON2_DATASETS", REPO / "datasets")) / "shapes_ow_first32" / "images" /
                      "val_open").glob("*.png"))[:n]
        for p in src:
            (folder / p.name).write_bytes(p.read_bytes())
    return folder


def run_workload(name: str, policy: str, work: Path) -> float:
    env = _env(policy)
    py = sys.executable
    if name == "train":
        out = work / f"train_{policy}_{time.time_ns()}"
        cmd = [py, "-W", "ignore", "tools/train_net.py", "--config-file", "configs/shapes_ow/hyp2former_mnv2.yaml",
               "SOLVER.MAX_ITER", "8", "SOLVER.CHECKPOINT_PERIOD", "100000", "DATASETS.TEST", "()",
               "DATASETS.TRAIN", '("shapes_ow_first32_val_closed",)',  # a small set: the same step, a short start
               "DATALOADER.NUM_WORKERS", "0", "OUTPUT_DIR", str(out)]
        subprocess.run(cmd, cwd=REPO, env=env, check=True, capture_output=True)
        rows = [json.loads(ln) for ln in (out / "metrics.json").read_text().splitlines() if ln.strip()]
        times = [r["time"] for r in rows if "time" in r and r.get("iteration", 0) >= 2]
        return statistics.median(times)
    if name == "predictor":
        r = subprocess.run([py, "-W", "ignore", "-c", PREDICT], cwd=REPO, env=env, check=True, capture_output=True,
                           text=True)
        return json.loads(r.stdout.strip().splitlines()[-1])["value"]
    if name == "demo":
        images = _images(work / "demo_in", 4)
        start = time.perf_counter()
        subprocess.run([py, "-W", "ignore", "tools/demo.py", "--config-file", "zoo://shapes_ow/hyp2former_mnv2",
                        "--input", str(images), "--output", str(work / "demo_out")], cwd=REPO, env=env, check=True,
                       capture_output=True)
        return time.perf_counter() - start
    if name == "runtime":
        images, export = _images(work / "runtime_in", 8), work / "export_torchscript"
        if not export.is_dir():
            subprocess.run([py, "-W", "ignore", "tools/export_model.py", "--config-file",
                            "zoo://shapes_ow/hyp2former_mnv2", "--format", "torchscript", "--output", str(export)],
                           cwd=REPO, check=True, capture_output=True)
        start = time.perf_counter()
        subprocess.run([py, "-W", "ignore", "-m", "hyp2former_runtime", str(export), str(images), "--output",
                        str(work / "runtime_out")], cwd=REPO, env=env, check=True, capture_output=True)
        return time.perf_counter() - start
    raise ValueError(f"unknown workload {name!r}")


UNITS = {"train": "s/it", "predictor": "s/image", "demo": "s (4 images, whole command)",
         "runtime": "s (8 images, whole command)"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workloads", default="train,predictor,demo,runtime")
    ap.add_argument("--reps", type=int, default=1, help="repetitions of each cell (the median is shown)")
    ap.add_argument("--json", default="")
    args = ap.parse_args(argv)
    from detectron2.data import DatasetCatalog

    import hyp2former  # noqa: F401  (registers shapes_ow_first32 and renders it once, before timing)

    DatasetCatalog.get("shapes_ow_first32_val_open")
    results: dict = {}
    cells = [(w, load, pol) for w in args.workloads.split(",") for load in ("idle", "beside a 2-thread job")
             for pol in ("default", "PASSIVE")]
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for i, (w, load, pol) in enumerate(cells):
            busy = subprocess.Popen([sys.executable, "-c", BUSY], env=_env("default")) if load != "idle" else None
            stop = threading.Event()
            cell_start = time.perf_counter()

            def beat(label=f"{w}, {load}, {pol}", t0=cell_start, stop=stop):
                while not stop.wait(10):
                    print(f"  ... {label}: {time.perf_counter() - t0:.0f} s", flush=True)

            threading.Thread(target=beat, daemon=True).start()
            try:
                if busy is not None:
                    time.sleep(2)
                values = [run_workload(w, pol, Path(tmp)) for _ in range(args.reps)]
            finally:
                stop.set()
                if busy is not None:
                    busy.kill()
                    busy.wait()
            results.setdefault(w, {}).setdefault(load, {})[pol] = statistics.median(values)
            done = time.perf_counter() - start
            print(f"[{i + 1}/{len(cells)}] {w}, {load}, {pol}: {results[w][load][pol]:.3f} "
                  f"({done:.0f} s, ETA {done / (i + 1) * (len(cells) - i - 1):.0f} s)", flush=True)
    print("\n| workload | unit | load | default | PASSIVE | default ÷ PASSIVE |")
    print("|---|---|---|---:|---:|---:|")
    for w, by_load in results.items():
        for load, v in by_load.items():
            print(f"| {w} | {UNITS[w]} | {load} | {v['default']:.3f} | {v['PASSIVE']:.3f} | "
                  f"{v['default'] / v['PASSIVE']:.2f} |")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"results": results, "units": UNITS, "cpus": os.cpu_count()}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
