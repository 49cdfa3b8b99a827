#!/usr/bin/env python
"""What the road-anomaly view costs: the anomaly map in the post-processing, and SegmentMeIfYouCan's
metrics in the evaluator, each variant beside the same work without it, in one process.

    python benchmarks/bench_anomaly.py [--reps 15] [--zoo-images 32] [--json PATH]

1. ``PostProcessor`` forward (``all_remaining`` mining, 100 queries, 19 known classes, masks
   256 x 512 to a 1024 x 2048 output: a Cityscapes / Lost&Found frame) with
   ``MINING.ANOMALY_MAP`` off, ``segment`` and ``dense``: median seconds and the ratio to off.
2. The zoo model ``shapes_ow/hyp2former_mnv2`` on ``--zoo-images`` val_open images, whole
   inference per image, the three settings interleaved.
3. ``OpenSetAccumulator.add`` on one synthetic 1024 x 2048 frame (a road, five obstacles, a
   prediction with three unknown segments): PQ alone, with the component metrics of the unknown
   segments, and with an anomaly map as well (pixel histograms, the map kept for its
   thresholded components), plus the report's thresholded-map pass per frame.

Variants are interleaved rep by rep; medians are printed with the ratio to the first variant.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from benchmarks_common import help_first


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=15)
    ap.add_argument("--zoo-images", type=int, default=32)
    ap.add_argument("--json", default="")
    return ap


help_first(parser)  # --help answers here, before the heavy imports below

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(REPO)]

import torch

from benchmarks_common import write_json
from hyp2former.modeling.postprocess import PostProcessor
from hyp2former.modeling.postprocess.hooks import AllRemaining
from hyp2former.modeling.postprocess.mining import UnknownMining
from hyp2former_eval.anomaly import AnomalyAccumulator
from hyp2former_eval.open_set import OpenSetAccumulator, OpenSetSpec

KINDS = ("", "segment", "dense")


def _interleaved(variants: dict, reps: int) -> dict[str, float]:
    times: dict[str, list[float]] = {k: [] for k in variants}
    for _ in range(reps):
        for name, fn in variants.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {k: statistics.median(v) for k, v in times.items()}


def _print(title: str, medians: dict[str, float]) -> None:
    base = next(iter(medians.values()))
    print(title)
    print(f"  {'variant':34s} {'median s':>10s} {'x first':>8s}")
    for k, v in medians.items():
        print(f"  {k:34s} {v:10.4f} {v / base:8.3f}")


def postprocess_cost(reps: int) -> dict[str, float]:
    g = torch.Generator().manual_seed(0)
    k, q, h, w = 19, 100, 256, 512
    logits = torch.randn(1, q, k + 1, generator=g) * 3
    yy, xx = torch.meshgrid(torch.arange(h).float(), torch.arange(w).float(), indexing="ij")
    cy, cx, r = torch.rand(q, generator=g) * h, torch.rand(q, generator=g) * w, torch.rand(q, generator=g) * 40 + 4
    masks = ((r[:, None, None] - ((yy - cy[:, None, None]) ** 2 + (xx - cx[:, None, None]) ** 2).sqrt()) * 0.5)[None]
    pps = {kind: PostProcessor(num_classes=k, thing_ids=list(range(11, 19)), object_mask_threshold=0.8,
                               unknown_id=k + 1, mining=UnknownMining(AllRemaining(k + 1)), anomaly_map=kind)
           for kind in KINDS}
    sizes = dict(padded_hw=(4 * h, 4 * w), image_sizes=[(4 * h, 4 * w)], out_sizes=[(4 * h, 4 * w)])

    def run(pp):
        with torch.inference_mode():
            pp(logits, masks, None, **sizes)
    return _interleaved({f"ANOMALY_MAP '{kind}'": (lambda pp=pp: run(pp)) for kind, pp in pps.items()}, reps)


def zoo_cost(reps: int, images: int) -> dict[str, float]:
    import cv2

    from hyp2former import model_zoo
    from hyp2former.predictor import Predictor

    files = sorted((REPO / "datasets/shapes_ow/images/val_open").glob("*.png"))[:images]
    if not files:  # generated on first use
        from detectron2.data import DatasetCatalog

        DatasetCatalog.get("shapes_ow_val_open")
        files = sorted((REPO / "datasets/shapes_ow/images/val_open").glob("*.png"))[:images]
    imgs = [cv2.imread(str(f)) for f in files]
    preds = {}
    for kind in KINDS:
        cfg = model_zoo.get_config("shapes_ow/hyp2former_mnv2")
        cfg.defrost()
        cfg.MODEL.HYP2FORMER.MINING.ANOMALY_MAP = kind
        preds[kind] = Predictor(cfg)

    def run(p):
        for im in imgs:
            p(im)
    med = _interleaved({f"ANOMALY_MAP '{kind}'": (lambda p=p: run(p)) for kind, p in preds.items()}, reps)
    return {k: v / len(imgs) for k, v in med.items()}


def evaluator_cost(reps: int) -> dict[str, float]:
    h, w = 1024, 2048
    rng = np.random.default_rng(0)
    gt = np.zeros((h, w), np.uint32)
    gt[h // 2:, :] = 1  # road
    segs = [{"id": 1, "category_id": 7, "iscrowd": 0}]
    for i in range(5):
        y, x = int(rng.integers(h // 2, h - 80)), int(rng.integers(0, w - 80))
        gt[y:y + 60, x:x + 60] = 10 + i
        segs.append({"id": 10 + i, "category_id": 201, "iscrowd": 0})
    pred = gt.copy()
    pred[pred >= 12] = 1  # three of the five found
    psegs = [{"id": 1, "category_id": 7}, {"id": 10, "category_id": 201}, {"id": 11, "category_id": 201}]
    pred[100:160, 100:160] = 30
    psegs.append({"id": 30, "category_id": 201})
    for s in segs:
        s["area"] = int((gt == s["id"]).sum())
    amap = np.clip(np.isin(gt, [10, 11, 12, 13, 14]) * 0.7 + rng.random((h, w)) * 0.3, 0, 1)
    spec = OpenSetSpec(frozenset({7}), frozenset({7}), 201, {7: "road", 201: "unknown"})

    def pq():
        OpenSetAccumulator(spec).add(gt, segs, pred, psegs)

    def with_segments():
        OpenSetAccumulator(spec, AnomalyAccumulator()).add(gt, segs, pred, psegs)

    def with_map():
        OpenSetAccumulator(spec, AnomalyAccumulator()).add(gt, segs, pred, psegs, anomaly_map=amap)

    full = OpenSetAccumulator(spec, AnomalyAccumulator())
    full.add(gt, segs, pred, psegs, anomaly_map=amap)

    def report_pass():
        full.anomaly._thresholded = None  # the pass itself, not its cached result
        full.anomaly.threshold_components(0.5)

    return _interleaved({"PQ only": pq, "+ components of unknown segments": with_segments,
                         "+ anomaly map (histograms, kept)": with_map,
                         "report: thresholded-map pass": report_pass}, reps)


def main() -> int:
    args = parser().parse_args()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; medians of {args.reps} interleaved reps")
    post = postprocess_cost(args.reps)
    _print("1. PostProcessor forward, 100 queries, masks 256x512 -> 1024x2048 (s per frame)", post)
    zoo = zoo_cost(max(3, args.reps // 5), args.zoo_images)
    _print(f"2. zoo shapes_ow/hyp2former_mnv2, whole inference (s per image, {args.zoo_images} val_open images)", zoo)
    ev = evaluator_cost(args.reps)
    _print("3. evaluator, one 1024x2048 frame (s)", ev)
    write_json(args.json, {"reps": args.reps, "postprocess_s": post, "zoo_per_image_s": zoo, "evaluator_s": ev})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
