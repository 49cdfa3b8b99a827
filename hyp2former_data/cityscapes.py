"""Cityscapes panoptic and Lost&Found: label space (cityscapesscripts' official table), files and
registrations, with no torch (``hyp2former.data`` puts them in detectron2's catalogs).

``CITYSCAPES_CLASSES``: the 19 train classes in trainId order (contiguous ids 0..18);
``CITYSCAPES_THINGS``: those with instances.

Hyp2Former registers its own Cityscapes names, ``cityscapes_fine_panoptic_{train,val}_ow``, which
read only what cityscapesscripts' ``createPanopticImgs`` writes (``gtFine/cityscapes_panoptic_<set>.json``
and its PNG folder) and the ``leftImg8bit`` images. detectron2's ``cityscapes_fine_panoptic_*``
names also need ``*_gtFine_labelTrainIds.png`` and cut their paths at the first ``.``; they are left
as detectron2 defines them. Both Cityscapes and Lost&Found metadata carry the 19 classes, the
model's no-object slot (contiguous id 19) and ``unknown`` (20).
"""

from __future__ import annotations

from pathlib import Path

from cityscapesscripts.helpers.labels import labels as _labels

from .categories import UNKNOWN_CATEGORY
from .metadata import openworld_metadata
from .panoptic_files import DatasetFiles, datasets_root
from .protocols import LOSTANDFOUND_DEFAULT_PROTOCOL, LOSTANDFOUND_PROTOCOLS, lostandfound_protocols
from .registration import Registration, openworld_registration

__all__ = ["CITYSCAPES_CLASSES", "CITYSCAPES_THINGS", "CITYSCAPES_SPLITS", "LOSTANDFOUND_PROTOCOLS",
           "cityscapes_categories", "cityscapes_metadata", "cityscapes_registrations", "lostandfound_protocols",
           "lostandfound_registration", "lostandfound_name"]


def cityscapes_categories() -> list[dict]:
    """The 19 train classes as COCO-panoptic-style categories (``id`` = Cityscapes labelId)."""
    train = sorted((lb for lb in _labels if lb.trainId not in (255, -1) and not lb.ignoreInEval),
                   key=lambda lb: lb.trainId)
    return [{"id": lb.id, "name": lb.name, "isthing": int(lb.hasInstances), "color": list(lb.color),
             "supercategory": lb.category} for lb in train]


CITYSCAPES_CLASSES = [c["name"] for c in cityscapes_categories()]
CITYSCAPES_HIERARCHY = "cityscapes_h4.yaml"  # the default (H4); configs may name H3 / H5
CITYSCAPES_THINGS = [c["name"] for c in cityscapes_categories() if c["isthing"]]
# Registered split -> (name, full-release image count).
CITYSCAPES_SPLITS = {"train": ("cityscapes_fine_panoptic_train_ow", 2975),
                     "val": ("cityscapes_fine_panoptic_val_ow", 500)}
CITYSCAPES_PREPARE = "CITYSCAPES_DATASET=$DETECTRON2_DATASETS/cityscapes .venv/bin/csCreatePanopticImgs"
CITYSCAPES_LAYOUT = f"""  cityscapes/
    leftImg8bit/{{train,val}}/<city>/*_leftImg8bit.png                 (official: leftImg8bit_trainvaltest.zip)
    gtFine/{{train,val,test}}/<city>/*_gtFine_{{labelIds,instanceIds}}.png  (official: gtFine_trainvaltest.zip)
    gtFine/cityscapes_panoptic_{{train,val}}.json, gtFine/cityscapes_panoptic_{{train,val}}/   (prepared)
  Prepare with: {CITYSCAPES_PREPARE}"""


def cityscapes_metadata() -> dict:
    """Metadata of every Cityscapes-label-space dataset: 19 known classes, no-object, ``unknown``."""
    return openworld_metadata(cityscapes_categories(), CITYSCAPES_HIERARCHY, (), UNKNOWN_CATEGORY, "cityscapes")


