"""Hyp2Former's data tools that need neither torch nor detectron2: the category lists of a
COCO-panoptic JSON (:mod:`.categories`), the open-world split rules (:mod:`.openworld_split`) and
``tools/make_openworld_split.py`` (:mod:`.split_cli`).

``import hyp2former`` registers the model and the datasets with detectron2, so nothing under
``hyp2former`` can be imported without loading torch; a split of a large annotation file is JSON
work and runs here in a fraction of a second. ``hyp2former.data`` re-exports what training uses.
"""

from .categories import OpenWorldSpecError, read_class_list, read_coco_json, read_held_out, resolve_unknown
from .openworld_split import TRAIN_RULES, least_frequent, split_train, split_tune, split_val

__all__ = ["OpenWorldSpecError", "read_class_list", "read_coco_json", "read_held_out", "resolve_unknown",
           "TRAIN_RULES", "least_frequent", "split_train", "split_tune", "split_val"]
