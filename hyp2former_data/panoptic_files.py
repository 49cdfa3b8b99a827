"""COCO-panoptic-format datasets: where their files are (:class:`DatasetFiles`) and reading them
into detectron2's dataset dicts (:func:`load_panoptic_json`), with no torch.

Every panoptic dataset of the project (``shapes_ow``, COCO, Cityscapes, the Lost&Found
conversion, a user's) is a folder of images, a folder of panoptic PNGs and a JSON in COCO
panoptic format. ``hyp2former.data.register_panoptic_dataset`` puts one in detectron2's catalog;
``tools/check_data.py`` reads the same records without it.

Contiguous ids: known classes take ``0..K-1`` in the order of the category list (things and
stuff interleaved as listed); ``K`` is the model's no-object index; the ``unknown`` class, if the
dataset has one, takes ``K + 1``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from hyp2former_eval.user_errors import UserInputError

from .categories import UNKNOWN_CATEGORY

__all__ = [
    "UNKNOWN_CATEGORY",
    "DatasetFiles",
    "DatasetMissingError",
    "DEFAULT_FIX",
    "UnknownCategoryError",
    "datasets_root",
    "load_panoptic_json",
]


class DatasetMissingError(UserInputError, FileNotFoundError):
    """A registered dataset's files are not where the registration expects them."""


class UnknownCategoryError(UserInputError, KeyError):
    """A segment of a dataset's JSON has a category that its categories do not list."""

    def __str__(self) -> str:  # KeyError's str() would quote the message
        return str(self.args[0])


def datasets_root() -> Path:
    """``$DETECTRON2_DATASETS`` (default ``./datasets``)."""
    return Path(os.environ.get("DETECTRON2_DATASETS", "datasets"))


DEFAULT_FIX = "prepare the data as datasets/README.md says"  # where a registration names no command


def _missing(what: str, path: Path, name: str, layout: str, fix: str = "") -> DatasetMissingError:
    """The missing-data error: what is missing where, the command that makes it, the layout (when
    the registration gives one) and the advice that applies to the path as registered."""
    fix = fix or DEFAULT_FIX
    root = datasets_root().resolve()
    path = Path(path)
    if not path.is_absolute():
        where = (f"'{path}' is relative: it is looked up from the current folder ({Path.cwd()}); run from the folder "
                 "it is relative to, or register an absolute path")
    elif path.resolve().is_relative_to(root):
        where = (f"it lies under $DETECTRON2_DATASETS (now '{datasets_root()}'); if the data lies elsewhere, set "
                 "DETECTRON2_DATASETS to the folder that holds it")
    else:
        where = (f"it is an absolute path outside $DETECTRON2_DATASETS (now '{datasets_root()}'), which does not "
                 "move it: correct the path where the dataset is registered")
    text = f"dataset '{name}': {what} not found at '{path}'; to make it: {fix}. The path: {where}."
    if layout.strip():
        text += f" Expected layout:\n{layout}"
    return DatasetMissingError(text)


ImagePath = Callable[[dict], str]
"""A dataset's rule from a JSON ``images`` entry to the image's path relative to the image root
(default: its ``file_name``; Cityscapes adds the city folder)."""


@dataclass(frozen=True)
class DatasetFiles:
    """Where a COCO-panoptic-format dataset's files are, and what to say when they are not.

    Attributes:
        image_root / panoptic_root / panoptic_json: the image folder, the folder of panoptic
            PNGs and the JSON.
        image_path: a JSON ``images`` entry -> its image's path under ``image_root`` (default:
            its ``file_name``; Cityscapes adds the city folder).
        layout: the expected folder layout, for the missing-data error.
        fixes: per missing part (``"image folder"``, ``"panoptic PNG folder"``, ``"panoptic
            JSON"``) the command that makes it.
        expected_images: the image count of the complete release (``tools/check_data.py``
            compares against it).
        prepare: called before the files are read (e.g. generating ``shapes_ow`` on first use).
    """

    image_root: str | os.PathLike
    panoptic_root: str | os.PathLike
    panoptic_json: str | os.PathLike
    image_path: ImagePath | None = None
    layout: str = ""
    fixes: Mapping[str, str] = field(default_factory=dict)
    expected_images: int | None = None
    prepare: Callable[[], None] | None = None

    @classmethod
    def of(cls, files: DatasetFiles | None, image_root: str | os.PathLike | None = None,
           panoptic_root: str | os.PathLike | None = None, panoptic_json: str | os.PathLike | None = None
           ) -> DatasetFiles:
        """``files`` itself, or the record of the three paths (one or the other)."""
        paths = (image_root, panoptic_root, panoptic_json)
        if files is not None:
            if any(p is not None for p in paths):
                raise TypeError("give a DatasetFiles record (files=...) or the three paths, not both")
            return files
        if any(p is None for p in paths):
            raise TypeError("give files=DatasetFiles(...), or the image folder, the panoptic PNG folder and the JSON")
        return cls(*paths)

    def load(self, meta: dict, name: str = "") -> list[dict]:
        """The dataset's records (:func:`load_panoptic_json`), after :attr:`prepare`."""
        if self.prepare is not None:
            self.prepare()
        return _load(self, meta, name)


