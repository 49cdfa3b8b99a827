"""Lost&Found ``gtCoarse`` to COCO panoptic in the Cityscapes label space: the instance rule, the
frame conversion and one writer per protocol. The command, its layout and every rule in words:
:mod:`.prepare_lostandfound_cli` (``python datasets/prepare_lostandfound.py --help``)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from hyp2former_runtime.panoptic_codec import id2rgb

from .categories import UNKNOWN_CATEGORY as UNKNOWN
from .cityscapes import (
    cityscapes_categories,
    lostandfound_files,
    lostandfound_protocols,
)

ROAD_ID = 7  # Cityscapes labelId of `road`
FREE_SPACE, FIRST_OBSTACLE = 1, 2
# Label files of the complete release per split (SegmentMeIfYouCan, cvlab-epfl's loader).
FULL_FRAMES = {"test": 1203, "train": 1036}


def obstacle_instances(label_ids: np.ndarray, instance_ids: np.ndarray | None,
                       obstacle: np.ndarray) -> list[np.ndarray]:
    """Instance masks ``[H, W]`` of the obstacle pixels ``obstacle``, by the rules of the module
    docstring (instance values, else 8-connected components per labelId)."""
    masks: list[np.ndarray] = []
    plain = obstacle.copy() if instance_ids is None else obstacle & ((instance_ids == label_ids) | (instance_ids == 0))
    if instance_ids is not None:
        coded = obstacle & ~plain
        for inst in np.unique(instance_ids[coded]):
            masks.append(coded & (instance_ids == inst))
    for lab in np.unique(label_ids[plain]):
        n, comp = cv2.connectedComponents((plain & (label_ids == lab)).astype(np.uint8), connectivity=8)
        masks += [comp == k for k in range(1, n)]
    return masks


def convert_frame(label_ids: np.ndarray, instance_ids: np.ndarray | None,
                  void_label_ids: frozenset[int] = frozenset()) -> tuple[np.ndarray, list[dict]]:
    """One frame: ``[H, W]`` labelIds (+ instanceIds) -> panoptic ids ``[H, W]`` and segments.
    Obstacles whose labelId is in ``void_label_ids`` become VOID."""
    pan = np.zeros(label_ids.shape, np.int64)
    segs: list[dict] = []

    def add(mask: np.ndarray, category: int, original: int | None = None) -> None:
        if not mask.any():
            return
        sid = len(segs) + 1
        pan[mask] = sid
        ys, xs = np.nonzero(mask)
        seg = {"id": sid, "category_id": category, "iscrowd": 0, "area": int(mask.sum()),
               "bbox": [int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)]}
        if original is not None:
            seg["original_category_id"] = original
        segs.append(seg)

    add(label_ids == FREE_SPACE, ROAD_ID)
    obstacle = label_ids >= FIRST_OBSTACLE
    if void_label_ids:
        obstacle &= ~np.isin(label_ids, sorted(void_label_ids))
    for m in obstacle_instances(label_ids, instance_ids, obstacle):
        add(m, UNKNOWN["id"], int(np.bincount(label_ids[m]).argmax()))
    return pan, segs


def iter_label_files(root: Path, split: str):
    """Every label file of a split, in order, as (location, frame, labelIds path, image present)."""
    img_dir = root / "leftImg8bit" / split
    for lab_path in sorted((root / "gtCoarse" / split).glob("*/*_gtCoarse_labelIds.png")):
        frame = lab_path.name[: -len("_gtCoarse_labelIds.png")]
        loc = lab_path.parent.name
        yield loc, frame, lab_path, (img_dir / loc / f"{frame}_leftImg8bit.png").is_file()


def read_frame(lab_path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """``[H, W]`` labelIds and instanceIds (``None`` when the file is absent) of one frame."""
    labels = np.asarray(Image.open(lab_path), dtype=np.int64)
    inst_path = lab_path.with_name(lab_path.name.replace("_labelIds.png", "_instanceIds.png"))
    if not inst_path.is_file():
        return labels, None
    inst = np.asarray(Image.open(inst_path), dtype=np.int64)
    if inst.shape != labels.shape:
        raise ValueError(f"{inst_path}: size {inst.shape[::-1]} differs from its labelIds' {labels.shape[::-1]}")
    return labels, inst


class ProtocolWriter:
    """One protocol's output: PNGs as frames arrive, the JSON and the counts at the end."""

    def __init__(self, root: Path, split: str, protocol: str) -> None:
        self.split, self.protocol = split, protocol
        self.spec = lostandfound_protocols()[protocol]
        self.void = frozenset(int(i) for i in self.spec["void_label_ids"])
        self.excluded = tuple(sorted(self.spec["exclude_prefixes"]))
        self.out_png, self.out_json = lostandfound_files(root, split, protocol)
        self.out_png.mkdir(parents=True, exist_ok=True)
        self.images: list[dict] = []
        self.annotations: list[dict] = []
        self.counts = {"frames": 0, "unknown_segments": 0, "voided_obstacle_pixels": 0, "excluded_frames": 0}

    def add(self, loc: str, frame: str, labels: np.ndarray, inst: np.ndarray | None) -> None:
        if frame.startswith(self.excluded):  # (an empty tuple matches nothing)
            self.counts["excluded_frames"] += 1
            return
        pan, segs = convert_frame(labels, inst, self.void)
        if self.void:
            self.counts["voided_obstacle_pixels"] += int(np.count_nonzero(np.isin(labels, sorted(self.void))))
        self.counts["unknown_segments"] += sum(s["category_id"] == UNKNOWN["id"] for s in segs)
        Image.fromarray(id2rgb(pan)).save(self.out_png / f"{frame}_panoptic.png")
        image_id = len(self.images)
        self.images.append({"id": image_id, "file_name": f"{loc}/{frame}_leftImg8bit.png",
                            "height": int(labels.shape[0]), "width": int(labels.shape[1])})
        self.annotations.append({"image_id": image_id, "file_name": f"{frame}_panoptic.png", "segments_info": segs})
        self.counts["frames"] += 1

    def finish(self, n_files: int) -> str | None:
        """Write the JSON, print the counts; a count mismatch on a complete split, or ``None``."""
        info = {"description": f"Lost&Found {self.split} in COCO panoptic format (Hyp2Former)",
                "protocol": self.protocol, "protocol_description": self.spec["description"],
                "void_label_ids": sorted(self.void), "exclude_prefixes": list(self.excluded),
                "counts": self.counts}
        data = {"info": info, "images": self.images, "annotations": self.annotations,
                "categories": cityscapes_categories() + [UNKNOWN]}
        self.out_json.parent.mkdir(exist_ok=True)
        self.out_json.write_text(json.dumps(data, sort_keys=True))
        c = self.counts
        print(f"[{self.protocol}] {c['frames']} frames, {c['unknown_segments']} unknown segments, "
              f"{c['excluded_frames']} frames left out by name, {c['voided_obstacle_pixels']} obstacle "
              f"pixels made VOID -> {self.out_json}", flush=True)
        expected = self.spec["frames"].get(self.split)
        if n_files == FULL_FRAMES.get(self.split) and expected is not None and c["frames"] != expected:
            return f"[{self.protocol}] {c['frames']} frames, the protocol says {expected}"
        return None
