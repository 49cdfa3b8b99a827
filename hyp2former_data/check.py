"""The checks of an installed dataset, one registered name at a time (:func:`check_dataset`) and
the names a family stands for (:func:`family_names`), with no torch: a name's files and metadata
are its :class:`~.registration.Registration` (the built-in families, description files, and
whatever ``hyp2former`` registered in this process). The command and what it checks, in words:
:mod:`.check_cli` (``python tools/check_data.py --help``)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from PIL import Image

from hyp2former_eval.files import read_id_png
from hyp2former_eval.ground_truth import PanopticFilesError, check_ground_truth

from .cityscapes import CITYSCAPES_SPLITS, LOSTANDFOUND_PROTOCOLS, lostandfound_name
from .coco import EOPSN_KS, eopsn_splits
from .coco import SPLITS as COCO_SPLITS
from .families import builtin_registrations
from .panoptic_files import DEFAULT_FIX, DatasetMissingError, datasets_root
from .registration import Registration, record, registered

__all__ = ["check_dataset", "family_names", "record_builtins", "registration_of"]

DETECTRON2_CITYSCAPES = {"cityscapes_fine_panoptic_train": "train", "cityscapes_fine_panoptic_val": "val"}


def record_builtins() -> None:
    """Record the built-in families' registrations that this process has not recorded yet."""
    for reg in builtin_registrations():
        if registered(reg.name) is None:
            record(reg)


def registration_of(name: str) -> Registration | None:
    """The registration of ``name``: recorded in this process (a description file read, or
    ``hyp2former`` imported), else a built-in family's (recorded now), else the ones ``import
    hyp2former`` makes (the generated ``shapes_ow`` splits; this loads torch), else None."""
    if registered(name) is None:
        record_builtins()
    if registered(name) is None:
        import hyp2former  # noqa: F401  (its import registers the rest, recording each)
    return registered(name)


def _prepared(name: str) -> bool:
    reg = registration_of(name)
    return reg is not None and Path(reg.files.panoptic_json).is_file()


def family_names(family: str) -> list[str]:
    """The registered names a family stands for (Lost&Found: the prepared protocols, else the default)."""
    if family == "coco":  # the paper's split, and EOPSN's protocols where prepared
        eopsn = [f"coco_2017_{s}" for k in EOPSN_KS for s in eopsn_splits(k)]
        return [f"coco_2017_{s}" for s in COCO_SPLITS] + [n for n in eopsn if _prepared(n)]
    if family == "cityscapes":
        return [name for name, _ in CITYSCAPES_SPLITS.values()]
    if family == "lostandfound":
        names = [lostandfound_name("test", p) for p in LOSTANDFOUND_PROTOCOLS]
        return [n for n in names if _prepared(n)] or names[:1]
    return [family]


def _fix(reg: Registration, part: str) -> str:
    return reg.files.fixes.get(part) or DEFAULT_FIX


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
                    "CITYSCAPES_DATASET=$DETECTRON2_DATASETS/cityscapes .venv/bin/csCreateTrainIdLabelImgs, or " + fix]
    return []


SHOWN = 5  # problems of one kind listed per dataset; the rest counted
PROGRESS_S = 10.0  # a progress line at least this often


