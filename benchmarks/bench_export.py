#!/usr/bin/env python
"""Exported network speed: eager PyTorch vs TorchScript vs ONNX Runtime, side by side.

    python benchmarks/bench_export.py [--threads 2] [--reps 7] [--cases zoo_128,r50_512x1024] [--compile]
                                      [--json PATH]

For each case the network (:class:`hyp2former.export.ExportableNetwork`: normalised padded
image -> per-query outputs) is exported to both formats in a temporary folder, then the three
engines run the same input in ABBA order (eager, TorchScript, ONNX Runtime, then the reverse),
``--reps`` rounds after three warm-up rounds, each engine's time in a round the median of a
block of calls (10 for the small model, 1 for R50); the table shows each engine's median over
the rounds and its ratio to eager. ``--threads`` sets torch's threads and ONNX Runtime's intra-op threads (default: each
engine's own default). ``--compile`` adds a fourth engine, the same network under
``torch.compile`` (CPU inductor, as ``MODEL.COMPILE True`` compiles the backbone and head): its
first call, the compilation, is timed apart and printed. Cases:

* ``zoo_128``: the zoo model ``shapes_ow/hyp2former_mnv2`` at 128 x 128, and its whole
  runtime (NumPy preparation, network, post-processing with the mining) beside
  ``DefaultPredictor`` on a real ``val_open`` image;
* ``r50_512x1024``: ``configs/coco/hyp2former_R50_ow.yaml`` (133 classes, 100 queries, random
  weights: no trained R50 exists here) at 512 x 1024, the network only.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from benchmarks_common import help_first

CASES = {
    "zoo_128": ("zoo://shapes_ow/hyp2former_mnv2", (128, 128)),
    "r50_512x1024": ("configs/coco/hyp2former_R50_ow.yaml", (512, 1024)),
}


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=None, help="torch and ONNX Runtime threads (default: theirs)")
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--compile", action="store_true", help="also time the network under torch.compile")
    ap.add_argument("--json", default="")
    return ap


help_first(parser)  # --help answers here, before the heavy imports below

import torch
from detectron2.data import MetadataCatalog
from detectron2.modeling import build_model

import hyp2former
from benchmarks_common import register_coco133, write_json
from hyp2former.export import ExportableNetwork, export_model
from hyp2former_runtime.backends import load_backend

REPO = Path(__file__).resolve().parent.parent
BLOCK = {"zoo_128": 10, "r50_512x1024": 1}  # calls per timed block


def build(case: str):
    cfg_file, hw = CASES[case]
    opts = ["MODEL.DEVICE", "cpu"]
    if case.startswith("r50"):
        opts += ["MODEL.WEIGHTS", "", "MODEL.SEM_SEG_HEAD.NUM_CLASSES", "133", "MODEL.HYP2FORMER.HIERARCHY",
                 "coco_panoptic_h4.yaml", "DATASETS.TRAIN", f"('{register_coco133()}',)", "DATASETS.TEST", "()",
                 "MODEL.HYP2FORMER.MINING.MODE", "closed", "INPUT.MIN_SIZE_TEST", str(hw[0]),
                 "INPUT.MAX_SIZE_TEST", str(hw[1])]
    cfg = hyp2former.load_config(cfg_file if cfg_file.startswith("zoo://") else str(REPO / cfg_file), opts)
    torch.manual_seed(0)
    model = build_model(cfg).eval()
    hyp2former.model_zoo.load_checkpoint(model, cfg.MODEL.WEIGHTS)
    meta = MetadataCatalog.get(cfg.DATASETS.TEST[0] if cfg.DATASETS.TEST else cfg.DATASETS.TRAIN[0])
    return cfg, model, meta, hw


def abba(engines: dict, reps: int, block: int, warmup: int = 3) -> dict[str, list[float]]:
    """``reps`` rounds (after ``warmup`` rounds: TorchScript optimises its graph in its first
    calls) of every engine in ABBA order; each engine's time in a round is the median of
    ``block`` back-to-back calls. Returns per engine its per-round times."""
    names = list(engines)
    times: dict[str, list[float]] = {n: [] for n in names}
    for i in range(warmup + reps):
        got = {}
        for n in names if i % 2 == 0 else names[::-1]:
            calls = []
            for _ in range(block):
                t0 = time.perf_counter()
                engines[n]()
                calls.append(time.perf_counter() - t0)
            got[n] = statistics.median(calls)
            if i >= warmup:
                times[n].append(got[n])
        tag = "warm-up" if i < warmup else f"round {i - warmup + 1}/{reps}"
        print(f"[bench] {tag}: " + ", ".join(f"{n} {got[n]:.4f} s" for n in names), flush=True)
    return times


def run_case(case: str, reps: int, threads: int | None, compiled: bool = False) -> list[dict]:
    cfg, model, meta, hw = build(case)
    net = ExportableNetwork(model).eval()
    x = torch.randn((1, 3, *hw), generator=torch.Generator().manual_seed(0))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        backends = {}
        for fmt in ("torchscript", "onnx"):
            t0 = time.perf_counter()
            spec = export_model(model, cfg, meta, Path(tmp) / fmt, fmt, sizes=[hw])
            print(f"[bench] {case}: exported {fmt} in {time.perf_counter() - t0:.0f} s", flush=True)
            backends[fmt] = load_backend(Path(tmp) / fmt, spec, threads=threads)
        xn = x.numpy()
        with torch.inference_mode():
            engines = {
                "eager": lambda: net(x),
                "torchscript": lambda: backends["torchscript"].network(xn),
                "onnxruntime": lambda: backends["onnx"].network(xn),
            }
            compile_s = None
            if compiled:
                fast = torch.compile(net)
                t0 = time.perf_counter()
                fast(x)
                compile_s = time.perf_counter() - t0
                print(f"[bench] {case}: torch.compile's first call (compilation) {compile_s:.0f} s", flush=True)
                engines["compiled"] = lambda: fast(x)
            times = abba(engines, reps, BLOCK[case])
        rows.append(_row(case, "network", hw, times) | ({"compile_s": compile_s} if compiled else {}))
        if case == "zoo_128":
            rows.append(_row(case, "image -> panoptic", hw, _end_to_end(cfg, Path(tmp) / "onnx", reps, threads)))
    return rows


def _end_to_end(cfg, folder: Path, reps: int, threads: int | None) -> dict[str, list[float]]:
    import cv2
    from detectron2.data import DatasetCatalog
    from detectron2.engine import DefaultPredictor

    from hyp2former_runtime import PanopticRuntime

    image = cv2.imread(DatasetCatalog.get("shapes_ow_val_open")[0]["file_name"])
    predictor = DefaultPredictor(cfg)
    runtime = PanopticRuntime(folder, threads=threads)
    return abba({"eager": lambda: predictor(image), "onnxruntime": lambda: runtime(image)}, reps, BLOCK["zoo_128"])


def _row(case: str, part: str, hw, times: dict[str, list[float]]) -> dict:
    med = {n: statistics.median(t) for n, t in times.items()}
    return {"case": case, "part": part, "size": list(hw), "median_s": med,
            "ratio_to_eager": {n: med[n] / med["eager"] for n in med}, "reps": len(times["eager"])}


def main() -> None:
    args = parser().parse_args()
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    rows = []
    for case in args.cases.split(","):
        rows += run_case(case, args.reps, args.threads, args.compile)
    import onnxruntime

    print(f"threads: {torch.get_num_threads()} (ONNX Runtime: {args.threads or 'its default'}), torch "
          f"{torch.__version__}, onnxruntime {onnxruntime.__version__}; medians of {args.reps} ABBA rounds")
    labels = {"eager": "eager", "torchscript": "TorchScript", "onnxruntime": "ORT", "compiled": "compiled"}
    order = [n for n in labels if any(n in r["median_s"] for r in rows)]
    print(f"{'case':<14} {'part':<18} {'size':>9} " + " ".join(f"{labels[n] + ' s':>14}" for n in order) + " "
          + " ".join(f"{labels[n] + '/eager':>15}" for n in order[1:]))
    for r in rows:
        m, q = r["median_s"], r["ratio_to_eager"]
        cells = " ".join(f"{m[n]:>14.4f}" if n in m else f"{'-':>14}" for n in order)
        ratios = " ".join(f"{q[n]:>15.3f}" if n in q else f"{'-':>15}" for n in order[1:])
        print(f"{r['case']:<14} {r['part']:<18} {r['size'][0]}x{r['size'][1]:<5} {cells} {ratios}")
    for r in rows:
        if r.get("compile_s") is not None:
            print(f"{r['case']}: torch.compile's first call {r['compile_s']:.1f} s")
    write_json(args.json, {"rows": rows, "onnxruntime": onnxruntime.__version__})


if __name__ == "__main__":
    main()
