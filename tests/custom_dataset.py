"""``fruitstand``: a small COCO-panoptic-format dataset of a user's own, for docs/CUSTOM_DATASET.md.

Not ``shapes_ow``: other classes (five fruits on a stall, two stuff classes), other image sizes
(112 x 80 and 96 x 120), and a 3-level hierarchy in the document. Laid out as a user would lay
out their data before reading the document: one image folder, one PNG folder and one JSON per
split, *not* split into known and unknown (``plum`` is the class the document holds out).
Segment ids and PNGs come from panopticapi (``IdGenerator``, ``id2rgb``), as in COCO.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image

CATEGORIES = [
    {"id": 1, "name": "apple", "isthing": 1, "color": [200, 30, 40], "supercategory": "pome"},
    {"id": 2, "name": "pear", "isthing": 1, "color": [170, 200, 60], "supercategory": "pome"},
    {"id": 3, "name": "lemon", "isthing": 1, "color": [240, 220, 40], "supercategory": "citrus"},
    {"id": 4, "name": "orange", "isthing": 1, "color": [245, 140, 20], "supercategory": "citrus"},
    {"id": 5, "name": "plum", "isthing": 1, "color": [110, 40, 120], "supercategory": "drupe"},
    {"id": 10, "name": "table", "isthing": 0, "color": [120, 80, 50], "supercategory": "furniture"},
    {"id": 11, "name": "wall", "isthing": 0, "color": [200, 200, 190], "supercategory": "building"},
]
SIZES = ((80, 112), (120, 96))  # (height, width)
IMAGES = {"train": 24, "val": 12}
UNKNOWN = "plum"


def _fruits(rng: np.random.Generator, index: int) -> list[str]:
    known = ["apple", "pear", "lemon", "orange"]
    fruits = list(rng.choice(known, size=int(rng.integers(1, 4)), replace=True))
    if index % 3 == 0:  # a third of the images hold a plum
        fruits.append(UNKNOWN)
    return fruits


def build_fruitstand(root: Path, seed: int = 0, images: dict[str, int] = IMAGES) -> Path:
    """``root/fruitstand``: ``images/{train,val}/*.jpg``, ``panoptic/{train,val}/*.png`` and
    ``annotations/panoptic_{train,val}.json``."""
    from panopticapi.utils import IdGenerator, id2rgb

    base = root / "fruitstand"
    by_name = {c["name"]: c for c in CATEGORIES}
    rng = np.random.default_rng(seed)
    image_id = 0
    for split, n in images.items():
        (base / "images" / split).mkdir(parents=True, exist_ok=True)
        (base / "panoptic" / split).mkdir(parents=True, exist_ok=True)
        data = {"info": {"description": "fruitstand"}, "licenses": [], "images": [], "annotations": [],
                "categories": CATEGORIES}
        for i in range(n):
            image_id += 1
            h, w = SIZES[i % 2]
            ids = IdGenerator({c["id"]: c for c in CATEGORIES})
            pan = np.zeros((h, w), np.uint32)
            yy, xx = np.mgrid[:h, :w]
            regions = [(yy < h * 0.45, "wall"), (yy >= h * 0.45, "table")]
            for name in _fruits(rng, i):
                cy, cx = rng.uniform(0.4 * h, 0.85 * h), rng.uniform(0.15 * w, 0.85 * w)
                ry, rx = rng.uniform(0.1, 0.18) * h, rng.uniform(0.1, 0.18) * w
                if name == "plum":
                    rx = ry = min(rx, ry)
                regions.append((((yy - cy) / ry) ** 2 + ((xx - cx) / rx) ** 2 <= 1, name))
            placed = []
            for mask, name in regions:
                sid = ids.get_id(by_name[name]["id"])
                pan[mask] = sid
                placed.append((sid, by_name[name]["id"]))
            rgb = np.zeros((h, w, 3), np.float32)
            segs = []
            for sid, cat in placed:
                ys, xs = np.nonzero(pan == sid)
                if not len(ys):
                    continue
                segs.append({"id": int(sid), "category_id": cat, "iscrowd": 0, "area": int(len(ys)),
                             "bbox": [int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1),
                                      int(ys.max() - ys.min() + 1)]})
                rgb[pan == sid] = next(c["color"] for c in CATEGORIES if c["id"] == cat)
            rgb = np.clip(rgb + rng.normal(0, 10, rgb.shape), 0, 255).astype(np.uint8)
            stem = f"stall_{image_id:04d}"
            Image.fromarray(rgb).save(base / "images" / split / f"{stem}.jpg", quality=92)
            Image.fromarray(id2rgb(pan)).save(base / "panoptic" / split / f"{stem}.png")
            data["images"].append({"id": image_id, "file_name": f"{stem}.jpg", "height": h, "width": w})
            data["annotations"].append({"image_id": image_id, "file_name": f"{stem}.png", "segments_info": segs})
        (base / "annotations").mkdir(parents=True, exist_ok=True)
        (base / "annotations" / f"panoptic_{split}.json").write_text(json.dumps(data))
    return base


PRESPLIT_UNKNOWN_ID = 99  # the `unknown` category's id in the pre-split files (not Hyp2Former's 201)


def build_presplit(root: Path, seed: int = 1) -> Path:
    """``root/stall``: the fruitstand classes as a dataset that comes *already split*, laid out as
    ``shapes_ow`` is: ``images/{train,val_closed,val_open}``, ``panoptic/...`` and
    ``annotations/panoptic_{train,val_closed,val_open}.json``. ``train`` has no plum image and no
    plum category; ``val_open`` holds the val images with a plum, each plum segment relabelled to
    its own ``unknown`` category (id 99) with ``original_category_id`` 5, and names plum only in
    its ``held_out_categories``; ``val_closed`` the other val images. Written without the
    project's split tool (the route under test must not be the fixture's maker)."""
    import shutil

    raw = build_fruitstand(root / "_stall_raw", seed=seed, images={"train": 24, "val": 24})
    base = root / "stall"
    plum = next(c for c in CATEGORIES if c["name"] == UNKNOWN)
    known = [c for c in CATEGORIES if c["id"] != plum["id"]]
    unknown = {"id": PRESPLIT_UNKNOWN_ID, "name": "unknown", "isthing": 1, "color": [255, 0, 0],
               "supercategory": "unknown"}
    parts: dict[str, tuple[str, list]] = {"train": ("train", []), "val_closed": ("val", []), "val_open": ("val", [])}
    for src in ("train", "val"):
        data = json.loads((raw / "annotations" / f"panoptic_{src}.json").read_text())
        images = {i["id"]: i for i in data["images"]}
        for ann in data["annotations"]:
            has = any(s["category_id"] == plum["id"] for s in ann["segments_info"])
            if src == "train":
                if has:
                    continue
                part = "train"
            else:
                part = "val_open" if has else "val_closed"
            segs = [{**s, "category_id": PRESPLIT_UNKNOWN_ID, "original_category_id": plum["id"]}
                    if s["category_id"] == plum["id"] else s for s in ann["segments_info"]]
            parts[part][1].append((images[ann["image_id"]], {**ann, "segments_info": segs}))
    for part, (src, items) in parts.items():
        (base / "images" / part).mkdir(parents=True, exist_ok=True)
        (base / "panoptic" / part).mkdir(parents=True, exist_ok=True)
        for img, ann in items:
            shutil.copy(raw / "images" / src / img["file_name"], base / "images" / part / img["file_name"])
            shutil.copy(raw / "panoptic" / src / ann["file_name"], base / "panoptic" / part / ann["file_name"])
        data = {"info": {"description": f"stall {part}"}, "images": [i for i, _ in items],
                "annotations": [a for _, a in items], "categories": known + ([unknown] if part == "val_open" else [])}
        if part == "val_open":
            data["held_out_categories"] = [{"id": plum["id"], "name": plum["name"], "supercategory": "drupe"}]
        (base / "annotations").mkdir(parents=True, exist_ok=True)
        (base / "annotations" / f"panoptic_{part}.json").write_text(json.dumps(data))
    shutil.rmtree(root / "_stall_raw")
    return base
