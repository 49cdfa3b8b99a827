"""The evaluation protocols' names and rules, with no dataset code (the command-line tools read
them to list their choices before anything heavy loads): COCO's open-world protocols (the
paper's and EOPSN's) and Lost&Found's (``splits/lostandfound_protocols.yaml``)."""

from __future__ import annotations

from functools import cache

import yaml

from .packaged import packaged

__all__ = ["COCO_PROTOCOLS", "EOPSN_KS", "LOSTANDFOUND_DEFAULT_PROTOCOL", "LOSTANDFOUND_PROTOCOLS",
           "lostandfound_protocols"]

EOPSN_KS = (5, 10, 20)
COCO_PROTOCOLS = {"hyp2former": "the Hyp2Former paper's split (16 unknown classes; training images with them "
                                "removed; val split into open and closed)",
                  **{f"eopsn_k{k}": f"EOPSN's K={k} split (training images kept, unknown classes VOID; every val "
                                    "image scored: known things / unknown / stuff PQ)" for k in EOPSN_KS}}


@cache
def lostandfound_protocols() -> dict[str, dict]:
    """The Lost&Found protocols (``splits/lostandfound_protocols.yaml``): per name its
    ``description``, ``void_label_ids``, ``exclude_prefixes`` (of frame names) and full-release ``frames``."""
    return yaml.safe_load(packaged("splits", "lostandfound_protocols.yaml").read_text())


LOSTANDFOUND_PROTOCOLS = tuple(lostandfound_protocols())
LOSTANDFOUND_DEFAULT_PROTOCOL = "all_obstacles"
