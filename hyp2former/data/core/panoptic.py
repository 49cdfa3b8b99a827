"""Registration of COCO-panoptic-format datasets in detectron2's catalogs: the files and their
reading are :mod:`hyp2former_data.panoptic_files` (no torch); every registration is also recorded
in :mod:`hyp2former_data.registration`'s table, which ``tools/check_data.py`` reads.
"""

from __future__ import annotations

import os

from detectron2.data import DatasetCatalog, MetadataCatalog

from hyp2former_data.panoptic_files import DatasetFiles
from hyp2former_data.registration import Registration, record

__all__ = ["register_panoptic_dataset", "register"]


def register_panoptic_dataset(
    name: str,
    meta: dict,
    image_root: str | os.PathLike | None = None,
    panoptic_root: str | os.PathLike | None = None,
    json_file: str | os.PathLike | None = None,
    *,
    files: DatasetFiles | None = None,
    evaluator_type: str = "hyp2former_panoptic",
) -> None:
    """Register ``name`` lazily: nothing is read until the dataset is used.

    Args:
        meta: from :func:`panoptic_metadata` (plus e.g. ``hierarchy``).
        image_root, panoptic_root, json_file: the dataset's three paths, or
        files: its :class:`DatasetFiles` record (the paths, the image-path rule, the layout, the
            fixes, the release size and the preparation).
        evaluator_type: key in ``HYP2FORMER_EVALUATOR_REGISTRY`` chosen by the trainer.
    """
    register(Registration(name, DatasetFiles.of(files, image_root, panoptic_root, json_file), meta, evaluator_type))


def register(reg: Registration) -> None:
    """Put one :class:`~hyp2former_data.registration.Registration` in detectron2's catalogs (lazily:
    nothing is read until the dataset is used) and in the torch-free table."""
    name, files, meta = reg.name, reg.files, reg.meta
    record(reg)
    DatasetCatalog.register(name, lambda: files.load(meta, name))
    MetadataCatalog.get(name).set(
        image_root=str(files.image_root),
        panoptic_root=str(files.panoptic_root),
        panoptic_json=str(files.panoptic_json),
        evaluator_type=reg.evaluator_type,
        prepare_fixes=dict(files.fixes),
        expected_images=files.expected_images,
        **meta,
    )
