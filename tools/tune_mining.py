#!/usr/bin/env python
"""Choose mining settings on ``val_open_tune`` (never on ``val_open``), writing what was tried.

    python tools/tune_mining.py --model RUN_DIR_OR_ZOO_NAME [--top-k 1,2,3,4,6] [--beta 1]
        [--object-threshold T] [--dataset shapes_ow_val_open_tune] [--output docs/paper_tables/tuning/NAME.json]

Evaluates hierarchy mining for every (K, β) of the grid on the tuning split (one model, its
mining hook's ``top_k`` / ``beta`` changed between passes), picks the setting with the highest
unknown PQ there (ties: the smaller K, then the β closest to the paper's rule, 1 on small class
sets), and writes every trial, the choice and the rule to the output JSON. The report split
``val_open`` is never read.

    python tools/tune_mining.py --model RUN --object-thresholds 0.8,0.6,0.4,0.25 [--output ...]

instead sweeps ``MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD`` (the known queries' score
threshold) in closed mode on the tuning split and picks the highest known PQ there (ties: the
higher threshold, nearer Mask2Former's 0.8).
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

import hyp2former.quiet  # noqa: F401  (before detectron2: fvcore's import-time notices)

import torch
from detectron2.data import DatasetCatalog, build_detection_test_loader
from detectron2.evaluation import inference_on_dataset
from detectron2.modeling import build_model
from detectron2.utils.logger import setup_logger

import hyp2former
from hyp2former import jsonio, model_zoo
from hyp2former.evaluation import open_world_protocol as owp

REPORT_SPLITS = ("shapes_ow_val_open",)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True, help="training output folder or zoo name")
    ap.add_argument("--dataset", default="shapes_ow_val_open_tune")
    ap.add_argument("--top-k", default="1,2,3,4,6", help="comma-separated K values")
    ap.add_argument("--beta", default="1", help="comma-separated β values")
    ap.add_argument("--object-threshold", type=float, default=None,
                    help="the object-mask threshold of the K / β sweep (default: the config's)")
    ap.add_argument("--object-thresholds", default="",
                    help="comma-separated object-mask thresholds: sweep those in closed mode instead")
    ap.add_argument("--output", default="")
    args = ap.parse_args()
    if args.dataset in REPORT_SPLITS:
        raise SystemExit(f"{args.dataset} is a report split: settings are chosen on val_open_tune only")
    setup_logger(name="hyp2former")
    logging.getLogger("detectron2").setLevel(logging.WARNING)
    logging.getLogger("hyp2former").setLevel(logging.WARNING)
    cfg = owp.model_config(args.model)
    cfg.defrost()
    cfg.MODEL.DEVICE = "cpu"
    cfg.MODEL.HYP2FORMER.MINING.MODE = "closed" if args.object_thresholds else "hierarchy"
    cfg.DATASETS.TEST = (args.dataset,)
    cfg.freeze()
    model = build_model(cfg)
    model_zoo.load_checkpoint(model, cfg.MODEL.WEIGHTS)
    model.eval()
    model.head_outputs_memo = {}  # the trials differ only after the network: it runs once per image
    if args.object_threshold is not None:
        model.panoptic_inference.object_mask_threshold = args.object_threshold
    loader = build_detection_test_loader(cfg, args.dataset, mapper=hyp2former.build_mapper(cfg, False))
    n = len(DatasetCatalog.get(args.dataset))
    if args.object_thresholds:
        return sweep_thresholds(args, cfg, model, loader, n)
    trials = []
    for beta in [float(b) for b in args.beta.split(",")]:
        for k in [int(x) for x in args.top_k.split(",")]:
            model.inference_hook.top_k, model.inference_hook.beta = k, beta
            start = time.perf_counter()
            with torch.inference_mode():
                res = inference_on_dataset(model, loader, hyp2former.build_evaluator(cfg, args.dataset, None))
            m = res["panoptic_seg"]
            trials.append({"top_k": k, "beta": beta, "PQ_unk": m["PQ_unk"], "PQ_known_open": m["PQ"],
                           "PQ_unk_within": m.get("PQ_unk_within"), "PQ_unk_outside": m.get("PQ_unk_outside"),
                           "seconds": round(time.perf_counter() - start, 1)})
            print(f"[tune] K = {k}, β = {beta:g}: PQ_unk {m['PQ_unk']:.2f} on {args.dataset} ({n} images)",
                  flush=True)
    best = owp.choose_mining(trials)
    out = {"model": args.model, "dataset": args.dataset, "images": n,
           "object_mask_threshold": float(model.panoptic_inference.object_mask_threshold),
           "rule": "highest PQ_unk on the tuning split; ties: smaller K, then β closest to 1",
           "trials": trials, "chosen": {"top_k": best["top_k"], "beta": best["beta"]}}
    path = Path(args.output or f"output/tuning/{Path(args.model).name.replace('/', '__')}.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(jsonio.dumps(out, indent=2))
    print(f"[tune] chose K = {best['top_k']}, β = {best['beta']:g}; wrote {path}")
    return 0


def sweep_thresholds(args, cfg, model, loader, n: int) -> int:
    """Closed mode, one pass per object-mask threshold; the highest known PQ wins."""
    trials = []
    for thr in [float(t) for t in args.object_thresholds.split(",")]:
        model.panoptic_inference.object_mask_threshold = thr
        start = time.perf_counter()
        with torch.inference_mode():
            m = inference_on_dataset(model, loader, hyp2former.build_evaluator(cfg, args.dataset, None))["panoptic_seg"]
        trials.append({"object_mask_threshold": thr, "PQ_known": m["PQ"], "PQ_known_th": m["PQ_th"],
                       "PQ_known_st": m["PQ_st"], "seconds": round(time.perf_counter() - start, 1)})
        print(f"[tune] object threshold {thr:g}: known PQ {m['PQ']:.2f} (things {m['PQ_th']:.2f}) on "
              f"{args.dataset} ({n} images)", flush=True)
    chosen = owp.choose_object_threshold(trials)
    out = {"model": args.model, "dataset": args.dataset, "images": n, "mode": "closed",
           "rule": "highest known PQ on the tuning split; ties: the higher threshold",
           "trials": trials, "chosen": {"object_mask_threshold": chosen}}
    path = Path(args.output or f"output/tuning/{Path(args.model).name.replace('/', '__')}_threshold.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(jsonio.dumps(out, indent=2))
    print(f"[tune] chose object threshold {chosen:g}; wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
