#!/usr/bin/env python
"""The main job (``make demo``): evaluate the shipped model zoo on ``shapes_ow`` and draw it.

    python tools/run_demo.py [--output output/demo] [--num-vis 4]
        [--baseline NAME_OR_RUN_DIR] [--hyp2former NAME_OR_RUN_DIR]

``--baseline`` / ``--hyp2former`` default to the two zoo models; either may instead be a
training output folder of ``tools/train_net.py`` (its ``config.yaml`` and ``model_final.pth``),
e.g. to build the same tables for your own runs.

1. Generates ``shapes_ow`` under ``$DETECTRON2_DATASETS`` on first use.
2. Closed world: every zoo model on ``val_closed`` (PQ/SQ/RQ of things, stuff, all; s/image).
3. The paper's Table 5 for ``shapes_ow``: (no hierarchy, all_remaining) from the baseline,
   (hierarchy, all_remaining) and (hierarchy, hierarchy mining) from Hyp2Former; unknown
   PQ/SQ/RQ on ``val_open`` and known PQ/SQ/RQ on ``val_closed`` with mining on (the open-world
   setting), plus ΔPQ = closed-world − open-world known PQ. ``table5_extra``: hierarchy mining
   with K counting queries (``MINING.TOP_K_SCOPE queries``) and/or K = the most thing segments
   in one training image instead of ceil(Q / 10).
4. Pictures: overlays of ``val_open`` images (unknown in red) and one hierarchy-distance tree.

Writes ``summary.json`` and ``summary.md`` (with the pictures) in the output folder.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from detectron2.data import DatasetCatalog, MetadataCatalog, build_detection_test_loader
from detectron2.evaluation import inference_on_dataset
from detectron2.modeling import build_model
from detectron2.utils.logger import setup_logger

import hyp2former
from hyp2former import model_zoo
from hyp2former.predictor import Predictor, draw_panoptic

BASELINE = "shapes_ow/mask2former_mnv2"
HYP2FORMER = "shapes_ow/hyp2former_mnv2"
CLOSED, OPEN = "shapes_ow_val_closed", "shapes_ow_val_open"
KEYS = ("PQ", "SQ", "RQ", "PQ_th", "SQ_th", "RQ_th", "PQ_st", "SQ_st", "RQ_st")
TABLE5 = (
    {"row": "no hierarchy, all_remaining", "model": "baseline", "hierarchy": False, "mining": "all_remaining"},
    {"row": "hierarchy, all_remaining", "model": "hyp2former", "hierarchy": True, "mining": "all_remaining"},
    {"row": "hierarchy, hierarchy mining", "model": "hyp2former", "hierarchy": True, "mining": "hierarchy",
     "top_k": 0, "scope": "segments"},
)


def model_cfg(name: str):
    """Config of a zoo model, or of a training output folder (``config.yaml``, ``model_final.pth``)."""
    run = Path(name)
    if run.is_dir():
        cfg = hyp2former.load_config(str(run / "config.yaml"))
        cfg.defrost()
        cfg.MODEL.WEIGHTS = str(run / "model_final.pth")
        return cfg
    return model_zoo.get_config(name)


def zoo_cfg(name: str, mining: str, dataset: str, top_k: int = 0, scope: str = "segments"):
    cfg = model_cfg(name)
    cfg.defrost()
    cfg.MODEL.DEVICE = "cpu"
    cfg.MODEL.HYP2FORMER.MINING.MODE = mining
    cfg.MODEL.HYP2FORMER.MINING.TOP_K = top_k
    cfg.MODEL.HYP2FORMER.MINING.TOP_K_SCOPE = scope
    cfg.DATASETS.TEST = (dataset,)
    cfg.freeze()
    return cfg


def max_things_per_training_image() -> int:
    """Most thing segments in one ``shapes_ow_train`` image (a property of the training split)."""
    return max(sum(s["isthing"] for s in r["segments_info"]) for r in DatasetCatalog.get("shapes_ow_train"))


def evaluate(name: str, mining: str, dataset: str, out_dir: Path, top_k: int = 0, scope: str = "segments") -> dict:
    """Metrics of zoo model ``name`` with ``mining`` on ``dataset`` and seconds per image."""
    cfg = zoo_cfg(name, mining, dataset, top_k, scope)
    model = build_model(cfg)
    model_zoo.load_checkpoint(model, cfg.MODEL.WEIGHTS)
    model.eval()
    loader = build_detection_test_loader(cfg, dataset, mapper=hyp2former.build_mapper(cfg, False))
    tag = f"{name.replace('/', '__')}__{mining}{top_k or ''}{'' if scope == 'segments' else '_' + scope}__{dataset}"
    evaluator = hyp2former.build_evaluator(cfg, dataset, str(out_dir / "inference" / tag))
    start = time.perf_counter()
    res = inference_on_dataset(model, loader, evaluator)["panoptic_seg"]
    seconds = (time.perf_counter() - start) / len(DatasetCatalog.get(dataset))
    return {"metrics": {k: round(float(v), 2) for k, v in res.items()}, "s_per_image": round(seconds, 4)}


def pictures(out_dir: Path, num: int) -> dict:
    """Overlays of val_open with the full method (zoo model), and one hierarchy-distance tree."""
    import subprocess
    import sys

    cfg = zoo_cfg(HYP2FORMER, "hierarchy", OPEN)
    predictor = Predictor(cfg)
    meta = MetadataCatalog.get(OPEN)
    paths, tree_input = [], None
    for rec in DatasetCatalog.get(OPEN)[:num]:
        image = cv2.imread(rec["file_name"])[..., ::-1].copy()  # RGB, the config's format
        pan, segs = predictor(image)["panoptic_seg"]
        if tree_input is None and any(s["category_id"] == meta.unknown_contiguous_id for s in segs):
            tree_input = rec["file_name"]
        drawn = draw_panoptic(image, pan, segs, meta, meta.unknown_contiguous_id, scale=3.0)
        raw = cv2.resize(image, (drawn.shape[1], drawn.shape[0]), interpolation=cv2.INTER_NEAREST)
        path = out_dir / f"val_open_{Path(rec['file_name']).stem}.png"
        cv2.imwrite(str(path), np.concatenate([raw, drawn], 1)[..., ::-1])
        paths.append(path.name)
    out = {"overlays": paths}
    if tree_input is not None:
        tree = out_dir / "hierarchy_distances.png"
        cmd = [sys.executable, str(Path(__file__).with_name("plot_hierarchy_distances.py")), "--config-file",
               f"zoo://{HYP2FORMER}", "--input", tree_input, "--output", str(tree),
               "--opts", "MODEL.HYP2FORMER.MINING.MODE", "hierarchy", "MODEL.DEVICE", "cpu"]
        res = subprocess.run(cmd, check=True, capture_output=True, text=True)
        out["hierarchy_distances"] = {"picture": tree.name, **json.loads(res.stdout.strip().splitlines()[-1])}
    return out


def fmt(v: float) -> str:
    return f"{v:.1f}"


def markdown(s: dict) -> str:
    lines = ["# Hyp2Former demo: the model zoo on shapes_ow", "",
             "## Closed world (`val_closed`, mining off)", "",
             "| model | PQ | SQ | RQ | PQ_th | PQ_st | s / image (2 CPU threads) |", "|---|---|---|---|---|---|---|"]
    for name, m in s["models"].items():
        v = m["val_closed"]
        lines.append(f"| {name} | {fmt(v['PQ'])} | {fmt(v['SQ'])} | {fmt(v['RQ'])} | {fmt(v['PQ_th'])} | "
                     f"{fmt(v['PQ_st'])} | {m['infer_s_per_image']:.3f} |")
    lines += ["", "## Table 5 on shapes_ow (unknown: `val_open`; known: `val_closed`, mining on)", "",
              "| hierarchy | mining | model | PQ_unk | RQ_unk | SQ_unk | PQ_known | RQ_known | SQ_known | ΔPQ |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for r in s["table5"] + s.get("table5_extra", []):
        mining = r["mining"]
        if r["mining"] == "hierarchy":
            mining += f" (K = {r.get('top_k') or 'ceil(Q/10)'}, K counts {r.get('scope', 'segments')})"
        lines.append(f"| {'yes' if r['hierarchy'] else 'no'} | {mining} | {r['model']} | {fmt(r['PQ_unk'])} | "
                     f"{fmt(r['RQ_unk'])} | {fmt(r['SQ_unk'])} | {fmt(r['PQ_known'])} | {fmt(r['RQ_known'])} | "
                     f"{fmt(r['SQ_known'])} | {fmt(r['delta_PQ'])} |")
    pics = s.get("pictures", {})
    if pics:
        lines += ["", "## Pictures (input | prediction, unknown in red)", ""]
        lines += [f"![{p}]({p})" for p in pics.get("overlays", [])]
        if "hierarchy_distances" in pics:
            lines += ["", f"![hierarchy distances]({pics['hierarchy_distances']['picture']})"]
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--output", default="output/demo")
    ap.add_argument("--num-vis", type=int, default=4)
    ap.add_argument("--baseline", default=BASELINE, help="zoo name or training output folder")
    ap.add_argument("--hyp2former", default=HYP2FORMER, help="zoo name or training output folder")
    args = ap.parse_args()
    roles = {"baseline": args.baseline, "hyp2former": args.hyp2former}
    setup_logger(name="hyp2former")
    logging.getLogger("detectron2").setLevel(logging.WARNING)
    torch.set_num_threads(os.cpu_count() or 1)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    missing = [n for n in roles.values() if not Path(n).is_dir() and n not in model_zoo.list_models()]
    if missing:
        raise SystemExit(f"{missing}: neither packaged zoo models ({model_zoo.list_models()}) nor training "
                         "output folders")
    print("[demo] shapes_ow is generated under $DETECTRON2_DATASETS on first use")
    for d in (CLOSED, OPEN):
        DatasetCatalog.get(d)
    summary: dict = {"models": {}, "table5": []}
    closed_pq = {}
    for name in roles.values():
        r = evaluate(name, "closed", CLOSED, out)
        closed_pq[name] = r["metrics"]["PQ"]
        summary["models"][name] = {"val_closed": {k: r["metrics"][k] for k in KEYS},
                                   "infer_s_per_image": r["s_per_image"],
                                   "train_info": None if Path(name).is_dir() else model_zoo.zoo.train_info(name)}
        print(f"[demo] {name}: val_closed PQ {r['metrics']['PQ']:.1f} ({r['s_per_image']:.3f} s/image)")
    # The three rows use the defaults (K = ceil(Q / 10), K counts segments). The extra rows:
    # K counting queries (the paper's wording: the top-K queries enter the competition), and
    # K = the most thing segments in one training image (a rule on the training split).
    k_train = max_things_per_training_image()
    extra_rows = [
        {"row": f"hierarchy, hierarchy mining, K = {k}, {scope}", "model": "hyp2former", "hierarchy": True,
         "mining": "hierarchy", "top_k": k, "scope": scope}
        for k, scope in ((0, "queries"), (k_train, "segments"))
    ]
    summary["table5_extra"] = []
    for table, row in [("table5", r) for r in TABLE5] + [("table5_extra", r) for r in extra_rows]:
        row = {**row, "model": roles[row["model"]]}
        k, scope = row.get("top_k", 0), row.get("scope", "segments")
        unk = evaluate(row["model"], row["mining"], OPEN, out, k, scope)["metrics"]
        known = evaluate(row["model"], row["mining"], CLOSED, out, k, scope)["metrics"]
        entry = {**row, "PQ_unk": unk["PQ_unk"], "RQ_unk": unk["RQ_unk"], "SQ_unk": unk["SQ_unk"],
                 "PQ_known": known["PQ"], "RQ_known": known["RQ"], "SQ_known": known["SQ"],
                 "delta_PQ": round(closed_pq[row["model"]] - known["PQ"], 2),
                 "unknown_recall": {k.split("/", 1)[1]: v for k, v in unk.items() if k.startswith("unknown_recall/")}}
        summary[table].append(entry)
        print(f"[demo] Table 5 row ({row['row']}): PQ_unk {entry['PQ_unk']:.1f}, PQ_known {entry['PQ_known']:.1f}")
    first = summary["models"][args.baseline]
    summary["val_closed"] = first["val_closed"]
    summary["infer_s_per_image"] = first["infer_s_per_image"]
    if args.num_vis > 0:
        summary["pictures"] = pictures(out, args.num_vis)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    md = markdown(summary)
    (out / "summary.md").write_text(md)
    print(md.split("## Pictures")[0])
    print(f"[demo] wrote {out / 'summary.json'} and {out / 'summary.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
