"""Hyp2Former's data tools that need neither torch nor detectron2: the category lists of a
COCO-panoptic JSON (:mod:`.categories`), dataset metadata from them (:mod:`.metadata`), the
open-world split rules (:mod:`.openworld_split`), hierarchy files as lists (:mod:`.hierarchy`:
reading and checking; :mod:`.hierarchy_tools`: drafts, text, pictures), and the commands over them,
``tools/make_openworld_split.py`` (:mod:`.split_cli`) and ``tools/make_hierarchy.py``
(:mod:`.hierarchy_cli`).

``import hyp2former`` registers the model and the datasets with detectron2, so nothing under
``hyp2former`` can be imported without loading torch; splitting an annotation file or checking a
hierarchy is JSON and YAML work and runs here in a fraction of a second. ``hyp2former.data`` and
``hyp2former.hyperbolic`` build on it (the model's hierarchy tensors come from a checked tree).
"""

from .categories import OpenWorldSpecError, read_class_list, read_coco_json, read_held_out, resolve_unknown
from .hierarchy import HierarchyError, HierarchyTree, hierarchy_path, parse_hierarchy
from .metadata import openworld_metadata, panoptic_metadata
from .openworld_split import TRAIN_RULES, least_frequent, split_train, split_tune, split_val

__all__ = ["OpenWorldSpecError", "read_class_list", "read_coco_json", "read_held_out", "resolve_unknown",
           "HierarchyError", "HierarchyTree", "hierarchy_path", "parse_hierarchy", "openworld_metadata",
           "panoptic_metadata", "TRAIN_RULES", "least_frequent", "split_train", "split_tune", "split_val"]