def load_panoptic_json(
    json_file: str | os.PathLike,
    image_root: str | os.PathLike,
    panoptic_root: str | os.PathLike,
    meta: dict,
    name: str = "",
) -> list[dict]:
    """Read a COCO panoptic JSON into detectron2 dataset dicts (:meth:`DatasetFiles.load` reads a
    whole record: its image-path rule and the missing-data advice too).

    Each record has ``file_name``, ``image_id``, ``height``, ``width``, ``pan_seg_file_name``
    and ``segments_info`` (``id``, contiguous ``category_id``, ``isthing``, ``iscrowd``, ``area``
    and, where the JSON has it, ``original_category_id``).

    Raises:
        DatasetMissingError: a folder or the JSON is absent (message names the path,
            the expected layout and ``DETECTRON2_DATASETS``).
        KeyError: a segment's category is neither known, nor ``unknown``, nor held out.
    """
    return _load(DatasetFiles(image_root, panoptic_root, json_file), meta, name)


def _load(files: DatasetFiles, meta: dict, name: str) -> list[dict]:
    json_file, image_root, panoptic_root = Path(files.panoptic_json), Path(files.image_root), Path(files.panoptic_root)
    fixes, layout, image_path = files.fixes, files.layout, files.image_path
    for what, p, present in (("image folder", image_root, image_root.is_dir()),
                             ("panoptic JSON", json_file, json_file.is_file()),
                             ("panoptic PNG folder", panoptic_root, panoptic_root.is_dir())):
        if not present:
            raise _missing(what, p, name, layout, fixes.get(what, ""))
    try:
        with open(json_file) as f:
            data = json.load(f)
    except json.JSONDecodeError as e:
        raise DatasetMissingError(
            f"dataset '{name}': {json_file} is not valid JSON ({e}); to make it again: "
            f"{fixes.get('panoptic JSON') or DEFAULT_FIX}") from None
    images = {img["id"]: img for img in data["images"]}
    contiguous = {**meta["thing_dataset_id_to_contiguous_id"], **meta["stuff_dataset_id_to_contiguous_id"]}
    things = set(meta["thing_dataset_id_to_contiguous_id"])
    unknown_id = meta.get("unknown_dataset_id")
    # Held-out classes in an un-split file are `unknown` (their class kept), as the split writes them.
    held = set(meta.get("held_out_classes") or {}) if unknown_id is not None else set()
    records = []
    for ann in data["annotations"]:
        img = images[ann["image_id"]]
        segs = []
        for s in ann["segments_info"]:
            cat = s["category_id"]
            if cat == unknown_id and unknown_id is not None:
                cid, isthing = meta["unknown_contiguous_id"], True
            elif cat in held and cat not in contiguous:
                cid, isthing = meta["unknown_contiguous_id"], True
                s = {**s, "original_category_id": cat}
            elif cat in contiguous:
                cid, isthing = contiguous[cat], cat in things
            else:
                raise UnknownCategoryError(
                    f"{json_file}: image {ann['image_id']} segment {s['id']} has category {cat}, which is not in "
                    f"the categories dataset '{name}' is registered with; correct the segment's category_id, or "
                    "register the dataset with a category list that has it")
            seg = {"id": s["id"], "category_id": cid, "isthing": isthing,
                   "iscrowd": s.get("iscrowd", 0), "area": s.get("area", 0)}
            if "original_category_id" in s:
                seg["original_category_id"] = s["original_category_id"]
            segs.append(seg)
        records.append(
            {
                "file_name": str(image_root / (image_path(img) if image_path else img["file_name"])),
                "image_id": ann["image_id"],
                "height": img["height"],
                "width": img["width"],
                "pan_seg_file_name": str(panoptic_root / ann["file_name"]),
                "segments_info": segs,
            }
        )
    return records
