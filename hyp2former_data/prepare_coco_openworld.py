"""The open-world COCO panoptic split's rules of files (``datasets/prepare_coco_openworld.py``, its
command: :mod:`.prepare_coco_cli`): which JSON each part of a protocol is written to and the
splitting of one official file."""

from __future__ import annotations

from .coco import SPLITS, eopsn_splits
from .openworld_split import split_train, split_val

DESCRIPTION = "COCO 2017 panoptic"

FULL = {"train": 118287, "val": 5000}
EXPECTED = {"train": SPLITS["train_panoptic_ow"][3], "val_open": SPLITS["val_panoptic_ow_open"][3]}


def split_annotations(data: dict, unknown_ids: set[int], split: str, train_rule: str = "remove",
                      with_all: bool = False) -> dict[str, dict]:
    """Open-world JSONs of one official split (``train`` or ``val``): :mod:`hyp2former_data.openworld_split`."""
    if split == "train":
        return {"train": split_train(data, unknown_ids, train_rule, DESCRIPTION)}
    return split_val(data, unknown_ids, DESCRIPTION, with_all=with_all)


# Split part -> file name: the registrations' own (coco_openworld.SPLITS / eopsn_splits).
OUT_NAMES = {"train": SPLITS["train_panoptic_ow"][2], "val_open": SPLITS["val_panoptic_ow_open"][2],
             "val_closed": SPLITS["val_panoptic_ow_closed"][2]}


def eopsn_out_names(protocol: str) -> dict[str, str]:
    """Split part -> file name of an EOPSN protocol (``eopsn_kK``): training and every val image."""
    k = int(protocol.removeprefix("eopsn_k"))
    files = eopsn_splits(k)
    return {"train": files[f"train_panoptic_eopsn_k{k}"][2], "val_all": files[f"val_panoptic_eopsn_k{k}"][2]}
