"""Datasets described in a file: reading a description into registrations, with no torch
(``hyp2former.data.register_datasets_from_file`` puts them in detectron2's catalogs, and every
tool that loads a config naming the file in ``DATASETS.REGISTER`` does so). A description::

    root: $DETECTRON2_DATASETS/widgets      # the dataset's folder; relative: to this file's folder
    categories: annotations/panoptic_all.json   # optional: a JSON listing every class (known and unknown),
                                            # or a pre-split open JSON whose held_out_categories names them
    hierarchy: widgets_h3.yaml              # relative to this file, or a packaged file name
    unknown_classes: [gizmo]                # held-out thing classes (or unknown_classes_file: FILE)
    datasets:
      widgets_train:    {images: images/train, panoptic: panoptic/train, json: annotations/widgets_train.json,
                         role: train}
      widgets_val_open: {images: images/val, panoptic: panoptic/val, json: annotations/widgets_val_open.json,
                         role: report}

Paths under ``datasets`` are relative to ``root``; ``$VARS`` expand (``$DETECTRON2_DATASETS`` to
its value, or ``./datasets`` when unset). ``role`` is one of :data:`.registration.SPLIT_ROLES`.
Every name is an :func:`.registration.openworld_registration` (the hierarchy is checked then).
Reading the same file again replaces its own names; a name that something else registered is
refused.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

import yaml

from .categories import OpenWorldSpecError, read_class_list
from .panoptic_files import DatasetFiles, datasets_root
from .registration import Registration, openworld_registration, registered

__all__ = ["DatasetDescriptionError", "expand", "read_description"]

TOP_KEYS = {"root", "categories", "hierarchy", "unknown_classes", "unknown_classes_file", "datasets", "protocol"}
DATASET_KEYS = {"images", "panoptic", "json", "role", "protocol", "expected_images"}


class DatasetDescriptionError(OpenWorldSpecError):
    """A description file (or a ``DATASETS.REGISTER`` entry) is malformed; names the file and the key."""


def expand(text: str) -> str:
    """``text`` with ``$DETECTRON2_DATASETS`` (its value, or ``datasets``), other ``$VARS`` and ``~`` expanded."""
    text = str(text)
    for var in ("${DETECTRON2_DATASETS}", "$DETECTRON2_DATASETS"):
        text = text.replace(var, str(datasets_root()))
    return os.path.expandvars(os.path.expanduser(text))


def _under(base: Path, text: str) -> Path:
    p = Path(expand(text))
    return p if p.is_absolute() else base / p


def _read(path: Path) -> dict:
    try:
        text = path.read_text()
        data = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (OSError, ValueError, yaml.YAMLError) as e:
        raise DatasetDescriptionError(f"{path}: cannot read the dataset description ({e})") from None
    if not isinstance(data, dict):
        raise DatasetDescriptionError(f"{path}: a dataset description is a mapping (keys: {sorted(TOP_KEYS)})")
    return data


_OWNER: dict[str, str] = {}  # name -> the description file whose registration was read last


def _taken_in_table(name: str) -> bool:
    return registered(name) is not None


def read_description(path: str | os.PathLike, taken: Callable[[str], bool] = _taken_in_table) -> list[Registration]:
    """Every dataset of a description file (module docstring) as a registration, each hierarchy
    checked. A name for which ``taken`` is true (default: recorded in this process's table) is
    refused unless this file's registrations were read before; nothing is registered here."""
    path = Path(path).resolve()
    d = _read(path)
    bad = sorted(set(d) - TOP_KEYS)
    if bad:
        raise DatasetDescriptionError(f"{path}: unknown key(s) {bad}; the keys are {sorted(TOP_KEYS)}")
    for key in ("hierarchy", "datasets"):
        if key not in d:
            raise DatasetDescriptionError(f"{path}: the key '{key}' is missing (docs/CUSTOM_DATASET.md)")
    if not isinstance(d["datasets"], dict) or not d["datasets"]:
        raise DatasetDescriptionError(f"{path}: 'datasets' maps each name to its images / panoptic / json")
    here = path.parent
    root = _under(here, d.get("root", "."))
    hierarchy = d["hierarchy"]
    h_path = _under(here, hierarchy)
    hierarchy = str(h_path) if h_path.is_file() else str(hierarchy)
    unknown = d.get("unknown_classes") or []
    if "unknown_classes_file" in d:
        unknown = list(unknown) + read_class_list(_under(here, d["unknown_classes_file"]))
    if not isinstance(unknown, list) or not all(isinstance(u, str) for u in unknown):
        raise DatasetDescriptionError(f"{path}: 'unknown_classes' is a list of class names")
    if unknown and "categories" not in d:
        raise DatasetDescriptionError(
            f"{path}: 'unknown_classes' needs 'categories': a JSON that lists every class, the unknown ones "
            "included (the original annotation file, or the <prefix>_split.json that tools/make_openworld_split.py "
            "writes), or, for data that comes already split, its open JSON whose held_out_categories names them; "
            "the training JSON no longer names the unknown classes")
    categories = _under(root, d["categories"]) if "categories" in d else None
    regs = []
    for name, spec in d["datasets"].items():
        if not isinstance(spec, dict):
            raise DatasetDescriptionError(f"{path}: dataset '{name}': expected a mapping with images / panoptic / json")
        bad = sorted(set(spec) - DATASET_KEYS)
        missing = sorted({"images", "panoptic", "json"} - set(spec))
        if bad or missing:
            raise DatasetDescriptionError(f"{path}: dataset '{name}': "
                                          + (f"unknown key(s) {bad}" if bad else f"missing key(s) {missing}")
                                          + f"; the keys are {sorted(DATASET_KEYS)}")
        owner = _OWNER.get(name)
        if taken(name) and owner != str(path):
            raise DatasetDescriptionError(
                f"{path}: dataset '{name}' is already registered "
                f"({f'by {owner}' if owner else 'by Hyp2Former or detectron2'}); choose another name")
        js = _under(root, spec["json"])
        if categories is None and not js.is_file():  # its categories are read now: say where it was looked for
            raise DatasetDescriptionError(f"{path}: dataset '{name}': its json {js} does not exist; correct 'json' of "
                                          f"'{name}' or 'root:' ({root}), or make it with "
                                          "tools/make_openworld_split.py (docs/CUSTOM_DATASET.md)")
        fix = (f"make it with tools/make_openworld_split.py (docs/CUSTOM_DATASET.md), or correct 'json' of '{name}' "
               f"or 'root:' ({root}) in {path}")
        files = DatasetFiles(_under(root, spec["images"]), _under(root, spec["panoptic"]), js,
                             layout=f"  as described in {path}", expected_images=spec.get("expected_images"),
                             fixes={"panoptic JSON": fix, "image folder": f"correct 'images' of '{name}' or "
                                                                          f"'root:' ({root}) in {path}",
                                    "panoptic PNG folder": f"correct 'panoptic' of '{name}' or 'root:' ({root}) in "
                                                           f"{path}"})
        regs.append(openworld_registration(name, files=files, hierarchy=hierarchy, unknown_classes=unknown,
                                           categories=categories, split_role=spec.get("role", ""),
                                           gt_protocol=spec.get("protocol", d.get("protocol", ""))))
    for reg in regs:
        _OWNER[reg.name] = str(path)
    return regs
