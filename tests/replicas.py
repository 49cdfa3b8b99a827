"""Small replicas of the real downloads (Cityscapes, Lost&Found, COCO panoptic), laid out and
labelled as the real ones are, for the tests of the real-benchmark path.

* Cityscapes: ``leftImg8bit/`` and ``gtFine/`` with ``*_gtFine_polygons.json``; every label image is
  made from the polygons by cityscapesscripts itself (``json2labelImg`` for labelIds and colour,
  ``json2instanceImg`` for instanceIds), as the download's are. Cities per split, a ``test`` split
  (the download has one, and ``createPanopticImgs`` processes it), crowd regions (``cargroup``,
  ``persongroup``: thing pixels without instances), classes ignored in evaluation (``guard rail``,
  ``caravan``, ``license plate``, ``ego vehicle``).
* Lost&Found: location folders ``NN_<street>``, ``_leftImg8bit.png``, 8-bit ``_gtCoarse_labelIds.png``
  and 16-bit ``_gtCoarse_instanceIds.png``; an all-zero frame, obstacles of known classes (bicycle,
  kids), non-hazards, two same-class obstacles in one frame stored once as ``labelId*1000+k`` and
  once as the plain labelId, the children's location and a bicycle sequence that SegmentMeIfYouCan's
  ``LostAndFound-testNoKnown`` leaves out, and a frame beside another left-out sequence that it keeps.
* COCO panoptic: panopticapi's format (segment ids from category colours by panopticapi's
  ``IdGenerator``, PNGs by its ``id2rgb``), the real 133-category file, the two real val2017 images
  of ``tests/data``, generated images with unknown-class segments, a crowd segment, a grayscale
  image and odd sizes.

Images are 128 x 256 (Cityscapes and Lost&Found) or odd sizes near 100 px (COCO).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

REPO = Path(__file__).resolve().parent.parent
H, W = 128, 256

# ------------------------------------------------------------------------------------------ Cityscapes

CITYSCAPES_CITIES = {"train": ("aachen", "bochum"), "val": ("frankfurt", "lindau"), "test": ("berlin",)}


def _rect(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


def cityscapes_objects(rng: np.random.Generator, test: bool = False) -> list[dict]:
    """Polygons of one frame, drawn in order (later ones on top), as the annotation tool stores them."""
    if test:  # the download's test labels hold only the ego vehicle and the rectification border
        return [{"label": "ego vehicle", "polygon": _rect(0, H - 12, W, H)}]
    objs = [
        {"label": "sky", "polygon": _rect(0, 0, W, 30)},
        {"label": "building", "polygon": _rect(0, 20, W, 70)},
        {"label": "vegetation", "polygon": [[150, 25], [200, 15], [240, 40], [230, 70], [160, 70]]},
        {"label": "sidewalk", "polygon": _rect(0, 70, W, 80)},
        {"label": "road", "polygon": _rect(0, 80, W, H)},
        {"label": "pole", "polygon": _rect(60, 30, 63, 80)},
        {"label": "traffic sign", "polygon": _rect(55, 25, 68, 34)},
        {"label": "guard rail", "polygon": _rect(200, 72, W, 78)},  # ignoreInEval: VOID in panoptic GT
    ]
    for k in range(2):  # two car instances
        x = float(rng.integers(10 + 110 * k, 70 + 110 * k))
        objs.append({"label": "car", "polygon": _rect(x, 78, x + 40, 100)})
    x = float(rng.integers(100, 140))
    objs.append({"label": "person", "polygon": [[x, 60], [x + 8, 60], [x + 10, 95], [x - 2, 95]]})
    objs.append({"label": "cargroup", "polygon": _rect(180, 96, 250, 110)})     # crowd: no instance ids
    objs.append({"label": "persongroup", "polygon": _rect(20, 55, 40, 72)})     # crowd
    objs.append({"label": "caravan", "polygon": _rect(100, 100, 130, 112)})     # thing ignored in eval
    objs.append({"label": "license plate", "polygon": _rect(25, 92, 35, 96)})  # id -1: not drawn by ids
    objs.append({"label": "ego vehicle", "polygon": _rect(0, H - 8, W, H)})
    return objs


def _image_from_labels(label_ids: np.ndarray, colours: dict[int, tuple], rng: np.random.Generator) -> np.ndarray:
    """An RGB picture whose regions follow the label image (class colour + noise)."""
    rgb = np.zeros((*label_ids.shape, 3), np.float32)
    for lab in np.unique(label_ids):
        rgb[label_ids == lab] = colours.get(int(lab), (90, 90, 90))
    rgb += rng.normal(0, 12, rgb.shape)
    return np.clip(rgb, 0, 255).astype(np.uint8)


def build_cityscapes(root: Path, seed: int = 0) -> Path:
    """``root/cityscapes``: the layout of ``leftImg8bit_trainvaltest.zip`` + ``gtFine_trainvaltest.zip``."""
    from cityscapesscripts.helpers.labels import labels
    from cityscapesscripts.preparation.json2instanceImg import json2instanceImg
    from cityscapesscripts.preparation.json2labelImg import json2labelImg

    colours = {lb.id: lb.color for lb in labels}
    base = root / "cityscapes"
    rng = np.random.default_rng(seed)
    for split, cities in CITYSCAPES_CITIES.items():
        for city in cities:
            gt_dir, img_dir = base / "gtFine" / split / city, base / "leftImg8bit" / split / city
            gt_dir.mkdir(parents=True, exist_ok=True)
            img_dir.mkdir(parents=True, exist_ok=True)
            for frame in range(1 if split == "test" else 2):
                stem = f"{city}_{frame:06d}_{19 + 10 * frame:06d}"
                poly = gt_dir / f"{stem}_gtFine_polygons.json"
                poly.write_text(json.dumps({"imgHeight": H, "imgWidth": W,
                                            "objects": cityscapes_objects(rng, split == "test")}, indent=1))
                json2labelImg(str(poly), str(gt_dir / f"{stem}_gtFine_labelIds.png"), "ids")
                json2labelImg(str(poly), str(gt_dir / f"{stem}_gtFine_color.png"), "color")
                json2instanceImg(str(poly), str(gt_dir / f"{stem}_gtFine_instanceIds.png"), "ids")
                label_ids = np.asarray(Image.open(gt_dir / f"{stem}_gtFine_labelIds.png"))
                Image.fromarray(_image_from_labels(label_ids, colours, rng)).save(img_dir / f"{stem}_leftImg8bit.png")
    return base


# ------------------------------------------------------------------------------------------ Lost&Found

# (location, frame stem, obstacles as (labelId, instance value or None for the plain labelId, box)).
LOSTANDFOUND_FRAMES = [
    ("02_Hanns_Klemm_Str_44", "02_Hanns_Klemm_Str_44_000000_000080",
     [(3, 3000, (40, 90, 60, 105)), (3, 3001, (150, 88, 175, 104)), (31, 31000, (100, 100, 110, 110))]),
    ("02_Hanns_Klemm_Str_44", "02_Hanns_Klemm_Str_44_000000_000090", None),  # all-zero labelIds
    ("04_Maurener_Weg_8", "04_Maurener_Weg_8_000001_000030",
     [(4, None, (30, 95, 55, 110)), (4, None, (160, 92, 190, 108)), (23, 23000, (100, 85, 120, 100))]),
    ("15_Rechbergstr_Deckenpfronn", "15_Rechbergstr_Deckenpfronn_000002_000040",
     [(41, 41000, (60, 70, 75, 110)), (7, 7000, (170, 95, 190, 110))]),
    # a bicycle sequence that LostAndFound-testNoKnown leaves out by name, and the sequence after
    # another one it leaves out (10_Schlossberg_9_000004), which it keeps
    ("01_Hanns_Klemm_Str_45", "01_Hanns_Klemm_Str_45_000006_000050", [(23, 23000, (90, 85, 130, 110))]),
    ("10_Schlossberg_9", "10_Schlossberg_9_000005_000030", [(5, 5000, (120, 90, 140, 105))]),
]
LOSTANDFOUND_TRUTH = {  # unknown segments per protocol, for the frames kept by it
    "all_obstacles": {"02_Hanns_Klemm_Str_44_000000_000080": 3, "04_Maurener_Weg_8_000001_000030": 3,
                      "15_Rechbergstr_Deckenpfronn_000002_000040": 2, "01_Hanns_Klemm_Str_45_000006_000050": 1,
                      "10_Schlossberg_9_000005_000030": 1},
    "no_known": {"02_Hanns_Klemm_Str_44_000000_000080": 2, "04_Maurener_Weg_8_000001_000030": 2,
                 "15_Rechbergstr_Deckenpfronn_000002_000040": 1, "01_Hanns_Klemm_Str_45_000006_000050": 0,
                 "10_Schlossberg_9_000005_000030": 1},
    # LostAndFound-testNoKnown: no all-zero frame, no children's location, no listed bicycle sequence
    "smiyc_no_known": {"02_Hanns_Klemm_Str_44_000000_000080": 3, "04_Maurener_Weg_8_000001_000030": 3,
                       "10_Schlossberg_9_000005_000030": 1},
}


def build_lostandfound(root: Path, seed: int = 0) -> Path:
    """``root/lostandfound``: the layout of ``leftImg8bit.zip`` + ``gtCoarse.zip`` (test split)."""
    base = root / "lostandfound"
    rng = np.random.default_rng(seed)
    for loc, stem, obstacles in LOSTANDFOUND_FRAMES:
        gt_dir, img_dir = base / "gtCoarse" / "test" / loc, base / "leftImg8bit" / "test" / loc
        gt_dir.mkdir(parents=True, exist_ok=True)
        img_dir.mkdir(parents=True, exist_ok=True)
        labels = Image.new("L", (W, H), 0)
        inst = Image.new("I", (W, H), 0)  # saved as a 16-bit PNG, as the release's
        if obstacles is not None:
            ImageDraw.Draw(labels).rectangle((0, 75, W, H - 10), fill=1)  # free space
            ImageDraw.Draw(inst).rectangle((0, 75, W, H - 10), fill=1)
            for lab, value, (x0, y0, x1, y1) in obstacles:
                ImageDraw.Draw(labels).rectangle((x0, y0, x1, y1), fill=lab)
                ImageDraw.Draw(inst).rectangle((x0, y0, x1, y1), fill=lab if value is None else value)
        labels.save(gt_dir / f"{stem}_gtCoarse_labelIds.png")
        inst.save(gt_dir / f"{stem}_gtCoarse_instanceIds.png")
        arr = np.asarray(labels)
        colours = {0: (70, 70, 70), 1: (128, 64, 128)}
        Image.fromarray(_image_from_labels(arr, colours, rng)).save(img_dir / f"{stem}_leftImg8bit.png")
    return base


# ------------------------------------------------------------------------------------------ COCO

COCO_SAMPLE = REPO / "tests" / "data" / "coco_panoptic_sample"
# Generated images: (split, image id, (height, width), grayscale, [(category name, box, iscrowd)]).
COCO_IMAGES = [
    ("train", 1, (96, 128), False, [("person", (10, 20, 40, 90), 0), ("car", (60, 50, 120, 90), 0)]),
    ("train", 2, (101, 133), False, [("dog", (30, 30, 90, 95), 0), ("person", (95, 10, 125, 80), 1)]),
    ("train", 3, (120, 90), True, [("car", (5, 60, 60, 110), 0), ("dog", (50, 20, 85, 70), 0)]),
    ("train", 4, (96, 128), False, [("toaster", (20, 20, 70, 70), 0), ("person", (80, 10, 120, 90), 0)]),
    ("val", 11, (97, 131), False, [("person", (15, 10, 50, 85), 0), ("hair drier", (70, 30, 110, 70), 0)]),
    ("val", 12, (75, 119), True, [("car", (10, 30, 70, 70), 0), ("person", (80, 5, 110, 60), 1)]),
    ("val", 13, (110, 100), False, [("dog", (20, 40, 80, 100), 0), ("toaster", (60, 5, 95, 35), 0)]),
]
COCO_STUFF = ("sky-other-merged", "grass-merged")


def build_coco(root: Path, seed: int = 0) -> Path:
    """``root/coco``: the official layout (``{train,val}2017/``, ``panoptic_{train,val}2017/``,
    ``annotations/panoptic_{train,val}2017.json``), the two real val2017 images included."""
    from panopticapi.utils import IdGenerator, id2rgb

    categories = json.loads((REPO / "hyp2former" / "data" / "coco" / "panoptic_coco_categories.json").read_text())
    by_name = {c["name"]: c for c in categories}
    base = root / "coco"
    rng = np.random.default_rng(seed)
    data = {s: {"info": {}, "licenses": [], "images": [], "annotations": [], "categories": categories}
            for s in ("train", "val")}
    for split in ("train", "val"):
        for sub in (f"{split}2017", f"panoptic_{split}2017"):
            (base / sub).mkdir(parents=True, exist_ok=True)
    (base / "annotations").mkdir(parents=True, exist_ok=True)
    for split, image_id, (h, w), gray, things in COCO_IMAGES:
        ids = IdGenerator({c["id"]: c for c in categories})
        pan = np.zeros((h, w), np.uint32)
        placed = []  # (segment id, category id, iscrowd), drawn in order: later ones cover earlier ones
        sky = np.zeros((h, w), bool)
        sky[: h // 2] = True
        regions = [(sky, COCO_STUFF[0], 0), (~sky, COCO_STUFF[1], 0)]
        for name, (x0, y0, x1, y1), crowd in things:
            m = np.zeros((h, w), bool)
            m[y0:y1, x0:x1] = True
            regions.append((m, name, crowd))
        for mask, name, crowd in regions:
            sid = ids.get_id(by_name[name]["id"])
            pan[mask] = sid
            placed.append((sid, by_name[name]["id"], crowd))
        segs = []
        for sid, cat, crowd in placed:
            ys, xs = np.nonzero(pan == sid)
            if len(ys):
                segs.append({"id": int(sid), "category_id": cat, "iscrowd": crowd, "area": len(ys),
                             "bbox": [int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1),
                                      int(ys.max() - ys.min() + 1)]})
        colour = {c["id"]: tuple(c["color"]) for c in categories}
        colours = {s["id"]: colour[s["category_id"]] for s in segs}
        img = _image_from_labels(pan.astype(np.int64), colours, rng)
        stem = f"{image_id:012d}"
        pil = Image.fromarray(img).convert("L") if gray else Image.fromarray(img)
        pil.save(base / f"{split}2017" / f"{stem}.jpg", quality=92)
        Image.fromarray(id2rgb(pan)).save(base / f"panoptic_{split}2017" / f"{stem}.png")
        data[split]["images"].append({"id": image_id, "file_name": f"{stem}.jpg", "height": h, "width": w})
        data[split]["annotations"].append({"image_id": image_id, "file_name": f"{stem}.png", "segments_info": segs})
    sample = json.loads((COCO_SAMPLE / "annotations" / "panoptic_val2017.json").read_text())
    data["val"]["images"] += sample["images"]
    data["val"]["annotations"] += sample["annotations"]
    for img in sample["images"]:
        shutil.copy(COCO_SAMPLE / "val2017" / img["file_name"], base / "val2017")
    for ann in sample["annotations"]:
        shutil.copy(COCO_SAMPLE / "panoptic_val2017" / ann["file_name"], base / "panoptic_val2017")
    for split, d in data.items():
        (base / "annotations" / f"panoptic_{split}2017.json").write_text(json.dumps(d))
    return base


def build_all(root: Path) -> Path:
    """All three replicas under ``root`` (the ``DETECTRON2_DATASETS`` of the tests)."""
    build_cityscapes(root)
    build_lostandfound(root)
    build_coco(root)
    return root
