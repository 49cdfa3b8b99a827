#!/usr/bin/env python
"""The main job (``make demo``): evaluate the shipped model zoo on ``shapes_ow`` v2 and draw it.

    python tools/zoo_eval.py [--output output/demo] [--num-vis 4] [--threads N]
        [--baseline NAME_OR_RUN_DIR] [--hyp2former NAME_OR_RUN_DIR]

``--baseline`` / ``--hyp2former`` default to the two zoo models; either may instead be a
training output folder of ``tools/train_net.py`` (its ``config.yaml`` and ``model_final.pth``),
e.g. to build the same tables for your own runs. Every setting comes from the model's config:
a zoo config holds the object threshold, mining mode and K chosen for it on ``val_open_tune``
(:mod:`hyp2former.model_zoo.settings`); the tool sets only each row's mining mode, and the
paper's K (``ceil(Q / 10)``) in the row that names it. Torch threads: torch's default (which
honours ``OMP_NUM_THREADS``) unless ``--threads N``.

1. Generates ``shapes_ow`` under ``$DETECTRON2_DATASETS`` on first use (a line per 10 % of
   each split).
2. Closed world: both models on ``val_closed`` (PQ/SQ/RQ of things, stuff, all; s/image).
3. The paper's Table 5 for ``shapes_ow`` from these weights (``hyp2former.experiments.
   protocol``): (no hierarchy, all_remaining) from the baseline, (hierarchy,
   all_remaining) and (hierarchy, hierarchy mining) from Hyp2Former; unknown PQ/SQ/RQ (all,
   within-taxonomy, out-of-taxonomy), known PQ on ``val_closed`` with mining on and on
   ``val_open``, ΔPQ, AUROC of ``s``, false unknowns on stuff / clutter / known things, and
   unknown recall per held-out class. Beside it, the mean ± sd over the seeds of
   ``docs/paper_tables/tables.json`` (stored metrics of ``make paper-tables``).
4. Pictures: overlays of ``val_open`` images (unknown in red) and one hierarchy-distance tree.

Writes ``summary.json`` and ``summary.md`` (with the pictures) in the output folder. A line per
stage says what is being evaluated, on how many images, and how long it took; inside a stage,
detectron2's inference lines give the images done, the rate and the ETA every 5 s.
"""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path

import hyp2former.quiet  # noqa: F401  (before detectron2: fvcore's import-time notices)

import torch
from detectron2.data import DatasetCatalog
from detectron2.utils.logger import setup_logger

import hyp2former  # noqa: F401  (registers the datasets and the model)
from hyp2former import jsonio, model_zoo
from hyp2former.evaluation.progress import show_inference_progress
from hyp2former.experiments import protocol as owp
from hyp2former.experiments.zoo_report import (
    BASELINE,
    CLOSED,
    HYP2FORMER,
    KEYS,
    OPEN,
    Stages,
    fmt,
    markdown,
    pictures,
    stored_seed_rows,
    table5_rows,
)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--output", default="output/demo")
    ap.add_argument("--num-vis", type=int, default=4)
    ap.add_argument("--baseline", default=BASELINE, help="zoo name or training output folder")
    ap.add_argument("--hyp2former", default=HYP2FORMER, help="zoo name or training output folder")
    ap.add_argument("--threads", type=int, default=0,
                    help="torch threads (default: torch's own, which honours OMP_NUM_THREADS)")
    args = ap.parse_args()
    roles = {"baseline": args.baseline, "hyp2former": args.hyp2former}
    setup_logger(name="hyp2former")
    logging.getLogger("hyp2former").setLevel(logging.WARNING)
    show_inference_progress()
    if args.threads:
        torch.set_num_threads(args.threads)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    missing = [n for n in roles.values() if not Path(n).is_dir() and n not in model_zoo.list_models()]
    if missing:
        raise SystemExit(f"{missing}: neither packaged zoo models ({model_zoo.list_models()}) nor training "
                         "output folders")
    os.environ.setdefault("HYP2FORMER_PROGRESS", "1")
    print("[demo] shapes_ow v2 under $DETECTRON2_DATASETS (generated on first use, ~1 min)", flush=True)
    n_closed, n_open = len(DatasetCatalog.get(CLOSED)), len(DatasetCatalog.get(OPEN))
    table5 = table5_rows(args.hyp2former)
    thresholds = {role: float(owp.model_config(name).MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD)
                  for role, name in roles.items()}
    stages = Stages(2 + 2 * len(table5) + (1 if args.num_vis > 0 else 0))
    summary: dict = {"models": {}, "table5": []}
    closed = {}
    for role, name in roles.items():
        r = stages.run(f"{role} ({name}), closed mode, val_closed", n_closed,
                       lambda name=name: owp.evaluate(name, "closed", CLOSED))
        closed[role] = r
        summary["models"][name] = {"val_closed": {k: r["metrics"][k] for k in KEYS},
                                   "object_mask_threshold": thresholds[role],
                                   "infer_s_per_image": r["s_per_image"],
                                   "train_info": None if Path(name).is_dir() else model_zoo.zoo.train_info(name)}
        print(f"[demo] {name}: val_closed PQ {r['metrics']['PQ']:.1f}, PQ_th {r['metrics']['PQ_th']:.1f}, "
              f"PQ_st {r['metrics']['PQ_st']:.1f}", flush=True)
    for spec in table5:
        name, k = roles[spec["model"]], spec.get("top_k")
        what = f"{spec['model']}, {spec['mining']}{'' if k is None else f' K={k}'}"
        known = stages.run(f"{what}, val_closed", n_closed,
                           lambda n=name, m=spec["mining"], k=k: owp.evaluate(n, m, CLOSED, top_k=k))
        opened = stages.run(f"{what}, val_open", n_open,
                            lambda n=name, m=spec["mining"], k=k: owp.evaluate(n, m, OPEN, top_k=k,
                                                                               diagnostics=True))
        entry = {**spec, "model": name, **owp.row(closed[spec["model"]], known, opened)}
        summary["table5"].append(entry)
        print(f"[demo] Table 5 row ({spec['row']}): PQ_unk {entry['PQ_unk']:.1f}, PQ_known {entry['PQ_known']:.1f}, "
              f"AUROC s {fmt(entry['AUROC_s'])}", flush=True)
    summary["seeds_table5"] = stored_seed_rows()
    first = summary["models"][args.baseline]
    summary["val_closed"] = first["val_closed"]
    summary["infer_s_per_image"] = first["infer_s_per_image"]
    if args.num_vis > 0:
        summary["pictures"] = stages.run("pictures (hyp2former, hierarchy mining, val_open)", args.num_vis,
                                         lambda: pictures(out, args.hyp2former, args.num_vis))
    (out / "summary.json").write_text(jsonio.dumps(summary, indent=2, default=str))
    md = markdown(summary)
    (out / "summary.md").write_text(md)
    print(md.split("## Pictures")[0])
    print(f"[demo] wrote {out / 'summary.json'} and {out / 'summary.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
