"""One registration call for every open-world panoptic dataset (COCO panoptic format).

:func:`register_openworld_panoptic` takes a dataset's three parts (an image folder, a folder of
panoptic PNGs, a JSON), its class hierarchy and its unknown (held-out) classes, checks the
hierarchy against the categories *when it is called* (every known class placed once, things
under ``object``, stuff under ``background``; errors name the dataset, the file and the node)
and sets the metadata that training, evaluation, the demo and export read. The shipped datasets
(``shapes_ow``, open-world COCO and EOPSN's COCO protocols, Cityscapes, Lost&Found) register
through it; a user's dataset does the same, from Python or from a description file that a
config names (:mod:`.description`, ``DATASETS.REGISTER``).

Held-out classes: a segment of a held-out class in a JSON is loaded as ``unknown`` (contiguous
id ``K + 1``) with its class in ``original_category_id``, so an un-split annotation file can be
evaluated open-world directly; the split tool (:mod:`hyp2former_data.openworld_split`) writes JSONs where this
is already done. Data that comes already split names its held-out classes in its open JSON's
``held_out_categories`` (:func:`~.categories.read_held_out`): registration reads them from the
categories file (or, with none given, from the dataset's own JSON), so they need not be listed in
``unknown_classes`` and every tool names them. A category named ``unknown`` in the categories is
the open-set unknown class, whatever its id.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from hyp2former_data.categories import (
    OpenWorldSpecError,
    read_coco_json,
    read_held_out,
)
from hyp2former_data.hierarchy import HierarchyError
from hyp2former_data.metadata import openworld_metadata

from .panoptic import UNKNOWN_CATEGORY, DatasetFiles, register_panoptic_dataset

__all__ = ["SPLIT_ROLES", "register_openworld_panoptic"]

SPLIT_ROLES = {
    "": "not stated",
    "train": "training",
    "tune": "choosing settings (thresholds, K): tools/tune_mining.py accepts it",
    "report": "reporting results: nothing is ever chosen on it (tools/tune_mining.py refuses it)",
}


def _categories_from(source: Sequence[dict] | str | os.PathLike, what: str) -> tuple[list[dict], list[dict]]:
    """(categories, held-out categories) of a list or a JSON file (its ``held_out_categories``)."""
    if isinstance(source, (str, os.PathLike)):
        data = read_coco_json(source, what, ("categories",))
        return data["categories"], read_held_out(data, f"{what} {source}")
    return list(source), []


def register_openworld_panoptic(
    name: str,
    image_root: str | os.PathLike | None = None,
    panoptic_root: str | os.PathLike | None = None,
    panoptic_json: str | os.PathLike | None = None,
    *,
    files: DatasetFiles | None = None,
    hierarchy: str | os.PathLike,
    unknown_classes: Sequence[str] = (),
    categories: Sequence[dict] | str | os.PathLike | None = None,
    unknown_category: dict | None = UNKNOWN_CATEGORY,
    split_role: str = "",
    gt_protocol: str = "",
    metadata: dict | None = None,
) -> dict:
    """Register ``name`` (lazily: images and PNGs are read when it is used) and return its metadata.

    Args:
        image_root, panoptic_root, panoptic_json: the image folder, the panoptic PNG folder and
            the JSON; or
        files: the dataset's :class:`~.panoptic.DatasetFiles` record (those paths and the rest
            its registration needs: the image-path rule, layout, fixes, release size and
            preparation).
        categories: the category list (or a COCO panoptic JSON whose ``categories`` and
            ``held_out_categories`` it is); default: the dataset JSON's own, read now. It must
            name the held-out classes, so a training JSON from which they were removed cannot
            serve: pass the original annotation file, the split's record, or (data that comes
            already split) the open JSON whose ``held_out_categories`` names them.
        split_role: one of :data:`SPLIT_ROLES` (``tune`` / ``report`` guard the tuning tools).
        gt_protocol: the evaluation protocol's name, printed beside every result on this dataset.
        metadata: extra metadata keys (e.g. ``held_out_kinds``).
        hierarchy, unknown_classes, unknown_category: as in :func:`openworld_metadata`.
    """
    files = DatasetFiles.of(files, image_root, panoptic_root, panoptic_json)
    if split_role not in SPLIT_ROLES:
        raise OpenWorldSpecError(f"dataset '{name}': split role {split_role!r} is not one of {sorted(SPLIT_ROLES)}")
    # the file is named for what it is: the categories the registration was given, or the dataset's JSON
    cats, held = (_categories_from(files.panoptic_json, f"dataset '{name}': its panoptic JSON (no categories given)")
                  if categories is None else _categories_from(categories, f"dataset '{name}': the categories file"))
    try:
        meta = openworld_metadata(cats, hierarchy, unknown_classes, unknown_category, name, held_out=held)
    except HierarchyError as e:
        if categories is not None or "held-out marker(s)" not in str(e):
            raise
        # the commonest cause: data that comes already split, its description without `categories:`
        raise HierarchyError(
            f"{e}; the categories were read from the dataset's own JSON {files.panoptic_json}, which does not list "
            "the held-out classes: set 'categories:' in the dataset description (categories= in Python) to the open "
            "JSON whose held_out_categories names them (e.g. the val_open JSON)") from None
    meta.update(metadata or {})
    if split_role:
        meta["split_role"] = split_role
    if gt_protocol:
        meta["gt_protocol"] = gt_protocol
    register_panoptic_dataset(name, meta, files=files)
    return meta
