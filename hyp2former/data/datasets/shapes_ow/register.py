"""Registration of ``shapes_ow`` splits in detectron2's catalogs (generated on first use)."""

from __future__ import annotations

import os
from pathlib import Path

from hyp2former_data.metadata import openworld_metadata
from hyp2former_data.panoptic_files import DatasetFiles, datasets_root

from ...core.openworld import register_openworld_panoptic
from .generator import SPLITS, ShapesOWSpec, generate_shapes_ow, load_categories

__all__ = ["FIRST_IMAGES", "register_shapes_ow", "register_shapes_ow_first", "shapes_ow_metadata"]

FIRST_IMAGES = 32  # images of the `shapes_ow_first32_*` datasets (the regression gate's subset)

ROLES = {"train": "train", "val_closed": "report", "val_open": "report", "val_open_tune": "tune"}
LAYOUT = """  shapes_ow/
    images/{train,val_closed,val_open,val_open_tune}/*.png
    panoptic/{train,val_closed,val_open,val_open_tune}/*.png
    annotations/panoptic_{train,val_closed,val_open,val_open_tune}.json
  (generated automatically on first use)"""


HIERARCHY = "shapes_ow.yaml"  # the default (H4); configs may name H3 / H5


def _registration() -> tuple[list[dict], list[str], dict, dict]:
    """(every category, the held-out names, the ``unknown`` category, the extra metadata) of
    every split, from ``categories.json``."""
    cats = load_categories()
    extra = {"held_out_kinds": {c["id"]: c["kind"] for c in cats["held_out"]},
             "clutter_dataset_ids": [c["id"] for c in cats["stuff"] if c.get("clutter")]}
    return (cats["things"] + cats["stuff"] + cats["held_out"], [c["name"] for c in cats["held_out"]],
            cats["unknown"], extra)


def shapes_ow_metadata() -> dict:
    """Metadata shared by every split: 20 known things, 8 stuff, and `unknown`.

    Beyond the panoptic keys: ``hierarchy`` (the default H4 file), ``held_out_classes``
    (dataset id -> name), ``held_out_kinds`` (dataset id -> ``within`` / ``outside``) and
    ``clutter_dataset_ids`` (the amorphous clutter stuff classes), which the open-set
    evaluator uses to report the two kinds of unknowns apart and false unknowns on clutter.
    """
    categories, held_out, unknown, extra = _registration()
    return {**openworld_metadata(categories, HIERARCHY, held_out, unknown, "shapes_ow"), **extra}


def register_shapes_ow(
    prefix: str = "shapes_ow", root: str | os.PathLike | None = None,
    spec: ShapesOWSpec = ShapesOWSpec(),
) -> list[str]:
    """Register ``<prefix>_<split>`` for every split of ``spec`` (``train``, ``val_closed``,
    ``val_open``, ``val_open_tune``).

    ``root`` defaults to ``$DETECTRON2_DATASETS/shapes_ow`` (the variable is read when this
    runs, i.e. at ``import hyp2former`` for the default names). Returns the names.
    """
    categories, held_out, unknown, extra = _registration()
    base = Path(root) if root is not None else datasets_root() / "shapes_ow"
    names = []
    for split in SPLITS:
        if not spec.count(split):
            continue
        name = f"{prefix}_{split}"
        files = DatasetFiles(base / "images" / split, base / "panoptic" / split,
                             base / "annotations" / f"panoptic_{split}.json", layout=LAYOUT,
                             prepare=lambda: generate_shapes_ow(base, spec))
        register_openworld_panoptic(name, files=files, hierarchy=HIERARCHY, unknown_classes=held_out, categories=categories,
                                    unknown_category=unknown, split_role=ROLES[split], metadata=extra)
        names.append(name)
    return names


def register_shapes_ow_first(n: int = FIRST_IMAGES, root: str | os.PathLike | None = None) -> list[str]:
    """Register ``shapes_ow_first<n>_val_closed`` and ``shapes_ow_first<n>_val_open``: the first
    ``n`` images of those splits, byte-identical to the full splits' (every image is drawn from
    its own seed), rendered in seconds under ``$DETECTRON2_DATASETS/shapes_ow_first<n>``. Quick
    checks and the zoo's regression gate use them (``DATASETS.TEST '("shapes_ow_first32_val_closed",)'``)."""
    from dataclasses import replace

    spec = replace(ShapesOWSpec(), num_images=(("val_closed", n), ("val_open", n)))
    prefix = f"shapes_ow_first{n}"
    return register_shapes_ow(prefix, root=root if root is not None else datasets_root() / prefix, spec=spec)
