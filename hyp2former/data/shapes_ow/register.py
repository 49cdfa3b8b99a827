"""Registration of ``shapes_ow`` splits in detectron2's catalogs (generated on first use)."""

from __future__ import annotations

import os
from pathlib import Path

from ..panoptic import datasets_root, panoptic_metadata, register_panoptic_dataset
from .generator import SPLITS, ShapesOWSpec, generate_shapes_ow, load_categories

__all__ = ["register_shapes_ow", "shapes_ow_metadata"]

LAYOUT = """  shapes_ow/
    images/{train,val_closed,val_open}/*.png
    panoptic/{train,val_closed,val_open}/*.png
    annotations/panoptic_{train,val_closed,val_open}.json
  (generated automatically on first use)"""


def shapes_ow_metadata() -> dict:
    """Metadata shared by every split: 9 known things, 3 stuff, and `unknown`."""
    cats = load_categories()
    meta = panoptic_metadata(cats["things"] + cats["stuff"], unknown=cats["unknown"])
    meta["hierarchy"] = "shapes_ow.yaml"
    meta["held_out_classes"] = {c["id"]: c["name"] for c in cats["held_out"]}
    return meta


def register_shapes_ow(
    prefix: str = "shapes_ow", root: str | os.PathLike | None = None,
    spec: ShapesOWSpec = ShapesOWSpec(),
) -> list[str]:
    """Register ``<prefix>_train``, ``<prefix>_val_closed`` and ``<prefix>_val_open``.

    ``root`` defaults to ``$DETECTRON2_DATASETS/shapes_ow`` (the variable is read when this
    runs, i.e. at ``import hyp2former`` for the default names). Returns the names.
    """
    meta = shapes_ow_metadata()
    base = Path(root) if root is not None else datasets_root() / "shapes_ow"
    names = []
    for split in SPLITS:
        name = f"{prefix}_{split}"
        register_panoptic_dataset(
            name, meta,
            image_root=base / "images" / split,
            panoptic_root=base / "panoptic" / split,
            json_file=base / "annotations" / f"panoptic_{split}.json",
            prepare=lambda: generate_shapes_ow(base, spec),
            layout=LAYOUT,
        )
        names.append(name)
    return names
