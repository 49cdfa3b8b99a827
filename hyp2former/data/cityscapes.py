"""Cityscapes label space (from cityscapesscripts, the official label table).

``CITYSCAPES_CLASSES``: the 19 train classes in trainId order (contiguous ids 0..18);
``CITYSCAPES_THINGS``: those with instances. Dataset registration and mappers for Cityscapes
and Lost&Found build on these.
"""

from __future__ import annotations

from pathlib import Path

from cityscapesscripts.helpers.labels import labels as _labels

from .panoptic import UNKNOWN_CATEGORY, datasets_root, panoptic_metadata, register_panoptic_dataset

__all__ = ["CITYSCAPES_CLASSES", "CITYSCAPES_THINGS", "cityscapes_categories", "register_cityscapes_extras",
           "register_lostandfound"]


def cityscapes_categories() -> list[dict]:
    """The 19 train classes as COCO-panoptic-style categories (``id`` = Cityscapes labelId)."""
    train = sorted((lb for lb in _labels if lb.trainId not in (255, -1) and not lb.ignoreInEval),
                   key=lambda lb: lb.trainId)
    return [{"id": lb.id, "name": lb.name, "isthing": int(lb.hasInstances), "color": list(lb.color),
             "supercategory": lb.category} for lb in train]


CITYSCAPES_CLASSES = [c["name"] for c in cityscapes_categories()]
CITYSCAPES_THINGS = [c["name"] for c in cityscapes_categories() if c["isthing"]]


CITYSCAPES_PANOPTIC = ("cityscapes_fine_panoptic_train", "cityscapes_fine_panoptic_val")


def register_cityscapes_extras() -> None:
    """Add Hyp2Former's keys to detectron2's own Cityscapes panoptic datasets' metadata.

    detectron2 registers ``cityscapes_fine_panoptic_{train,val}`` (data prepared by
    cityscapesscripts' ``createPanopticImgs``; contiguous ids = trainIds, the order of
    ``CITYSCAPES_CLASSES``). Here they gain ``known_classes``, ``thing_ids``, the default
    hierarchy (H4) and the ``unknown`` class, which Lost&Found's GT uses.
    """
    from detectron2.data import MetadataCatalog

    k = len(CITYSCAPES_CLASSES)
    for name in CITYSCAPES_PANOPTIC:
        meta = MetadataCatalog.get(name)
        if getattr(meta, "known_classes", None) is not None:
            continue
        meta.set(
            known_classes=list(CITYSCAPES_CLASSES),
            thing_ids=[i for i, n in enumerate(CITYSCAPES_CLASSES) if n in CITYSCAPES_THINGS],
            hierarchy="cityscapes_h4.yaml",
            unknown_contiguous_id=k + 1,
            unknown_dataset_id=UNKNOWN_CATEGORY["id"],
            unknown_color=tuple(UNKNOWN_CATEGORY["color"]),
        )


LOSTANDFOUND_LAYOUT = """  lostandfound/
    leftImg8bit/test/<sequence>/*_leftImg8bit.png      (official)
    gtCoarse/test/<sequence>/*_gtCoarse_{labelIds,instanceIds}.png   (official)
    panoptic_test/*.png, annotations/panoptic_lostandfound_test.json
  Prepare with: python datasets/prepare_lostandfound.py"""


def register_lostandfound(root: str | Path | None = None, split: str = "test", name: str | None = None) -> str:
    """Register ``name`` (default ``lostandfound_<split>_panoptic``) in the Cityscapes label space
    (+ ``unknown``), with data under ``root`` (default ``$DETECTRON2_DATASETS/lostandfound``)."""
    base = Path(root) if root else datasets_root() / "lostandfound"
    meta = panoptic_metadata(cityscapes_categories(), unknown=UNKNOWN_CATEGORY)
    meta["hierarchy"] = "cityscapes_h4.yaml"
    name = name or f"lostandfound_{split}_panoptic"
    register_panoptic_dataset(
        name, meta, base / "leftImg8bit" / split, base / f"panoptic_{split}",
        base / "annotations" / f"panoptic_lostandfound_{split}.json", layout=LOSTANDFOUND_LAYOUT,
    )
    return name
