"""One registration call for every open-world panoptic dataset (COCO panoptic format).

:func:`register_openworld_panoptic` builds a dataset's registration
(:func:`hyp2former_data.registration.openworld_registration`: the metadata, the hierarchy checked
against the categories when it is called; the rules of held-out classes are there) and puts it in
detectron2's catalogs. The shipped datasets (``shapes_ow``, open-world COCO and EOPSN's COCO
protocols, Cityscapes, Lost&Found) register through it; a user's dataset does the same, from
Python or from a description file that a config names (:mod:`.description`, ``DATASETS.REGISTER``).
"""

from __future__ import annotations

import os
from typing import Any

from hyp2former_data.registration import SPLIT_ROLES, openworld_registration

from .panoptic import register

__all__ = ["SPLIT_ROLES", "register_openworld_panoptic"]


def register_openworld_panoptic(name: str, *paths: str | os.PathLike | None, **options: Any) -> dict:
    """Register ``name`` (lazily: images and PNGs are read when it is used) and return its metadata.

    The arguments are :func:`hyp2former_data.registration.openworld_registration`'s: the image
    folder, the panoptic PNG folder and the JSON (or ``files=``), ``hierarchy=``, and the optional
    ``unknown_classes``, ``categories``, ``unknown_category``, ``split_role``, ``gt_protocol`` and
    ``metadata``; the checks are made now, before anything is registered.
    """
    reg = openworld_registration(name, *paths, **options)
    register(reg)
    return reg.meta
