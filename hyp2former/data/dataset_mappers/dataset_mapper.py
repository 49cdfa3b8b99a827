"""Dataset mappers: records -> model inputs, chosen by ``INPUT.DATASET_MAPPER_NAME``."""

from __future__ import annotations

import copy
import logging

import numpy as np
import torch
from detectron2.config import configurable
from detectron2.data import MetadataCatalog
from detectron2.data import detection_utils as utils
from detectron2.data import transforms as T
from detectron2.structures import BitMasks, Instances
from detectron2.utils.registry import Registry

from hyp2former_eval.files import read_id_png
from hyp2former_eval.ground_truth import PanopticFilesError, check_ground_truth
from hyp2former_eval.user_errors import UserInputError

__all__ = [
    "HYP2FORMER_MAPPER_REGISTRY",
    "ImageDecodeError",
    "PanopticSizeError",
    "PanopticDatasetMapper",
    "build_mapper",
    "read_image_checked",
]

logger = logging.getLogger(__name__)

HYP2FORMER_MAPPER_REGISTRY = Registry("HYP2FORMER_MAPPER")
HYP2FORMER_MAPPER_REGISTRY.__doc__ = """
Dataset mappers. A registered class is called as ``cls(cfg, is_train)`` and maps one dataset
record to the dict the model takes (``image [3, H, W]`` uint8 tensor, ``height``, ``width``
and, for training, ``instances`` with ``gt_classes`` and ``gt_masks``).
"""


def build_mapper(cfg, is_train: bool):
    """The mapper named by ``INPUT.DATASET_MAPPER_NAME``."""
    return HYP2FORMER_MAPPER_REGISTRY.get(cfg.INPUT.DATASET_MAPPER_NAME)(cfg, is_train)


class PanopticSizeError(UserInputError, ValueError):
    """A panoptic PNG and its image differ in size (the message names both files)."""


class ImageDecodeError(UserInputError, ValueError):
    """An image or panoptic PNG could not be read; the message names the file."""


def read_image_checked(path: str, image_format: str) -> np.ndarray:
    """``utils.read_image`` with an error that names the file. Returns ``[H, W, C]`` uint8."""
    try:
        return utils.read_image(path, format=image_format)
    except (OSError, ValueError, SyntaxError) as e:
        raise ImageDecodeError(f"could not decode image '{path}': {e}") from e


def lsj_augmentations(image_size: int, min_scale: float, max_scale: float) -> list:
    """Large-scale jitter: flip, resize by a random factor of ``image_size``, fixed crop."""
    if not 0 < min_scale <= max_scale:
        raise ValueError(f"INPUT.MIN_SCALE/MAX_SCALE must satisfy 0 < min <= max, got {min_scale}, {max_scale}")
    return [
        T.RandomFlip(horizontal=True),
        T.ResizeScale(min_scale=min_scale, max_scale=max_scale, target_height=image_size,
                      target_width=image_size),
        T.FixedSizeCrop(crop_size=(image_size, image_size)),
    ]


def multiscale_crop_augmentations(cfg) -> list:
    """Cityscapes recipe: multi-scale shortest-edge resize, fixed crop (``INPUT.CROP.SIZE``),
    optional photometric jitter (``INPUT.COLOR_AUG_SSD``), horizontal flip."""
    augs = [
        T.ResizeShortestEdge(cfg.INPUT.MIN_SIZE_TRAIN, cfg.INPUT.MAX_SIZE_TRAIN, cfg.INPUT.MIN_SIZE_TRAIN_SAMPLING),
        T.RandomCrop(cfg.INPUT.CROP.TYPE, cfg.INPUT.CROP.SIZE),
    ]
    if cfg.INPUT.COLOR_AUG_SSD:
        augs += [T.RandomBrightness(0.875, 1.125), T.RandomContrast(0.5, 1.5), T.RandomSaturation(0.5, 1.5)]
    return augs + [T.RandomFlip(horizontal=True)]


TRAIN_AUGMENTATIONS = {
    "lsj": lambda cfg: lsj_augmentations(cfg.INPUT.IMAGE_SIZE, cfg.INPUT.MIN_SCALE, cfg.INPUT.MAX_SCALE),
    "multiscale_crop": multiscale_crop_augmentations,
}


