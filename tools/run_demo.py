#!/usr/bin/env python
"""The main job (``make demo``): evaluate the shipped model zoo on ``shapes_ow`` and draw it.

    python tools/run_demo.py [--output output/demo] [--models NAME ...] [--num-vis 6]

Generates ``shapes_ow`` under ``$DETECTRON2_DATASETS`` on first use, evaluates every zoo
model on ``val_closed`` (PQ/SQ/RQ for things, stuff and all), times inference, writes overlay
pictures, and writes ``summary.json`` and ``summary.md`` in the output folder.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
from pathlib import Path

import numpy as np
import torch
from detectron2.data import DatasetCatalog, MetadataCatalog, build_detection_test_loader
from detectron2.evaluation import inference_on_dataset
from detectron2.modeling import build_model
from detectron2.utils.logger import setup_logger
from detectron2.utils.visualizer import ColorMode, Visualizer

import hyp2former
from hyp2former import model_zoo

PQ_KEYS = ("PQ", "SQ", "RQ", "PQ_th", "SQ_th", "RQ_th", "PQ_st", "SQ_st", "RQ_st")


def evaluate(name: str, dataset: str, out_dir: Path) -> dict:
    """PQ table and inference time of zoo model ``name`` on ``dataset``."""
    cfg = model_zoo.get_config(name)
    cfg.MODEL.DEVICE = "cpu"
    model = build_model(cfg)
    model_zoo.load_checkpoint(model, cfg.MODEL.WEIGHTS)
    model.eval()
    loader = build_detection_test_loader(cfg, dataset, mapper=hyp2former.build_mapper(cfg, False))
    evaluator = hyp2former.build_evaluator(cfg, dataset, str(out_dir / "inference" / name.replace("/", "__")))
    n = len(DatasetCatalog.get(dataset))
    start = time.perf_counter()
    res = inference_on_dataset(model, loader, evaluator)["panoptic_seg"]
    total = time.perf_counter() - start
    return {"model": model, "cfg": cfg, "metrics": {k: round(float(res[k]), 2) for k in PQ_KEYS},
            "infer_s_per_image": round(total / n, 4), "num_images": n}


def draw(model, cfg, dataset: str, out_dir: Path, num: int, tag: str) -> list[str]:
    """Overlay pictures (image | prediction) of the first ``num`` images."""
    import cv2

    meta = MetadataCatalog.get(dataset)
    mapper = hyp2former.build_mapper(cfg, False)
    paths = []
    for rec in DatasetCatalog.get(dataset)[:num]:
        inp = mapper(rec)
        with torch.no_grad():
            pan, info = model([inp])[0]["panoptic_seg"]
        img = inp["image"].permute(1, 2, 0).numpy()
        if cfg.INPUT.FORMAT == "BGR":
            img = img[..., ::-1]
        img = cv2.resize(img, (rec["width"], rec["height"]))
        scale = max(1.0, 384 / max(img.shape[:2]))
        vis = Visualizer(img, meta, scale=scale, instance_mode=ColorMode.IMAGE)
        drawn = vis.draw_panoptic_seg(pan.cpu(), info).get_image()
        raw = cv2.resize(img, (drawn.shape[1], drawn.shape[0]), interpolation=cv2.INTER_NEAREST)
        both = np.concatenate([raw, drawn], 1)
        path = out_dir / f"{tag}_{Path(rec['file_name']).stem}.png"
        cv2.imwrite(str(path), both[..., ::-1])
        paths.append(str(path))
    return paths


def markdown(summary: dict) -> str:
    lines = [f"# Hyp2Former demo: zoo models on `{summary['dataset']}`", "",
             "| model | PQ | SQ | RQ | PQ_th | PQ_st | s / image |", "|---|---|---|---|---|---|---|"]
    for name, m in summary["models"].items():
        v = m["val_closed"]
        lines.append(f"| {name} | {v['PQ']:.1f} | {v['SQ']:.1f} | {v['RQ']:.1f} | {v['PQ_th']:.1f} | "
                     f"{v['PQ_st']:.1f} | {m['infer_s_per_image']:.3f} |")
    lines += ["", "Pictures (input | prediction):", ""]
    for name, m in summary["models"].items():
        lines += [f"![{name}]({Path(p).name})" for p in m["pictures"]]
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--output", default="output/demo")
    ap.add_argument("--models", nargs="*", default=None, help="zoo names (default: all)")
    ap.add_argument("--dataset", default="shapes_ow_val_closed")
    ap.add_argument("--num-vis", type=int, default=4)
    args = ap.parse_args()
    setup_logger(name="hyp2former")
    logging.getLogger("detectron2").setLevel(logging.WARNING)
    torch.set_num_threads(os.cpu_count() or 1)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    names = args.models or list(model_zoo.list_models())
    if not names:
        raise SystemExit("no zoo model is packaged (hyp2former/model_zoo/checkpoints is empty)")
    print(f"[demo] dataset {args.dataset} (generated under $DETECTRON2_DATASETS on first use)")
    DatasetCatalog.get(args.dataset)
    summary: dict = {"dataset": args.dataset, "models": {}}
    for name in names:
        r = evaluate(name, args.dataset, out)
        pics = draw(r["model"], r["cfg"], args.dataset, out, args.num_vis, name.replace("/", "__"))
        summary["models"][name] = {
            "val_closed": r["metrics"], "infer_s_per_image": r["infer_s_per_image"],
            "num_images": r["num_images"], "pictures": pics,
            "train_info": model_zoo.zoo.train_info(name),
        }
    first = summary["models"][names[0]]
    summary["val_closed"] = first["val_closed"]
    summary["infer_s_per_image"] = first["infer_s_per_image"]
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    (out / "summary.md").write_text(markdown(summary))
    print(markdown(summary).split("\nPictures")[0])
    n_pics = sum(len(m["pictures"]) for m in summary["models"].values())
    print(f"[demo] wrote {out / 'summary.json'}, {out / 'summary.md'} and {n_pics} pictures")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