def _record_problems(rec: dict, reg: Registration, name: str) -> list[tuple[str, str]]:
    """``(kind, line)`` of every defect of one record whose image and PNG exist: the image's and
    the PNG's sizes against the JSON's images entry, and the PNG's ids against ``segments_info``
    (every listed segment has pixels, every ``area`` is its pixel count;
    :func:`~hyp2former_eval.ground_truth.check_ground_truth`). Ids the PNG has and the list
    leaves out are VOID (EOPSN's training rule writes such files on purpose), not a defect."""
    size = (rec["height"], rec["width"])
    where = f"{name}: image {rec['image_id']}"
    try:
        with Image.open(rec["file_name"]) as im:  # the header: no pixel is decoded
            w, h = im.size
    except (OSError, SyntaxError) as e:
        return [("image", f"{where}: {rec['file_name']} does not decode ({e}); replace it from the download")]
    out = []
    if (h, w) != size:
        out.append(("image size", f"{where}: {rec['file_name']} is {w}x{h}, the JSON's images entry says "
                                  f"{size[1]}x{size[0]}; replace the image, or correct its images entry in "
                                  f"{reg.files.panoptic_json}"))
    try:
        ids = read_id_png(rec["pan_seg_file_name"])
    except PanopticFilesError as e:
        return out + [("png", f"{where}: {e}; write it again: {_fix(reg, 'panoptic PNG folder')}")]
    if ids.shape != size:
        return out + [("png size", f"{where}: the panoptic PNG {rec['pan_seg_file_name']} is {ids.shape[1]}x"
                                   f"{ids.shape[0]}, its image and images entry {size[1]}x{size[0]}; write the PNG "
                                   f"again at its image's size: {_fix(reg, 'panoptic PNG folder')}")]
    present, counts = np.unique(ids, return_counts=True)
    pixels = dict(zip(present.tolist(), counts.tolist()))
    listed = {seg["id"] for seg in rec["segments_info"]}
    absent = sorted(i for i in listed if i not in pixels)
    if absent:
        out.append(("segment ids", f"{where}: segments_info lists segment(s) {absent[:5]} that "
                                   f"{rec['pan_seg_file_name']} has no pixel of; remove them from "
                                   f"{reg.files.panoptic_json}, or write the PNG again"))
    try:
        seen = [seg for seg in rec["segments_info"] if seg["id"] in pixels]  # the absent ones are named above
        check_ground_truth(ids.shape, seen, png=rec["pan_seg_file_name"], where=where, pixels=pixels)
    except PanopticFilesError as e:
        out.append(("areas", f"{e}; correct the area in {reg.files.panoptic_json}, or write the JSON again"))
    return out


def check_dataset(name: str, partial: bool = False, progress: bool = False) -> tuple[list[str], list[str]]:
    """(problems, notes) of one registered dataset, every record read; each problem is one line
    with its fix (at most :data:`SHOWN` of one kind, the rest counted). ``progress``: a line with
    the count, rate and ETA at least every 10 s."""
    if name in DETECTRON2_CITYSCAPES:
        problems = check_detectron2_cityscapes(name)
        if problems:
            return problems, []
        name = CITYSCAPES_SPLITS[DETECTRON2_CITYSCAPES[name]][0]
    reg = registration_of(name)
    if reg is None:
        return [f"{name}: not a registered dataset (families: coco, cityscapes, lostandfound)"], []
    try:
        records = reg.files.load(reg.meta, name)
    except DatasetMissingError as e:
        return [str(e).split(". Expected layout")[0].replace("\n", " ")], []
    except KeyError as e:  # UnknownCategoryError: a segment's category is not the dataset's
        return [f"{name}: {e.args[0]}; prepare it again: {_fix(reg, 'panoptic JSON')}"], []
    problems: list[str] = []
    for key, part in (("file_name", "image folder"), ("pan_seg_file_name", "panoptic PNG folder")):
        missing = [r[key] for r in records if not Path(r[key]).is_file()]
        if missing:
            more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
            problems.append(f"{name}: {missing[0]}{more} missing; to make it: {_fix(reg, part)}")
    found: dict[str, list[str]] = {}
    start = last = time.perf_counter()
    present = [r for r in records if Path(r["file_name"]).is_file() and Path(r["pan_seg_file_name"]).is_file()]
    for i, rec in enumerate(present, 1):
        for kind, line in _record_problems(rec, reg, name):
            found.setdefault(kind, []).append(line)
        now = time.perf_counter()
        if progress and (now - last >= PROGRESS_S or i == len(present)) and now - start >= PROGRESS_S:
            rate = i / (now - start)
            eta = (len(present) - i) / rate
            print(f"[check] {name}: {i:,}/{len(present):,} records, {rate:.1f}/s, ETA {eta:.0f} s", flush=True)
            last = now
    for lines in found.values():
        problems += lines[:SHOWN]
        if len(lines) > SHOWN:
            problems.append(f"{name}: {len(lines) - SHOWN} more like the line above")
    notes: list[str] = []
    expected = reg.files.expected_images
    if expected is not None and len(records) != expected:
        line = f"{name}: {len(records):,} images, the complete release gives {expected:,}"
        if partial:
            notes.append(line + " (--partial: not an error)")
        else:
            problems.append(line + f"; complete the download, then: {_fix(reg, 'panoptic JSON')}")
    protocol = reg.meta.get("gt_protocol")
    notes.append(f"{name}: {len(records):,} images, every record read" + (f", protocol {protocol}" if protocol else ""))
    return problems, notes