@HYP2FORMER_MAPPER_REGISTRY.register()
class PanopticDatasetMapper:
    """Panoptic mapper for COCO-panoptic-format records.

    Training: augment the image and the segment-id map together, then one binary mask and
    class per non-crowd segment. ``unknown`` segments (an un-split file's held-out classes) get
    no target: their pixels are VOID, as under EOPSN's training rule.
    Inference: resize the image only; the record's ``height``/``width`` give the output size.

    Args:
        is_train: training or inference.
        augmentations: detectron2 augmentations applied to the image and the id map.
        image_format: ``"RGB"`` or ``"BGR"``.
        unknown_id: contiguous id of ``unknown`` in the training data (``None``: none).
    """

    @configurable
    def __init__(self, is_train: bool = True, *, augmentations: list, image_format: str,
                 unknown_id: int | None = None) -> None:
        self.is_train = is_train
        self.unknown_id = unknown_id
        self.augmentations = T.AugmentationList(augmentations)
        self.image_format = image_format
        logger.info("PanopticDatasetMapper(train=%s) augmentations: %s", is_train, augmentations)

    @classmethod
    def from_config(cls, cfg, is_train: bool = True) -> dict:
        if is_train:
            name = cfg.INPUT.AUGMENTATION
            if name not in TRAIN_AUGMENTATIONS:
                raise ValueError(f"INPUT.AUGMENTATION must be one of {sorted(TRAIN_AUGMENTATIONS)}, got {name!r}")
            augs = TRAIN_AUGMENTATIONS[name](cfg)
        else:
            augs = [T.ResizeShortestEdge(cfg.INPUT.MIN_SIZE_TEST, cfg.INPUT.MAX_SIZE_TEST)]
        unknown_id = None
        if is_train and cfg.DATASETS.TRAIN:
            unknown_id = getattr(MetadataCatalog.get(cfg.DATASETS.TRAIN[0]), "unknown_contiguous_id", None)
        return {"is_train": is_train, "augmentations": augs, "image_format": cfg.INPUT.FORMAT, "unknown_id": unknown_id}

    def __call__(self, record: dict) -> dict:
        record = copy.deepcopy(record)
        image = read_image_checked(record["file_name"], self.image_format)
        utils.check_image_size(record, image)
        ids = None
        if "pan_seg_file_name" in record:
            try:  # the evaluators' reader (OpenCV; the faster, docs/BENCHMARKS.md)
                ids = read_id_png(record["pan_seg_file_name"])
            except PanopticFilesError as e:
                raise ImageDecodeError(f"could not decode panoptic PNG '{record['pan_seg_file_name']}'") from e
        if ids is not None:
            check_ground_truth(ids.shape, record.get("segments_info", []), png=record["pan_seg_file_name"],
                               size=image.shape[:2], size_of=f"its image {record['file_name']} is",
                               fix="make the PNG again at the image's size (python tools/check_data.py finds every "
                                   "such pair)", error=PanopticSizeError)
        # float32 represents every COCO panoptic id (< 2**24) exactly and goes through
        # detectron2's nearest-neighbour resize of non-uint8 maps.
        seg = ids.astype(np.float32) if (self.is_train and ids is not None) else None
        aug = T.AugInput(image, sem_seg=seg)
        self.augmentations(aug)
        image = aug.image
        out = {
            "file_name": record["file_name"],
            "image_id": record["image_id"],
            "height": record.get("height", image.shape[0]),
            "width": record.get("width", image.shape[1]),
            "image": torch.as_tensor(np.ascontiguousarray(image.transpose(2, 0, 1))),
        }
        if not self.is_train:
            return out
        if ids is None:
            raise KeyError(f"training record {record['file_name']} has no pan_seg_file_name")
        ids = np.rint(aug.sem_seg).astype(np.int64)
        segs = [s for s in record["segments_info"]
                if not s.get("iscrowd", 0) and (self.unknown_id is None or s["category_id"] != self.unknown_id)]
        inst = Instances(image.shape[:2])
        inst.gt_classes = torch.tensor([s["category_id"] for s in segs], dtype=torch.int64)
        masks = [ids == s["id"] for s in segs]
        if masks:
            m = torch.from_numpy(np.ascontiguousarray(np.stack(masks)))
        else:
            m = torch.zeros((0, image.shape[0], image.shape[1]), dtype=torch.bool)
        inst.gt_masks = BitMasks(m)
        # Segments cropped out of view carry no signal.
        nonempty = inst.gt_masks.tensor.flatten(1).any(1)
        out["instances"] = inst[nonempty]
        return out
