#!/usr/bin/env python
"""The passes of a paper-tables row, with and without reusing the network's outputs.

    python benchmarks/bench_eval_passes.py [--model shapes_ow/hyp2former_mnv2] [--dataset shapes_ow_val_open_tune]
        [--images 100] [--json PATH]

One process, one model: the tuning sweeps of ``hyp2former.experiments.tuning`` (6 closed passes)
and its K sweep (5 hierarchy passes) over the first ``--images`` images of a split, first
with ``reuse_forward=False`` (every pass runs the network), then with the default reuse (the
network runs in the first pass only). Prints the seconds of each pass and the ratio of the
totals, and checks that every pass's metrics are the same both ways.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(REPO)]

from benchmarks_common import help_first


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="shapes_ow/hyp2former_mnv2")
    ap.add_argument("--dataset", default="shapes_ow_val_open_tune")
    ap.add_argument("--images", type=int, default=100)
    ap.add_argument("--json", default="")
    return ap


help_first(parser)  # --help answers here, before the heavy imports below

from benchmarks_common import write_json
from hyp2former.experiments.tuning import THRESHOLD_GRID, TOP_K_GRID  # (the sweeps this times)


def main() -> int:
    args = parser().parse_args()
    import logging

    from detectron2.data import DatasetCatalog
    from detectron2.utils.logger import setup_logger

    import hyp2former  # noqa: F401  (registers the datasets)
    from hyp2former.experiments import protocol as owp

    setup_logger(name="hyp2former")
    logging.getLogger("detectron2").setLevel(logging.WARNING)
    sub = f"{args.dataset}_first{args.images}"
    if sub not in DatasetCatalog.list():
        from detectron2.data import MetadataCatalog

        DatasetCatalog.register(sub, lambda: DatasetCatalog.get(args.dataset)[: args.images])
        MetadataCatalog.get(sub).set(**{k: v for k, v in MetadataCatalog.get(args.dataset).as_dict().items()
                                        if k != "name"})
    passes = [("closed", {"object_threshold": t}) for t in THRESHOLD_GRID] + \
             [("hierarchy", {"top_k": k, "object_threshold": 0.3}) for k in TOP_K_GRID]
    rows, metrics = [], {}
    for reuse in (False, True):
        owp.clear_memo()
        for mode, kw in passes:
            start = time.perf_counter()
            r = owp.evaluate(args.model, mode, sub, reuse_forward=reuse, **kw)
            seconds = time.perf_counter() - start
            key = f"{mode} {json.dumps(kw, sort_keys=True)}"
            if reuse:
                assert json.dumps(r["metrics"], sort_keys=True) == metrics[key], f"metrics differ: {key}"
            else:
                metrics[key] = json.dumps(r["metrics"], sort_keys=True)
            rows.append({"reuse_forward": reuse, "pass": key, "seconds": round(seconds, 2),
                         "forward_reused": r["forward_reused"]})
    total = {reuse: sum(r["seconds"] for r in rows if r["reuse_forward"] == reuse) for reuse in (False, True)}
    print(f"\n{args.model} on {sub} ({args.images} images), {len(passes)} passes\n")
    print("| pass | every pass runs the network (s) | network reused (s) |\n|---|---|---|")
    for a, b in zip(rows[: len(passes)], rows[len(passes):]):
        print(f"| {a['pass']} | {a['seconds']:.2f} | {b['seconds']:.2f}{'' if b['forward_reused'] else ' (runs it)'} |")
    print(f"| **total** | {total[False]:.1f} | {total[True]:.1f} |\n")
    print(f"ratio reused / not reused: {total[True] / total[False]:.3f} (same metrics in every pass)")
    write_json(args.json, {"model": args.model, "dataset": sub, "passes": rows,
                           "total_s": {"not_reused": total[False], "reused": total[True]},
                           "ratio": total[True] / total[False]})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
