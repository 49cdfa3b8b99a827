#!/usr/bin/env python
"""ONNX Runtime's options on the exported R50 network against eager PyTorch, and where its time goes.

    python benchmarks/bench_onnx_options.py [--reps 5] [--size 512x1024] [--json PATH]

The R50 network (``configs/coco/hyp2former_R50_ow.yaml``, 133 classes, 100 queries, random
weights) is exported once (``hyp2former.export``); then eager PyTorch and ONNX Runtime sessions
with each variant of the session options run the same input, interleaved round by round (one
call each per round, after one warm-up round), medians over ``--reps`` rounds:

* graph optimisation ``all`` (ONNX Runtime's default, with the NCHWc layout transformation on
  x86), ``extended`` (no layout change), ``basic``;
* intra-op threads: ONNX Runtime's default (one per core), 2, 1;
* ``parallel`` execution (inter-op threads 2) against the default sequential;
* memory pattern planning off.

Then one profiled run of the default session: the share of its time per ONNX operator type
(ONNX Runtime's ``enable_profiling`` trace) beside the share per aten operator of eager
PyTorch (``torch.profiler``), to show where the exported graph loses.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from benchmarks_common import help_first


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--size", default="512x1024")
    ap.add_argument("--json", default="")
    return ap


help_first(parser)  # --help answers here, before the heavy imports below

import numpy as np
import torch

REPO = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(REPO)]

from bench_export import build

from benchmarks_common import write_json
from hyp2former.export import export_model
from hyp2former.export.modules import ExportableNetwork


def session(path: Path, level: str = "all", threads: int | None = None, parallel: bool = False,
            mem_pattern: bool = True, profile: str | None = None):
    import onnxruntime as ort

    o = ort.SessionOptions()
    o.graph_optimization_level = {"all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
                                  "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
                                  "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC}[level]
    if threads is not None:
        o.intra_op_num_threads = threads
    if parallel:
        o.execution_mode = ort.ExecutionMode.ORT_PARALLEL
        o.inter_op_num_threads = 2
    o.enable_mem_pattern = mem_pattern
    if profile:
        o.enable_profiling = True
        o.profile_file_prefix = profile
    return ort.InferenceSession(str(path), o, providers=["CPUExecutionProvider"])


def main() -> int:
    args = parser().parse_args()
    hw = tuple(int(v) for v in args.size.split("x"))
    cfg, model, meta, _ = build("r50_512x1024")
    net = ExportableNetwork(model).eval()
    x = torch.randn((1, 3, *hw), generator=torch.Generator().manual_seed(0))
    xn = x.numpy()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        spec = export_model(model, cfg, meta, Path(tmp) / "onnx", "onnx", sizes=[hw])
        print(f"[bench] exported the R50 network in {time.perf_counter() - t0:.0f} s", flush=True)
        path = Path(tmp) / "onnx" / spec["files"]["network"]
        variants = {"all (default)": {}, "extended": {"level": "extended"}, "basic": {"level": "basic"},
                    "all, 2 threads": {"threads": 2}, "all, 1 thread": {"threads": 1},
                    "all, parallel": {"parallel": True}, "all, no memory pattern": {"mem_pattern": False}}
        sessions = {k: session(path, **v) for k, v in variants.items()}
        name = sessions["all (default)"].get_inputs()[0].name
        engines = {"eager": lambda: net(x), **{k: (lambda s=s: s.run(None, {name: xn})) for k, s in sessions.items()}}
        times: dict[str, list[float]] = defaultdict(list)
        with torch.inference_mode():
            for r in range(args.reps + 1):
                order = list(engines) if r % 2 == 0 else list(engines)[::-1]  # ABBA over the variants
                for k in order:
                    t0 = time.perf_counter()
                    engines[k]()
                    if r:
                        times[k].append(time.perf_counter() - t0)
            med = {k: statistics.median(v) for k, v in times.items()}
            # where the time goes: one profiled run each
            prof_sess = session(path, profile=str(Path(tmp) / "ort"))
            prof_sess.run(None, {name: xn})
            prof_sess.run(None, {name: xn})
            trace = json.loads(Path(prof_sess.end_profiling()).read_text())
            from torch.profiler import ProfilerActivity, profile

            net(x)
            with profile(activities=[ProfilerActivity.CPU]) as prof:
                net(x)
    ort_ops: dict[str, float] = defaultdict(float)
    runs = [e for e in trace if e.get("cat") == "Node" and e["name"].endswith("_kernel_time")]
    for e in runs[len(runs) // 2:]:  # the second run
        ort_ops[e["args"].get("op_name", "?")] += e["dur"] / 1e3
    eager_ops = {e.key: e.self_cpu_time_total / 1e3 for e in prof.key_averages()}
    print(f"R50 network {hw[0]}x{hw[1]}, torch {torch.__version__}, {torch.get_num_threads()} threads; medians of "
          f"{args.reps} rounds")
    print(f"{'engine':<26} {'seconds':>8} {'/ eager':>8}")
    for k, v in med.items():
        print(f"{k:<26} {v:>8.3f} {v / med['eager']:>8.3f}")
    top = sorted(ort_ops.items(), key=lambda kv: -kv[1])[:10]
    total = sum(ort_ops.values())
    print("\nONNX Runtime (default options), time per operator type: "
          + ", ".join(f"{k} {v:.0f} ms ({100 * v / total:.0f} %)" for k, v in top))
    etop = sorted(eager_ops.items(), key=lambda kv: -kv[1])[:10]
    etotal = sum(eager_ops.values())
    print("eager PyTorch, self time per aten operator: "
          + ", ".join(f"{k} {v:.0f} ms ({100 * v / etotal:.0f} %)" for k, v in etop))
    write_json(args.json, {"size": list(hw), "reps": args.reps, "median_s": med,
                           "ratio_to_eager": {k: v / med["eager"] for k, v in med.items()},
                           "ort_op_ms": dict(top), "eager_op_ms": dict(etop), "numpy": np.__version__})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
