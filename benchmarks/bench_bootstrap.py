#!/usr/bin/env python
"""The evaluator's bootstrap: seconds for B resamples of an N-image report (percentile intervals of
every total, and the paired intervals of two reports of the same images).

    python benchmarks/bench_bootstrap.py [--images 1000] [--resamples 1000] [--categories 134]
        [--reps 5] [--json PATH]

The report is synthetic with COCO's shape: ``--categories`` classes (80 things, the rest stuff,
one of the things the ``unknown`` category, both kinds of unknown), about 20 categories present
per image with Poisson TP / FP / FN counts, as the evaluator's ``per_image`` block stores them.
Prints the median of ``--reps`` runs of each variant, and the resamples per second.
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
    ap.add_argument("--images", type=int, default=1000)
    ap.add_argument("--resamples", type=int, default=1000)
    ap.add_argument("--categories", type=int, default=134)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--json", default="")
    return ap


help_first(parser)  # --help answers here, before the heavy imports below

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(REPO)]

from benchmarks_common import write_json
from hyp2former_eval.bootstrap import ImageStats, intervals, paired


def synthetic_block(images: int, categories: int, seed: int) -> dict:
    """A ``per_image`` block of ``images`` images over ``categories`` classes (class 0 unknown)."""
    rng = np.random.default_rng(seed)
    cats = list(range(1, categories + 1))
    things, stuff, unknown = cats[1:80], cats[80:], cats[0]
    rows, kinds = [], {"within": [], "outside": []}
    for i in range(images):
        for c in rng.choice(categories, size=20, replace=False):
            tp, fp, fn = rng.poisson(1.5), rng.poisson(0.6), rng.poisson(0.7)
            if tp + fp + fn:
                rows.append([i, int(c), int(tp), int(fp), int(fn), float(tp * rng.uniform(0.6, 0.95))])
        for k in kinds:
            tp, fp, fn = rng.poisson(0.4), rng.poisson(0.3), rng.poisson(0.5)
            if tp + fp + fn:
                kinds[k].append([i, int(tp), int(fp), int(fn), float(tp * rng.uniform(0.6, 0.9))])
    image = {"source": "image"}
    groups = {"known": {**image, "category_ids": things + stuff}, "known_th": {**image, "category_ids": things},
              "known_st": {**image, "category_ids": stuff}, "unk": {**image, "category_ids": [unknown]},
              "all": {**image, "category_ids": cats}, "things": {**image, "category_ids": [unknown] + things},
              "stuff": {**image, "category_ids": stuff},
              "unk_within": {"source": "within", "category_ids": [unknown]},
              "unk_outside": {"source": "outside", "category_ids": [unknown]}}
    return {"image_ids": list(range(images)), "category_ids": cats, "groups": groups, "stats": rows,
            "kind_stats": kinds}


def main() -> int:
    args = parser().parse_args()
    import torch  # only for the hardware line: the bootstrap itself is numpy

    a = ImageStats.from_report(synthetic_block(args.images, args.categories, 0))
    b = ImageStats.from_report(synthetic_block(args.images, args.categories, 1))
    variants = {"intervals (one report)": lambda s: intervals(a, args.resamples, seed=s),
                "paired (two reports)": lambda s: paired(a, b, args.resamples, seed=s)}
    rows = {}
    for name, fn in variants.items():
        times = []
        for rep in range(args.reps):
            start = time.perf_counter()
            fn(rep)
            times.append(time.perf_counter() - start)
        rows[name] = statistics.median(times)
    print(f"{args.resamples} resamples of {args.images} images, {args.categories} categories; median of "
          f"{args.reps}; torch {torch.__version__}, {torch.get_num_threads()} threads (numpy BLAS)")
    print(f"{'variant':28s} {'seconds':>8s} {'resamples/s':>12s}")
    for name, sec in rows.items():
        print(f"{name:28s} {sec:8.3f} {args.resamples / sec:12.0f}")
    if args.json:
        write_json(args.json, {"images": args.images, "resamples": args.resamples, "categories": args.categories,
                               "reps": args.reps, "median_s": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
