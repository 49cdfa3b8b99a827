"""Open-world COCO panoptic, the Hyp2Former split (paper Table 3) and EOPSN's K5 / K10 / K20
protocols: their files, class lists and registrations, with no torch.

The files are produced by ``datasets/prepare_coco_openworld.py [--protocol P]`` from the official
COCO panoptic annotations under ``$DETECTRON2_DATASETS/coco``. Importing ``hyp2former`` registers
the names (``hyp2former.data.register_coco_openworld``) without reading anything; using one whose
files are absent raises an error naming the expected path. Known classes: the official 133 minus
the protocol's unknown list (``splits/coco_openworld_unknown.txt``,
``splits/eopsn_unknown_k{5,10,20}.txt``); ``unknown`` is one extra thing category. Every name is
an :func:`.registration.openworld_registration`.
"""

from __future__ import annotations

import json
from pathlib import Path

from .categories import UNKNOWN_CATEGORY, read_class_list
from .metadata import openworld_metadata
from .packaged import packaged
from .panoptic_files import DatasetFiles, datasets_root
from .protocols import COCO_PROTOCOLS, EOPSN_KS
from .registration import Registration, openworld_registration

__all__ = ["COCO_PROTOCOLS", "EOPSN_KS", "coco_categories", "coco_hierarchy", "coco_openworld_unknown",
           "coco_openworld_metadata", "coco_openworld_registrations", "eopsn_splits", "UNKNOWN_CATEGORY"]

SPLITS = {
    # name suffix: (image folder, panoptic PNG folder (the official one: ids are unchanged), json,
    # images of the split built from the complete release)
    "train_panoptic_ow": ("train2017", "panoptic_train2017", "panoptic_train2017_openworld.json", 98112),
    "val_panoptic_ow_open": ("val2017", "panoptic_val2017", "panoptic_val2017_openworld_open.json", 827),
    "val_panoptic_ow_closed": ("val2017", "panoptic_val2017", "panoptic_val2017_openworld_closed.json", 4173),
}
SPLIT_ROLES = {"train_panoptic_ow": "train", "val_panoptic_ow_open": "report", "val_panoptic_ow_closed": "report"}
# EOPSN's protocols (Hwang et al., CVPR 2021): K % of the 80 thing classes unknown, every training
# image kept with those classes VOID, every val image scored at once (known things / unknown / stuff);
# the Ks are EOPSN_KS (.protocols).
def eopsn_splits(k: int) -> dict[str, tuple[str, str, str, int]]:
    """Name suffix -> (image folder, PNG folder, JSON, full-release image count) of EOPSN's K-protocol."""
    return {f"train_panoptic_eopsn_k{k}": ("train2017", "panoptic_train2017", f"panoptic_train2017_eopsn_k{k}.json",
                                           118287),
            f"val_panoptic_eopsn_k{k}": ("val2017", "panoptic_val2017", f"panoptic_val2017_eopsn_k{k}.json", 5000)}


PREPARE = "python datasets/prepare_coco_openworld.py --coco-root $DETECTRON2_DATASETS/coco"
LAYOUT = """  coco/
    train2017/*.jpg  val2017/*.jpg
    annotations/panoptic_{train,val}2017.json  panoptic_{train,val}2017/*.png   (official)
    annotations/panoptic_train2017_openworld.json                              (prepared)
    annotations/panoptic_val2017_openworld_{open,closed}.json                  (prepared)
    annotations/panoptic_{train,val}2017_eopsn_k{5,10,20}.json                 (prepared, --protocol eopsn_kK)
  Prepare with: python datasets/prepare_coco_openworld.py --coco-root $DETECTRON2_DATASETS/coco [--protocol P]"""


def coco_categories() -> list[dict]:
    """The official 133 COCO panoptic categories (with supercategories)."""
    return json.loads(packaged("coco", "panoptic_coco_categories.json").read_text())


def coco_openworld_unknown(path: str | Path | None = None, protocol: str = "hyp2former") -> list[str]:
    """Unknown class names of a COCO protocol (``hyp2former``: the paper's 16; ``eopsn_kK``: EOPSN's
    lists), or of a list file ``path``; COCO's spellings."""
    if path:
        p = Path(path)
    elif protocol == "hyp2former":
        p = packaged("splits", "coco_openworld_unknown.txt")
    elif protocol in COCO_PROTOCOLS:
        p = packaged("splits", f"{protocol.replace('eopsn_k', 'eopsn_unknown_k')}.txt")
    else:
        raise ValueError(f"unknown COCO protocol {protocol!r}; choose one of {list(COCO_PROTOCOLS)}")
    names = read_class_list(p)
    valid = {c["name"] for c in coco_categories() if c["isthing"]}
    bad = [n for n in names if n not in valid]
    if bad:
        raise ValueError(f"{p}: {bad} are not COCO thing classes")
    return names


def coco_openworld_metadata(protocol: str = "hyp2former") -> dict:
    """Metadata of a COCO protocol's datasets (hierarchy checked; :func:`.metadata.openworld_metadata`)."""
    return openworld_metadata(coco_categories(), coco_hierarchy(protocol), coco_openworld_unknown(protocol=protocol),
                              UNKNOWN_CATEGORY, f"coco {protocol}")


def coco_hierarchy(protocol: str = "hyp2former") -> str:
    """The packaged H4 file of a protocol: COCO's supercategories, its unknown classes held out."""
    return "coco_openworld_h4.yaml" if protocol == "hyp2former" else f"coco_{protocol}_h4.yaml"


def coco_openworld_registrations(root: str | Path | None = None, protocol: str = "hyp2former") -> list[Registration]:
    """A COCO protocol's names: ``coco_2017_{train_panoptic_ow, val_panoptic_ow_open,
    val_panoptic_ow_closed}`` (``hyp2former``), ``coco_2017_{train,val}_panoptic_eopsn_kK`` (``eopsn_kK``),
    with data under ``root`` (default ``$DETECTRON2_DATASETS/coco``)."""
    base = Path(root) if root else datasets_root() / "coco"
    if protocol == "hyp2former":
        splits, roles, prepare, gt = SPLITS, SPLIT_ROLES, PREPARE, ""
    else:
        k = int(protocol.removeprefix("eopsn_k"))
        splits = eopsn_splits(k)
        roles = {s: ("train" if s.startswith("train") else "report") for s in splits}
        prepare, gt = f"{PREPARE} --protocol {protocol}", f"EOPSN K{k}"
    categories, unknown = coco_categories(), coco_openworld_unknown(protocol=protocol)  # read once for every split
    regs = []
    for suffix, (img, pan, js, count) in splits.items():
        name = f"coco_2017_{suffix}"
        fixes = {"image folder": f"extract {img}.zip into {base}",
                 "panoptic PNG folder": f"extract annotations/{pan}.zip (inside panoptic_annotations_trainval2017.zip) "
                                        f"into {base}",
                 "panoptic JSON": prepare}
        files = DatasetFiles(base / img, base / pan, base / "annotations" / js, layout=LAYOUT, fixes=fixes,
                             expected_images=count)
        regs.append(openworld_registration(name, files=files, hierarchy=coco_hierarchy(protocol),
                                           unknown_classes=unknown, categories=categories, split_role=roles[suffix],
                                           gt_protocol=gt))
    return regs
