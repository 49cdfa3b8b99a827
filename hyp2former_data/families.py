"""The built-in real-dataset families as registrations (no torch): open-world COCO under every
protocol, Cityscapes, and Lost&Found under every protocol. ``import hyp2former`` registers them in
detectron2's catalogs (with the generated ``shapes_ow`` splits); ``tools/check_data.py`` reads them
without it."""

from __future__ import annotations

from .cityscapes import cityscapes_registrations, lostandfound_registration
from .coco import coco_openworld_registrations
from .protocols import COCO_PROTOCOLS, LOSTANDFOUND_PROTOCOLS
from .registration import Registration

__all__ = ["builtin_registrations"]


def builtin_registrations() -> list[Registration]:
    """Every built-in real dataset's registration, data under ``$DETECTRON2_DATASETS`` (read now)."""
    regs = [reg for protocol in COCO_PROTOCOLS for reg in coco_openworld_registrations(protocol=protocol)]
    regs += cityscapes_registrations()
    regs += [lostandfound_registration(protocol=protocol) for protocol in LOSTANDFOUND_PROTOCOLS]
    return regs
