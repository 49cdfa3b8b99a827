"""Cityscapes panoptic and Lost&Found in detectron2's catalogs; their label space, files and
registrations are :mod:`hyp2former_data.cityscapes` (no torch).

Hyp2Former registers its own Cityscapes names, ``cityscapes_fine_panoptic_{train,val}_ow``;
detectron2's ``cityscapes_fine_panoptic_*`` names are left as detectron2 defines them.
"""

from __future__ import annotations

from pathlib import Path

from hyp2former_data.cityscapes import cityscapes_registrations, lostandfound_registration
from hyp2former_data.protocols import LOSTANDFOUND_DEFAULT_PROTOCOL

from ..core.panoptic import register

__all__ = ["register_cityscapes_panoptic", "register_lostandfound"]


def register_cityscapes_panoptic(root: str | Path | None = None) -> list[str]:
    """Register ``cityscapes_fine_panoptic_{train,val}_ow`` (data under ``root``, default
    ``$DETECTRON2_DATASETS/cityscapes``; :func:`hyp2former_data.cityscapes.cityscapes_registrations`)."""
    regs = cityscapes_registrations(root)
    for reg in regs:
        register(reg)
    return [reg.name for reg in regs]


def register_lostandfound(root: str | Path | None = None, split: str = "test",
                          protocol: str = LOSTANDFOUND_DEFAULT_PROTOCOL, name: str | None = None) -> str:
    """Register a prepared Lost&Found split and protocol (:func:`hyp2former_data.cityscapes.lostandfound_registration`);
    returns its name. The protocol's name is in the metadata (``gt_protocol``) and every evaluation prints it."""
    reg = lostandfound_registration(root, split, protocol, name)
    register(reg)
    return reg.name
