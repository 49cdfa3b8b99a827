"""What registering an open-world panoptic dataset means, with no torch: its files, its metadata
(the hierarchy checked against the categories) and its split's role, as one
:class:`Registration`; and the table of the registrations made in this process.

:func:`openworld_registration` takes a dataset's three parts (an image folder, a folder of
panoptic PNGs, a JSON), its class hierarchy and its unknown (held-out) classes, checks the
hierarchy against the categories *when it is called* (every known class placed once, things
under ``object``, stuff under ``background``; errors name the dataset, the file and the node)
and builds the metadata that training, evaluation, the demo and export read.
``hyp2former.data.register_openworld_panoptic`` puts the result in detectron2's catalogs; the
built-in families (:mod:`.coco`, :mod:`.cityscapes`) and description files (:mod:`.description`)
are lists of registrations, so ``tools/check_data.py`` reads the same records without detectron2.

Held-out classes: a segment of a held-out class in a JSON is loaded as ``unknown`` (contiguous
id ``K + 1``) with its class in ``original_category_id``, so an un-split annotation file can be
evaluated open-world directly; the split tool (:mod:`.openworld_split`) writes JSONs where this
is already done. Data that comes already split names its held-out classes in its open JSON's
``held_out_categories`` (:func:`~.categories.read_held_out`): registration reads them from the
categories file (or, with none given, from the dataset's own JSON), so they need not be listed in
``unknown_classes`` and every tool names them. A category named ``unknown`` in the categories is
the open-set unknown class, whatever its id.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

from .categories import UNKNOWN_CATEGORY, OpenWorldSpecError, read_coco_json, read_held_out
from .hierarchy import HierarchyError
from .metadata import openworld_metadata
from .panoptic_files import DatasetFiles

__all__ = ["SPLIT_ROLES", "Registration", "openworld_registration", "record", "registered"]

SPLIT_ROLES = {
    "": "not stated",
    "train": "training",
    "tune": "choosing settings (thresholds, K): tools/tune_mining.py accepts it",
    "report": "reporting results: nothing is ever chosen on it (tools/tune_mining.py refuses it)",
}


@dataclass(frozen=True)
class Registration:
    """One dataset name: its files, its metadata (:func:`~.metadata.panoptic_metadata`'s keys
    and the rest the model reads) and the evaluator the trainer builds for it."""

    name: str
    files: DatasetFiles
    meta: dict
    evaluator_type: str = "hyp2former_panoptic"


_TABLE: dict[str, Registration] = {}


def record(reg: Registration) -> None:
    """Enter ``reg`` in this process's table (replacing a registration of the same name)."""
    _TABLE[reg.name] = reg


def registered(name: str) -> Registration | None:
    """The registration of ``name`` recorded in this process, or None."""
    return _TABLE.get(name)


def _categories_from(source: Sequence[dict] | str | os.PathLike, what: str) -> tuple[list[dict], list[dict]]:
    """(categories, held-out categories) of a list or a JSON file (its ``held_out_categories``)."""
    if isinstance(source, (str, os.PathLike)):
        data = read_coco_json(source, what, ("categories",))
        return data["categories"], read_held_out(data, f"{what} {source}")
    return list(source), []


def openworld_registration(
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
) -> Registration:
    """The registration of ``name``: its metadata built and its hierarchy checked now.

    Args:
        image_root, panoptic_root, panoptic_json: the image folder, the panoptic PNG folder and
            the JSON; or
        files: the dataset's :class:`~.panoptic_files.DatasetFiles` record (its three paths and
            the rest its registration needs: the image-path rule, layout, fixes, release size and
            preparation).
        categories: the category list (or a COCO panoptic JSON whose ``categories`` and
            ``held_out_categories`` it is); default: the dataset JSON's own, read now. It must
            name the held-out classes, so a training JSON from which they were removed cannot
            serve: pass the original annotation file, the split's record, or (data that comes
            already split) the open JSON whose ``held_out_categories`` names them.
        split_role: one of :data:`SPLIT_ROLES` (``tune`` / ``report`` guard the tuning tools).
        gt_protocol: the evaluation protocol's name, printed beside every result on this dataset.
        metadata: extra metadata keys (e.g. ``held_out_kinds``).
        hierarchy, unknown_classes, unknown_category: as in :func:`~.metadata.openworld_metadata`.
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
    return Registration(name, files, meta)
