"""The checks of an installed dataset, one registered name at a time (:func:`check_dataset`) and
the names a family stands for (:func:`family_names`). The command and what it checks, in words:
:mod:`.check_cli` (``python tools/check_data.py --help``)."""

from __future__ import annotations

from pathlib import Path

from detectron2.data import DatasetCatalog, MetadataCatalog
from PIL import Image

from ..core.panoptic import DEFAULT_FIX, DatasetMissingError, datasets_root
from ..datasets.cityscapes import CITYSCAPES_SPLITS, LOSTANDFOUND_PROTOCOLS, lostandfound_name
from ..datasets.coco_openworld import EOPSN_KS, eopsn_splits
from ..datasets.coco_openworld import SPLITS as COCO_SPLITS

__all__ = ["check_dataset", "family_names"]

DETECTRON2_CITYSCAPES = {"cityscapes_fine_panoptic_train": "train", "cityscapes_fine_panoptic_val": "val"}


def family_names(family: str) -> list[str]:
    """The registered names a family stands for (Lost&Found: the prepared protocols, else the default)."""
    if family == "coco":  # the paper's split, and EOPSN's protocols where prepared
        eopsn = [f"coco_2017_{s}" for k in EOPSN_KS for s in eopsn_splits(k)]
        return [f"coco_2017_{s}" for s in COCO_SPLITS] + [
            n for n in eopsn if Path(MetadataCatalog.get(n).panoptic_json).is_file()]
    if family == "cityscapes":
        return [name for name, _ in CITYSCAPES_SPLITS.values()]
    if family == "lostandfound":
        names = [lostandfound_name("test", p) for p in LOSTANDFOUND_PROTOCOLS]
        prepared = [n for n in names if Path(MetadataCatalog.get(n).panoptic_json).is_file()]
        return prepared or names[:1]
    return [family]


def _fix(meta, part: str) -> str:
    return (getattr(meta, "prepare_fixes", None) or {}).get(part) or DEFAULT_FIX


def check_detectron2_cityscapes(name: str) -> list[str]:
    """What detectron2's own loader of ``name`` needs beyond the panoptic files."""
    split = DETECTRON2_CITYSCAPES[name]
    root = datasets_root() / "cityscapes"
    fix = f"use {CITYSCAPES_SPLITS[split][0]} (Hyp2Former's registration of the same files)"
    if "." in str(root):
        return [f"{name}: detectron2's loader cuts image paths at the first '.', and '{root}' has one; {fix}, "
                "or move the data to a path without '.'"]
    gt = root / "gtFine" / split
    images = sorted((root / "leftImg8bit" / split).glob("*/*_leftImg8bit.png"))
    if images:
        first = images[0]
        want = gt / first.parent.name / first.name.replace("_leftImg8bit.png", "_gtFine_labelTrainIds.png")
        if not want.is_file():
            return [f"{name}: {want} is missing (detectron2's loader needs it); make it with "
                    "CITYSCAPES_DATASET=$DETECTRON2_DATASETS/cityscapes csCreateTrainIdLabelImgs, or " + fix]
    return []


def check_dataset(name: str, partial: bool = False) -> tuple[list[str], list[str]]:
    """(problems, notes) of one registered dataset; each problem is one line with its fix."""
    if name in DETECTRON2_CITYSCAPES:
        problems = check_detectron2_cityscapes(name)
        if problems:
            return problems, []
        name = CITYSCAPES_SPLITS[DETECTRON2_CITYSCAPES[name]][0]
    if name not in DatasetCatalog.list():
        return [f"{name}: not a registered dataset (families: coco, cityscapes, lostandfound)"], []
    meta = MetadataCatalog.get(name)
    try:
        records = DatasetCatalog.get(name)
    except DatasetMissingError as e:
        return [str(e).split(". Expected layout")[0].replace("\n", " ")], []
    except KeyError as e:
        return [f"{name}: {e.args[0]}; prepare it again: {_fix(meta, 'panoptic JSON')}"], []
    problems: list[str] = []
    for key, part in (("file_name", "image folder"), ("pan_seg_file_name", "panoptic PNG folder")):
        missing = [r[key] for r in records if not Path(r[key]).is_file()]
        if missing:
            more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
            problems.append(f"{name}: {missing[0]}{more} missing; to make it: {_fix(meta, part)}")
    notes: list[str] = []
    sample = next((r for r in records if Path(r["file_name"]).is_file() and Path(r["pan_seg_file_name"]).is_file()),
                  None)
    if sample is not None:
        for key in ("file_name", "pan_seg_file_name"):
            try:
                with Image.open(sample[key]) as im:
                    im.load()
                    size = im.size
            except (OSError, SyntaxError) as e:
                problems.append(f"{name}: {sample[key]} does not decode ({e}); replace it from the download")
                continue
            if size != (sample["width"], sample["height"]):
                problems.append(f"{name}: {sample[key]} is {size[0]}x{size[1]}, the JSON says "
                                f"{sample['width']}x{sample['height']}; to make it again: "
                                f"{_fix(meta, 'panoptic JSON')}")
    expected = getattr(meta, "expected_images", None)
    if expected is not None and len(records) != expected:
        line = f"{name}: {len(records):,} images, the complete release gives {expected:,}"
        if partial:
            notes.append(line + " (--partial: not an error)")
        else:
            problems.append(line + f"; complete the download, then: {_fix(meta, 'panoptic JSON')}")
    protocol = getattr(meta, "gt_protocol", None)
    notes.append(f"{name}: {len(records):,} images" + (f", protocol {protocol}" if protocol else ""))
    return problems, notes
