"""Hyp2Former's data code that needs neither torch nor detectron2.

- Formats: the category lists of a COCO-panoptic JSON (:mod:`.categories`), dataset metadata
  from them (:mod:`.metadata`), a dataset's files and their reading (:mod:`.panoptic_files`),
  hierarchy files as lists (:mod:`.hierarchy`: reading and checking; :mod:`.hierarchy_tools`:
  drafts, text, pictures), the data files that ship in ``hyp2former`` (:mod:`.packaged`).
- Registrations: what registering a dataset means and this process's table of them
  (:mod:`.registration`); the built-in families (:mod:`.coco`, :mod:`.cityscapes`,
  :mod:`.protocols`, :mod:`.families`) and description files (:mod:`.description`).
- Preparation and checks: the open-world split rules (:mod:`.openworld_split`), the COCO and
  Lost&Found preparations (:mod:`.prepare_coco_openworld`, :mod:`.prepare_lostandfound`), the
  dataset check (:mod:`.check`).
- Commands, one ``*_cli`` module each: ``tools/make_openworld_split.py`` (:mod:`.split_cli`),
  ``tools/make_hierarchy.py`` (:mod:`.hierarchy_cli`), ``tools/make_coco_hierarchy.py``
  (:mod:`.coco_hierarchy_cli`), ``tools/check_data.py`` (:mod:`.check_cli`),
  ``datasets/prepare_coco_openworld.py`` (:mod:`.prepare_coco_cli`) and
  ``datasets/prepare_lostandfound.py`` (:mod:`.prepare_lostandfound_cli`).

``import hyp2former`` registers the model and the datasets with detectron2, so nothing under
``hyp2former`` can be imported without loading torch; splitting an annotation file, checking a
hierarchy or a dataset's files is JSON, YAML and image work and runs here without it.
``hyp2former.data`` (which puts these registrations in detectron2's catalogs) and
``hyp2former.hyperbolic`` (the model's hierarchy tensors come from a checked tree) build on it.
"""

from .categories import OpenWorldSpecError, read_class_list, read_coco_json, read_held_out, resolve_unknown
from .hierarchy import HierarchyError, HierarchyTree, hierarchy_path, parse_hierarchy
from .metadata import openworld_metadata, panoptic_metadata
from .openworld_split import TRAIN_RULES, least_frequent, split_train, split_tune, split_val

__all__ = ["OpenWorldSpecError", "read_class_list", "read_coco_json", "read_held_out", "resolve_unknown",
           "HierarchyError", "HierarchyTree", "hierarchy_path", "parse_hierarchy", "openworld_metadata",
           "panoptic_metadata", "TRAIN_RULES", "least_frequent", "split_train", "split_tune", "split_val"]
