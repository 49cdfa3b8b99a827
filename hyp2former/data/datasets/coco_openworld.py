"""Open-world COCO panoptic in detectron2's catalogs: the Hyp2Former split (paper Table 3) and
EOPSN's K5 / K10 / K20 protocols, whose files, class lists and registrations are
:mod:`hyp2former_data.coco` (no torch)."""

from __future__ import annotations

from pathlib import Path

from hyp2former_data.coco import coco_openworld_registrations

from ..core.panoptic import register

__all__ = ["register_coco_openworld"]


def register_coco_openworld(root: str | Path | None = None, protocol: str = "hyp2former") -> list[str]:
    """Register a COCO protocol's names (:func:`hyp2former_data.coco.coco_openworld_registrations`);
    returns them."""
    regs = coco_openworld_registrations(root, protocol)
    for reg in regs:
        register(reg)
    return [reg.name for reg in regs]
