"""Datasets described in a file, registered by every tool that loads a config naming it.

A config's ``DATASETS.REGISTER`` lists description files (``.yaml`` / ``.yml`` / ``.json``) or
importable module names (imported: they register datasets themselves). Loading the config
(``hyp2former.load_config``, ``tools/train_net.py``, ``tools/demo.py``, ``tools/export_model.py``,
``tools/tune_mining.py``, ...) registers them, so no tool needs a wrapper script. A description::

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
its value, or ``./datasets`` when unset). ``role`` is one of :data:`.openworld.SPLIT_ROLES`.
Every name is registered with :func:`.openworld.register_openworld_panoptic` (the hierarchy is
checked then). Loading the same file again replaces its own names; a name that something else
registered is refused.
"""

from __future__ import annotations

import importlib
import json
import os
from pathlib import Path

import yaml
from detectron2.data import DatasetCatalog, MetadataCatalog

from hyp2former_data.categories import OpenWorldSpecError, read_class_list

from .openworld import register_openworld_panoptic
from .panoptic import DatasetFiles, datasets_root

__all__ = ["DatasetDescriptionError", "register_datasets_from_cfg", "register_datasets_from_file"]

TOP_KEYS = {"root", "categories", "hierarchy", "unknown_classes", "unknown_classes_file", "datasets", "protocol"}
DATASET_KEYS = {"images", "panoptic", "json", "role", "protocol", "expected_images"}
_OWNER: dict[str, str] = {}  # registered name -> the description file that registered it


class DatasetDescriptionError(OpenWorldSpecError):
    """A description file (or a ``DATASETS.REGISTER`` entry) is malformed; names the file and the key."""


def _expand(text: str) -> str:
    text = str(text)
    for var in ("${DETECTRON2_DATASETS}", "$DETECTRON2_DATASETS"):
        text = text.replace(var, str(datasets_root()))
    return os.path.expandvars(os.path.expanduser(text))


def _under(base: Path, text: str) -> Path:
    p = Path(_expand(text))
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


def register_datasets_from_file(path: str | os.PathLike) -> list[str]:
    """Register every dataset of a description file (module docstring); returns their names."""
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
    names = []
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
        if name in DatasetCatalog.list():
            if owner != str(path):
                raise DatasetDescriptionError(
                    f"{path}: dataset '{name}' is already registered "
                    f"({f'by {owner}' if owner else 'by Hyp2Former or detectron2'}); choose another name")
            DatasetCatalog.remove(name)
            MetadataCatalog.remove(name)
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
        register_openworld_panoptic(name, files=files, hierarchy=hierarchy, unknown_classes=unknown,
                                    categories=categories, split_role=spec.get("role", ""),
                                    gt_protocol=spec.get("protocol", d.get("protocol", "")))
        _OWNER[name] = str(path)
        names.append(name)
    return names


def register_datasets_from_cfg(cfg, config_file: str | None = None) -> list[str]:
    """Register what ``cfg.DATASETS.REGISTER`` names: description files (a path as given, else
    relative to ``config_file``'s folder) or importable modules. Returns the registered names."""
    entries = list(cfg.DATASETS.get("REGISTER", []) or [])
    names: list[str] = []
    for entry in entries:
        entry = str(entry)
        if entry.endswith((".yaml", ".yml", ".json")):
            p = Path(_expand(entry))
            if not p.is_file() and config_file and not p.is_absolute() and "://" not in config_file:
                p = Path(config_file).parent / p
            if not p.is_file():
                where = f" or beside {config_file}" if config_file else ""
                raise DatasetDescriptionError(f"DATASETS.REGISTER: the description file {entry} does not exist "
                                              f"(looked in {Path.cwd()}{where})")
            names += register_datasets_from_file(p)
        else:
            try:
                importlib.import_module(entry)
            except ImportError as e:
                raise DatasetDescriptionError(f"DATASETS.REGISTER: cannot import the module {entry!r} ({e}); an entry "
                                              "is a description file (.yaml / .json) or an importable module") from None
    return names
