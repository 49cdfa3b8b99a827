"""Open-world COCO panoptic (paper Table 3): lazy registration of the split's datasets.

The files are produced by ``datasets/prepare_coco_openworld.py`` from the official COCO
panoptic annotations under ``$DETECTRON2_DATASETS/coco``. Importing ``hyp2former`` registers
the names without reading anything; using one whose files are absent raises an error naming
the expected path. Known classes: the 117 of the official list minus
``splits/coco_openworld_unknown.txt``; ``unknown`` is one extra thing category.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

from .panoptic import UNKNOWN_CATEGORY, datasets_root, panoptic_metadata, register_panoptic_dataset

__all__ = ["coco_categories", "coco_openworld_unknown", "coco_openworld_metadata", "register_coco_openworld",
           "UNKNOWN_CATEGORY"]

SPLITS = {
    # name suffix: (image folder, panoptic PNG folder (the official one: ids are unchanged), json,
    # images of the split built from the complete release)
    "train_panoptic_ow": ("train2017", "panoptic_train2017", "panoptic_train2017_openworld.json", 98112),
    "val_panoptic_ow_open": ("val2017", "panoptic_val2017", "panoptic_val2017_openworld_open.json", 827),
    "val_panoptic_ow_closed": ("val2017", "panoptic_val2017", "panoptic_val2017_openworld_closed.json", 4173),
}
PREPARE = "python datasets/prepare_coco_openworld.py --coco-root $DETECTRON2_DATASETS/coco"
LAYOUT = """  coco/
    train2017/*.jpg  val2017/*.jpg
    annotations/panoptic_{train,val}2017.json  panoptic_{train,val}2017/*.png   (official)
    annotations/panoptic_train2017_openworld.json                              (prepared)
    annotations/panoptic_val2017_openworld_{open,closed}.json                  (prepared)
  Prepare with: python datasets/prepare_coco_openworld.py --coco-root $DETECTRON2_DATASETS/coco"""


def _data(*parts: str) -> Path:
    return Path(str(resources.files("hyp2former").joinpath("data", *parts)))


def coco_categories() -> list[dict]:
    """The official 133 COCO panoptic categories (with supercategories)."""
    return json.loads(_data("coco", "panoptic_coco_categories.json").read_text())


def coco_openworld_unknown(path: str | Path | None = None) -> list[str]:
    """Unknown class names of the open-world split (a data file, COCO's spellings)."""
    p = Path(path) if path else _data("splits", "coco_openworld_unknown.txt")
    names = [ln.strip() for ln in p.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    valid = {c["name"] for c in coco_categories() if c["isthing"]}
    bad = [n for n in names if n not in valid]
    if bad:
        raise ValueError(f"{p}: {bad} are not COCO thing classes")
    return names


def coco_openworld_metadata() -> dict:
    unknown = set(coco_openworld_unknown())
    known = [c for c in coco_categories() if c["name"] not in unknown]
    meta = panoptic_metadata(known, unknown=UNKNOWN_CATEGORY)
    meta["hierarchy"] = "coco_openworld_h4.yaml"
    meta["held_out_classes"] = {c["id"]: c["name"] for c in coco_categories() if c["name"] in unknown}
    return meta


def register_coco_openworld(root: str | Path | None = None) -> list[str]:
    """Register ``coco_2017_{train_panoptic_ow, val_panoptic_ow_open, val_panoptic_ow_closed}``."""
    base = Path(root) if root else datasets_root() / "coco"
    meta = coco_openworld_metadata()
    names = []
    for suffix, (img, pan, js, count) in SPLITS.items():
        name = f"coco_2017_{suffix}"
        fixes = {"image folder": f"extract {img}.zip into {base}",
                 "panoptic PNG folder": f"extract annotations/{pan}.zip (inside panoptic_annotations_trainval2017.zip) "
                                        f"into {base}",
                 "panoptic JSON": PREPARE}
        register_panoptic_dataset(name, meta, base / img, base / pan, base / "annotations" / js, layout=LAYOUT,
                                  fixes=fixes, expected_images=count)
        names.append(name)
    return names
