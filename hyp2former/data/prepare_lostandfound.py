"""Convert Lost&Found ``gtCoarse`` annotations to COCO panoptic format in the Cityscapes label space.

    python datasets/prepare_lostandfound.py [--root $DETECTRON2_DATASETS/lostandfound] [--split test]

Input layout (the official release)::

    lostandfound/leftImg8bit/<split>/<sequence>/<frame>_leftImg8bit.png
    lostandfound/gtCoarse/<split>/<sequence>/<frame>_gtCoarse_labelIds.png
    lostandfound/gtCoarse/<split>/<sequence>/<frame>_gtCoarse_instanceIds.png

Output: ``lostandfound/panoptic_<split>/<frame>_panoptic.png`` and
``lostandfound/annotations/panoptic_lostandfound_<split>.json``.

Protocol choices (DESIGN §7; also in the README):

* ``labelIds`` 1 (free space) -> one segment of Cityscapes ``road`` (stuff, dataset id 7);
* ``labelIds`` >= 2 (obstacles) -> one ``unknown`` thing segment per distinct ``instanceIds``
  value on obstacle pixels (the release's instance annotation), ``original_category_id`` = the
  obstacle's labelId; without an ``instanceIds`` file, one segment per 8-connected component of
  each obstacle labelId;
* ``labelIds`` 0 (unlabelled) and everything else -> VOID (id 0): predictions there are
  neither rewarded nor (beyond panopticapi's half-VOID rule) punished;
* frames whose ``labelIds`` is entirely 0 carry no annotation and are left out (the paper's
  test set: 1,203 frames, 1,186 with labels); the count of skipped frames is printed;
* categories: the 19 Cityscapes train classes (ids = Cityscapes labelIds) plus ``unknown``
  (id 201), so a Cityscapes-trained model is evaluated directly.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from .cityscapes import cityscapes_categories
from .panoptic import UNKNOWN_CATEGORY as UNKNOWN
from .panoptic_codec import id2rgb

ROAD_ID = 7  # Cityscapes labelId of `road`
FREE_SPACE, FIRST_OBSTACLE = 1, 2


def convert_frame(label_ids: np.ndarray, instance_ids: np.ndarray | None) -> tuple[np.ndarray, list[dict]]:
    """One frame: ``[H, W]`` labelIds (+ instanceIds) -> panoptic ids ``[H, W]`` and segments."""
    pan = np.zeros(label_ids.shape, np.int64)
    segs: list[dict] = []

    def add(mask: np.ndarray, category: int, original: int | None = None) -> None:
        if not mask.any():
            return
        sid = len(segs) + 1
        pan[mask] = sid
        ys, xs = np.nonzero(mask)
        seg = {"id": sid, "category_id": category, "iscrowd": 0, "area": int(mask.sum()),
               "bbox": [int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)]}
        if original is not None:
            seg["original_category_id"] = original
        segs.append(seg)

    add(label_ids == FREE_SPACE, ROAD_ID)
    obstacle = label_ids >= FIRST_OBSTACLE
    if instance_ids is not None:
        for inst in np.unique(instance_ids[obstacle]):
            m = obstacle & (instance_ids == inst)
            add(m, UNKNOWN["id"], int(np.bincount(label_ids[m]).argmax()))
    else:
        for lab in np.unique(label_ids[obstacle]):
            n, comp = cv2.connectedComponents((label_ids == lab).astype(np.uint8), connectivity=8)
            for k in range(1, n):
                add(comp == k, UNKNOWN["id"], int(lab))
    return pan, segs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default=str(Path(os.environ.get("DETECTRON2_DATASETS", "datasets")) / "lostandfound"))
    ap.add_argument("--split", default="test")
    args = ap.parse_args(argv)
    root = Path(args.root)
    gt_dir = root / "gtCoarse" / args.split
    img_dir = root / "leftImg8bit" / args.split
    for p in (gt_dir, img_dir):
        if not p.is_dir():
            print(f"error: {p} not found. Expected the Lost&Found release under $DETECTRON2_DATASETS/lostandfound "
                  "(leftImg8bit/<split>/<seq>/*_leftImg8bit.png, gtCoarse/<split>/<seq>/*_gtCoarse_labelIds.png "
                  "and *_gtCoarse_instanceIds.png)", file=sys.stderr)
            return 2
    out_png = root / f"panoptic_{args.split}"
    out_png.mkdir(parents=True, exist_ok=True)
    images, annotations, skipped, missing_img = [], [], [], []
    for lab_path in sorted(gt_dir.glob("*/*_gtCoarse_labelIds.png")):
        frame = lab_path.name[: -len("_gtCoarse_labelIds.png")]
        seq = lab_path.parent.name
        img_rel = f"{seq}/{frame}_leftImg8bit.png"
        if not (img_dir / img_rel).is_file():
            missing_img.append(img_rel)
            continue
        labels = np.asarray(Image.open(lab_path), dtype=np.int64)
        if not labels.any():
            skipped.append(frame)
            continue
        inst_path = lab_path.with_name(f"{frame}_gtCoarse_instanceIds.png")
        inst = np.asarray(Image.open(inst_path), dtype=np.int64) if inst_path.is_file() else None
        pan, segs = convert_frame(labels, inst)
        Image.fromarray(id2rgb(pan)).save(out_png / f"{frame}_panoptic.png")
        image_id = len(images)
        images.append({"id": image_id, "file_name": img_rel, "height": int(labels.shape[0]),
                       "width": int(labels.shape[1])})
        annotations.append({"image_id": image_id, "file_name": f"{frame}_panoptic.png", "segments_info": segs})
    cats = cityscapes_categories() + [UNKNOWN]
    data = {"info": {"description": f"Lost&Found {args.split} in COCO panoptic format (Hyp2Former)"},
            "images": images, "annotations": annotations, "categories": cats}
    (root / "annotations").mkdir(exist_ok=True)
    out_json = root / "annotations" / f"panoptic_lostandfound_{args.split}.json"
    out_json.write_text(json.dumps(data, sort_keys=True))
    n_unk = sum(s["category_id"] == UNKNOWN["id"] for a in annotations for s in a["segments_info"])
    print(f"{len(images)} labelled frames ({n_unk} obstacle instances) -> {out_json}; "
          f"{len(skipped)} frames without labels skipped; {len(missing_img)} without an image")
    if missing_img:
        print(f"warning: frames without a leftImg8bit image (left out): {missing_img[:5]}...", file=sys.stderr)
    return 0
