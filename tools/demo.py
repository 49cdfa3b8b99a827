#!/usr/bin/env python
"""Run a model on images and draw its open-set panoptic prediction.

    python tools/demo.py --config-file zoo://shapes_ow/hyp2former_mnv2 --input IMG|FOLDER [...] \
        --output DIR [--opts MODEL.HYP2FORMER.MINING.MODE hierarchy ...]

``--config-file`` is a YAML path (then set ``MODEL.WEIGHTS`` in ``--opts``) or ``zoo://NAME``
(the zoo model's config and weights). Per image it writes ``<stem>_overlay.png`` (known segments
in class colours, unknown ones in red with outlines), ``<stem>_panoptic.png`` (COCO panoptic
RGB ids) and ``<stem>_segments.json`` (one entry per segment: id, class name, isthing, unknown,
score, area).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

import hyp2former
from hyp2former.data.dataset_mapper import read_image_checked
from hyp2former.data.shapes_ow.generator import id2rgb
from hyp2former.predictor import Predictor, draw_panoptic

IMAGE_EXTS = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp"}


def list_inputs(inputs: list[str]) -> list[Path]:
    paths: list[Path] = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            paths += sorted(q for q in p.iterdir() if q.suffix.lower() in IMAGE_EXTS)
        elif p.is_file():
            paths.append(p)
        else:
            raise FileNotFoundError(f"--input {item}: no such file or folder")
    if not paths:
        raise FileNotFoundError(f"--input {inputs}: no images found")
    return paths


def run(predictor: Predictor, path: Path, out_dir: Path) -> dict:
    cfg = predictor.cfg
    image = read_image_checked(str(path), cfg.INPUT.FORMAT)
    out = predictor(image)
    pan, segments = out["panoptic_seg"]
    meta = predictor.metadata
    unknown_id = getattr(meta, "unknown_contiguous_id", None)
    rgb = image[..., ::-1] if cfg.INPUT.FORMAT == "BGR" else image
    scale = max(1.0, 384 / max(rgb.shape[:2]))
    overlay = draw_panoptic(rgb, pan, segments, meta, unknown_id, scale=scale)
    stem = path.stem
    cv2.imwrite(str(out_dir / f"{stem}_overlay.png"), np.ascontiguousarray(overlay[..., ::-1]))
    cv2.imwrite(str(out_dir / f"{stem}_panoptic.png"), id2rgb(pan.cpu().numpy())[..., ::-1])
    names = meta.stuff_classes
    info = [{"id": s["id"], "category_id": s["category_id"], "class": names[s["category_id"]],
             "isthing": s["isthing"], "unknown": s["category_id"] == unknown_id, "score": round(s["score"], 4),
             "area": s["area"], "query": s.get("query")} for s in segments]
    (out_dir / f"{stem}_segments.json").write_text(json.dumps({"image": str(path), "segments": info}, indent=1))
    return {"image": str(path), "segments": len(info), "unknown": sum(s["unknown"] for s in info)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config-file", required=True)
    ap.add_argument("--input", nargs="+", required=True)
    ap.add_argument("--output", required=True)
    ap.add_argument("--opts", nargs=argparse.REMAINDER, default=[], help="KEY VALUE config overrides")
    args = ap.parse_args()
    cfg = hyp2former.load_config(args.config_file, args.opts)
    out_dir = Path(args.output)
    out_dir.mkdir(parents=True, exist_ok=True)
    predictor = Predictor(cfg)
    for p in list_inputs(args.input):
        r = run(predictor, p, out_dir)
        print(f"{r['image']}: {r['segments']} segments, {r['unknown']} unknown")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
