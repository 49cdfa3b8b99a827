"""Datasets and mappers. Importing this module registers the built-in datasets (lazily)."""

from .cityscapes import (
    CITYSCAPES_CLASSES,
    CITYSCAPES_THINGS,
    LOSTANDFOUND_PROTOCOLS,
    lostandfound_name,
    register_cityscapes_panoptic,
    register_lostandfound,
)
from .coco_openworld import register_coco_openworld
from .dataset_mapper import (
    HYP2FORMER_MAPPER_REGISTRY,
    ImageDecodeError,
    PanopticDatasetMapper,
    build_mapper,
)
from .panoptic import (
    DatasetMissingError,
    datasets_root,
    load_panoptic_json,
    panoptic_metadata,
    register_panoptic_dataset,
)
from .shapes_ow.generator import ShapesOWSpec, generate_shapes_ow
from .shapes_ow.register import register_shapes_ow, register_shapes_ow_first

register_shapes_ow()
register_shapes_ow_first()
register_coco_openworld()
register_cityscapes_panoptic()
for _protocol in LOSTANDFOUND_PROTOCOLS:
    register_lostandfound(protocol=_protocol)

__all__ = [
    "CITYSCAPES_CLASSES",
    "CITYSCAPES_THINGS",
    "LOSTANDFOUND_PROTOCOLS",
    "lostandfound_name",
    "register_cityscapes_panoptic",
    "register_coco_openworld",
    "register_lostandfound",
    "HYP2FORMER_MAPPER_REGISTRY",
    "DatasetMissingError",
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
]
