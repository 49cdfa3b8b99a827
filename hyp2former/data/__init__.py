"""Datasets and mappers. Importing this module registers the built-in datasets (lazily).

Subpackages by kind: :mod:`.core` (the format: reading, the registration call), :mod:`.datasets`
(one module per family), :mod:`.tools` (preparing and checking data) and :mod:`.dataset_mappers`.
The core imports no family and no tool. What needs no torch (the category lists, the open-world
split, the datasets' files and registrations, description files, the data check) is the package
:mod:`hyp2former_data`; this package puts the registrations in detectron2's catalogs.

A user's own dataset: :func:`register_openworld_panoptic` from Python, or a description file
named in the config's ``DATASETS.REGISTER`` (:mod:`.core.description`), which every tool
registers (docs/CUSTOM_DATASET.md)."""

from hyp2former_data.categories import OpenWorldSpecError
from hyp2former_data.cityscapes import CITYSCAPES_CLASSES, CITYSCAPES_THINGS, lostandfound_name
from hyp2former_data.families import builtin_registrations
from hyp2former_data.metadata import openworld_metadata, panoptic_metadata
from hyp2former_data.openworld_split import TRAIN_RULES, least_frequent, split_train, split_val
from hyp2former_data.panoptic_files import DatasetFiles, DatasetMissingError, datasets_root, load_panoptic_json
from hyp2former_data.protocols import COCO_PROTOCOLS, LOSTANDFOUND_PROTOCOLS
from hyp2former_data.registration import SPLIT_ROLES

from .core.catalog_check import DatasetNotRegisteredError, MetadataMissingError
from .core.description import DatasetDescriptionError, register_datasets_from_cfg, register_datasets_from_file
from .core.openworld import register_openworld_panoptic
from .core.panoptic import register, register_panoptic_dataset
from .dataset_mappers.dataset_mapper import (
    HYP2FORMER_MAPPER_REGISTRY,
    ImageDecodeError,
    PanopticDatasetMapper,
    build_mapper,
)
from .datasets.cityscapes import register_cityscapes_panoptic, register_lostandfound
from .datasets.coco_openworld import register_coco_openworld
from .datasets.shapes_ow.generator import ShapesOWSpec, generate_shapes_ow
from .datasets.shapes_ow.register import register_shapes_ow, register_shapes_ow_first

register_shapes_ow()
register_shapes_ow_first()
for _reg in builtin_registrations():  # open-world COCO (every protocol), Cityscapes, Lost&Found (every protocol)
    register(_reg)

__all__ = [
    "COCO_PROTOCOLS",
    "CITYSCAPES_CLASSES",
    "CITYSCAPES_THINGS",
    "LOSTANDFOUND_PROTOCOLS",
    "lostandfound_name",
    "register_cityscapes_panoptic",
    "register_coco_openworld",
    "register_lostandfound",
    "HYP2FORMER_MAPPER_REGISTRY",
    "DatasetFiles",
    "DatasetMissingError",
    "DatasetNotRegisteredError",
    "MetadataMissingError",
    "ImageDecodeError",
    "PanopticDatasetMapper",
    "ShapesOWSpec",
    "build_mapper",
    "datasets_root",
    "generate_shapes_ow",
    "load_panoptic_json",
    "panoptic_metadata",
    "register_panoptic_dataset",
    "register_shapes_ow",
    "register_shapes_ow_first",
    "DatasetDescriptionError",
    "OpenWorldSpecError",
    "SPLIT_ROLES",
    "TRAIN_RULES",
    "least_frequent",
    "openworld_metadata",
    "register_datasets_from_cfg",
    "register_datasets_from_file",
    "register_openworld_panoptic",
    "split_train",
    "split_val",
]
