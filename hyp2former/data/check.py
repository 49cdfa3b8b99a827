"""Inspect an installed real dataset before a long run.

    python -m hyp2former.data.check coco cityscapes lostandfound [--partial]
    python -m hyp2former.data.check cityscapes_fine_panoptic_val_ow lostandfound_test_panoptic_no_known
    python -m hyp2former.data.check --register my_data/datasets.yaml my_data_train my_data_val_open

A family (``coco``, ``cityscapes``, ``lostandfound``) stands for its registered names (Lost&Found:
the protocols prepared so far). For each name: the folders and the JSON are present and parse,
every image and panoptic PNG the JSON names exists, every segment's category is one of the
dataset's, one sample per name decodes with the JSON's size, and the image count equals the
complete release's (COCO 98,112 / 827 / 4,173, Cityscapes 2,975 / 500, Lost&Found per protocol,
e.g. 1,186; ``--partial`` reports a different count without failing). detectron2's own
``cityscapes_fine_panoptic_*`` names are checked for what their loader needs (``labelTrainIds``
PNGs, no ``.`` in the path).

Each problem is one line with the command that fixes it; exit 0 when every check passes, 2 otherwise.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import hyp2former.quiet  # noqa: F401  (before detectron2: fvcore's import-time notices)

from detectron2.data import DatasetCatalog, MetadataCatalog
from PIL import Image

from .cityscapes import CITYSCAPES_SPLITS, LOSTANDFOUND_PROTOCOLS, lostandfound_name
from .coco_openworld import EOPSN_KS, eopsn_splits
from .coco_openworld import SPLITS as COCO_SPLITS
from .panoptic import DEFAULT_FIX, DatasetMissingError, datasets_root

__all__ = ["check_dataset", "main"]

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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="+", help="families (coco, cityscapes, lostandfound) or registered names")
    ap.add_argument("--partial", action="store_true", help="a subset of a release: counts are reported, not checked")
    ap.add_argument("--register", action="append", default=[], metavar="FILE",
                    help="a dataset description file (docs/CUSTOM_DATASET.md) to register first; its names "
                         "may then be checked")
    args = ap.parse_args(argv)
    import hyp2former  # noqa: F401  (registers the datasets)

    from .description import register_datasets_from_file
    from .openworld_split import OpenWorldSpecError

    for path in args.register:
        try:
            register_datasets_from_file(path)
        except (OpenWorldSpecError, ValueError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2

    failed = False
    for family in args.names:
        for name in family_names(family):
            problems, notes = check_dataset(name, args.partial)
            for line in notes:
                print(f"ok: {line}" if not problems else f"note: {line}")
            for line in problems:
                print(f"error: {line}", file=sys.stderr)
            failed |= bool(problems)
    return 2 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