def cityscapes_image_path(img: dict) -> str:
    """The image of a ``createPanopticImgs`` JSON entry, relative to ``leftImg8bit/<set>``.

    That tool names the image ``<city>_<seq>_<frame>_gtFine_leftImg8bit.png`` (the instanceIds
    file's name with its suffix swapped), while the download's is ``..._leftImg8bit.png``, and
    leaves out the city folder; the city is the image id less its two numeric parts."""
    name = img["file_name"].replace("_gtFine_leftImg8bit.png", "_leftImg8bit.png")
    return f"{str(img['id']).rsplit('_', 2)[0]}/{name}"


def cityscapes_registrations(root: str | Path | None = None) -> list[Registration]:
    """``cityscapes_fine_panoptic_{train,val}_ow`` (data under ``root``, default
    ``$DETECTRON2_DATASETS/cityscapes``), in the label space of :func:`cityscapes_metadata`."""
    base = Path(root) if root else datasets_root() / "cityscapes"
    regs = []
    for split, (name, count) in CITYSCAPES_SPLITS.items():
        fixes = {
            "image folder": f"extract leftImg8bit_trainvaltest.zip into {base}",
            "panoptic JSON": CITYSCAPES_PREPARE + " (after extracting gtFine_trainvaltest.zip)",
            "panoptic PNG folder": CITYSCAPES_PREPARE,
        }
        files = DatasetFiles(base / "leftImg8bit" / split, base / "gtFine" / f"cityscapes_panoptic_{split}",
                             base / "gtFine" / f"cityscapes_panoptic_{split}.json", image_path=cityscapes_image_path,
                             layout=CITYSCAPES_LAYOUT, fixes=fixes, expected_images=count)
        regs.append(openworld_registration(name, files=files, hierarchy=CITYSCAPES_HIERARCHY,
                                           categories=cityscapes_categories(),
                                           split_role="train" if split == "train" else "report"))
    return regs


def lostandfound_name(split: str = "test", protocol: str = LOSTANDFOUND_DEFAULT_PROTOCOL) -> str:
    """The registered name of a prepared split and protocol."""
    return f"lostandfound_{split}_panoptic_{protocol}"


def lostandfound_files(root: Path, split: str, protocol: str) -> tuple[Path, Path]:
    """(PNG folder, JSON) that ``prepare_lostandfound --protocol`` writes for a split."""
    return (root / f"panoptic_{split}_{protocol}",
            root / "annotations" / f"panoptic_lostandfound_{split}_{protocol}.json")


def lostandfound_registration(root: str | Path | None = None, split: str = "test",
                               protocol: str = LOSTANDFOUND_DEFAULT_PROTOCOL, name: str | None = None) -> Registration:
    """``name`` (default :func:`lostandfound_name`) in the Cityscapes label space (+ ``unknown``),
    with data under ``root`` (default ``$DETECTRON2_DATASETS/lostandfound``).
    The protocol's name is in the metadata (``gt_protocol``) and every evaluation prints it."""
    if protocol not in lostandfound_protocols():
        raise ValueError(f"unknown Lost&Found protocol {protocol!r}; choose one of {list(LOSTANDFOUND_PROTOCOLS)}")
    base = Path(root) if root else datasets_root() / "lostandfound"
    prepare = f"python datasets/prepare_lostandfound.py --split {split} --protocol {protocol}"
    layout = f"""  lostandfound/
    leftImg8bit/{split}/<NN_location>/*_leftImg8bit.png                          (official: leftImg8bit.zip)
    gtCoarse/{split}/<NN_location>/*_gtCoarse_{{labelIds,instanceIds}}.png         (official: gtCoarse.zip)
    panoptic_{split}_{protocol}/*.png, annotations/panoptic_lostandfound_{split}_{protocol}.json   (prepared)
  Prepare with: {prepare}"""
    spec = lostandfound_protocols()[protocol]
    name = name or lostandfound_name(split, protocol)
    pngs, js = lostandfound_files(base, split, protocol)
    files = DatasetFiles(base / "leftImg8bit" / split, pngs, js, layout=layout,
                         expected_images=spec["frames"].get(split),
                         fixes={"image folder": f"extract leftImg8bit.zip into {base}", "panoptic JSON": prepare,
                                "panoptic PNG folder": prepare})
    return openworld_registration(name, files=files, hierarchy=CITYSCAPES_HIERARCHY, categories=cityscapes_categories(),
                                  split_role="report", gt_protocol=f"Lost&Found {protocol}")
