#!/usr/bin/env python
"""The segment cap's two routes on real mask sets: which one the cost rule picks, which one is
faster, and the per-unit costs behind ``segment_cap.FULL_PATH_SHARE``.

    python benchmarks/bench_cap_route.py [--reps 5] [--json PATH]

For each case (the cases of ``bench_cost_curves.py``: R50 with random weights, R50 with decisive
masks by construction, the trained zoo model on a mosaic of ``val_open`` images), the competing
queries of hierarchy mining (kept known ones and candidates) are capped by the tile route
(``surviving_queries`` forced to verify: ``max_share=inf``) and by the full route (the
competition at output resolution, masks upsampled band by band), medians of ``--reps``.
Printed: the share of (query, tile) pairs the bounds leave to verify, both times, the route the rule picks at
the shipped ``FULL_PATH_SHARE`` and whether it is the faster one; then the least-squares costs per (query,
tile) of the bounds, per verified pair, and per (query, tile) of the full route, and the
break-even share they give.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from functools import partial
from pathlib import Path

from benchmarks_common import help_first


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--json", default="")
    return ap


help_first(parser)  # --help answers here, before the heavy imports below

import numpy as np
import torch

REPO = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(REPO)]

import bench_cost_curves as curves

from benchmarks_common import write_json
from hyp2former.modeling.postprocess import compete_at_output
from hyp2former.modeling.postprocess import segment_cap as sc

CASES = (("zoo_mnv2", (512, 1024), 20), ("zoo_mnv2", (256, 512), 20), ("zoo_mnv2", (1024, 2048), 20),
         ("r50_coco133_decisive", (512, 1024), 100), ("r50_coco133_decisive", (1024, 1024), 200),
         ("r50_coco133", (512, 512), 100), ("r50_city19", (512, 1024), 100))


def median_s(fn, reps: int) -> float:
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def tile_route(low: torch.Tensor, scores: torch.Tensor, hw: tuple[int, int], stats: dict) -> torch.Tensor:
    return sc.surviving_queries(low, scores, hw, 0.8, stats, max_share=float("inf"))


def full_route(low: torch.Tensor, scores: torch.Tensor, hw: tuple[int, int]) -> torch.Tensor:
    """The competition at output resolution (the cap stage's other route: the masks upsampled
    band by band, :func:`~hyp2former.modeling.postprocess.compete_at_output`)."""
    padded = (4 * low.shape[1], 4 * low.shape[2])
    return compete_at_output(low, scores, 0.8, padded, hw, hw)[2]


def main() -> int:
    args = parser().parse_args()
    rows = []
    for case, (h, w), q in CASES:
        cfg, model = curves.build(case, q, (h, w))
        image = curves.image_of(case, cfg, (h, w))
        with torch.no_grad():
            images = model.preprocess([image])
            out = model.network_outputs(images)
            if case.endswith("decisive"):
                out = curves.decisive(out, int(cfg.MODEL.SEM_SEG_HEAD.NUM_CLASSES))
            known, extra = model.postprocess.select(out["pred_logits"], out["pred_masks"], model.query_distances(out))
            keep = known.keep[0] | extra.keep[0]
            if not bool(keep.any()):  # random weights may keep and mine nothing: every query competes
                keep = torch.ones_like(keep)
            low = out["pred_masks"][0, keep.nonzero().squeeze(1)].float()
            scores = torch.rand(low.shape[0], generator=torch.Generator().manual_seed(0))
            stats: dict = {}
            t_tiles = median_s(partial(tile_route, low, scores, (h, w), stats), args.reps)
            t_full = median_s(partial(full_route, low, scores, (h, w)), args.reps)
        query_tiles = low.shape[0] * -(-h // sc.TILE) * -(-w // sc.TILE)
        share = stats["pairs"] / query_tiles
        picks = "full" if share > sc.FULL_PATH_SHARE else "tiles"
        faster = "full" if t_full < t_tiles else "tiles"
        rows.append({"case": case, "size": f"{h}x{w}", "queries": int(low.shape[0]), "query_tiles": query_tiles,
                     "pairs": stats["pairs"], "share": share, "tiles_ms": 1e3 * t_tiles, "full_ms": 1e3 * t_full,
                     "picks": picks, "faster": faster})
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; FULL_PATH_SHARE {sc.FULL_PATH_SHARE}")
    print(f"{'case':<22} {'size':>10} {'n':>4} {'pair share':>10} {'tiles ms':>9} {'full ms':>9} {'picks':>6} "
          f"{'faster':>6}")
    for r in rows:
        print(f"{r['case']:<22} {r['size']:>10} {r['queries']:>4} {r['share']:>10.3f} {r['tiles_ms']:>9.1f} "
              f"{r['full_ms']:>9.1f} {r['picks']:>6} {r['faster']:>6}")
    # t_tiles = a * query_tiles + b * pairs; t_full = c * query_tiles (microseconds)
    qt = np.array([r["query_tiles"] for r in rows], float)
    pairs = np.array([r["pairs"] for r in rows], float)
    tt = np.array([r["tiles_ms"] for r in rows]) * 1e3
    tf = np.array([r["full_ms"] for r in rows]) * 1e3
    (a, b), *_ = np.linalg.lstsq(np.stack([qt, pairs], 1), tt, rcond=None)
    c = float((qt * tf).sum() / (qt * qt).sum())
    print(f"per (query, tile): bounds {a:.2f} us, full route {c:.2f} us; per verified pair {b:.2f} us; "
          f"break-even share (c - a) / b = {(c - a) / b:.3f}")
    wrong = [r for r in rows if r["picks"] != r["faster"]]
    print(f"the rule picks the slower route in {len(wrong)} of {len(rows)} cases"
          + "".join(f"; {r['case']} {r['size']}: {r['tiles_ms']:.0f} vs {r['full_ms']:.0f} ms" for r in wrong))
    write_json(args.json, {"rows": rows, "cost_us": {"bounds_per_query_tile": a, "per_pair": b,
                                                     "full_per_query_tile": c}, "break_even_share": (c - a) / b,
                           "full_path_share": sc.FULL_PATH_SHARE})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
