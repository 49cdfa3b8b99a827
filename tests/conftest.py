"""Shared fixtures: a tiny shapes_ow copy and tiny model configs (CPU, seconds)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

torch.set_num_threads(1)
os.environ.setdefault("DETECTRON2_DATASETS", str(Path(__file__).resolve().parent.parent / "datasets"))

import hyp2former  # noqa: E402
from hyp2former.data import ShapesOWSpec, register_shapes_ow  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
# Real data the tests need, inside the repository (a clone has no ../shared).
TEST_DATA = REPO / "tests" / "data"
COCO_CATEGORIES = REPO / "hyp2former" / "data" / "coco" / "panoptic_coco_categories.json"
TINY_SPEC = ShapesOWSpec(
    seed=7, image_size=64, num_images=(("train", 12), ("val_closed", 4), ("val_open", 4), ("val_open_tune", 3)),
    min_scale=8.0, max_scale=16.0,
)
TINY_PREFIX = "shapes_ow_tiny"


@pytest.fixture(scope="session")
def tiny_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("data") / "shapes_ow_tiny"
    register_shapes_ow(TINY_PREFIX, root=root, spec=TINY_SPEC)
    return root


def tiny_opts(output_dir: str = "", datasets: bool = True) -> list[str]:
    """Overrides that turn the shapes recipe into a seconds-sized CPU model (``datasets``: on
    the tiny shapes_ow copy; off: keep the config's dataset names, e.g. for subprocesses)."""
    opts = [
        "MODEL.BACKBONE.NAME", "build_mobilenet_v2_backbone",
        "MODEL.MOBILENET_V2.PRETRAINED", "",
        "MODEL.MOBILENET_V2.NORM", "BN",
        "MODEL.SEM_SEG_HEAD.CONVS_DIM", "32",
        "MODEL.SEM_SEG_HEAD.MASK_DIM", "32",
        "MODEL.SEM_SEG_HEAD.TRANSFORMER_ENC_LAYERS", "1",
        "MODEL.SEM_SEG_HEAD.DEFORMABLE_TRANSFORMER_ENCODER_DIM_FEEDFORWARD", "64",
        "MODEL.MASK_FORMER.HIDDEN_DIM", "32",
        "MODEL.MASK_FORMER.DIM_FEEDFORWARD", "64",
        "MODEL.MASK_FORMER.NUM_OBJECT_QUERIES", "8",
        "MODEL.MASK_FORMER.DEC_LAYERS", "3",
        "MODEL.MASK_FORMER.TRAIN_NUM_POINTS", "256",
        "INPUT.IMAGE_SIZE", "64",
        "INPUT.MIN_SIZE_TEST", "64",
        "SOLVER.IMS_PER_BATCH", "2",
        "SOLVER.WARMUP_ITERS", "0",
        "DATALOADER.NUM_WORKERS", "0",
    ]
    if datasets:
        opts += ["DATASETS.TRAIN", f"('{TINY_PREFIX}_train',)", "DATASETS.TEST", f"('{TINY_PREFIX}_val_closed',)"]
    if output_dir:
        opts += ["OUTPUT_DIR", output_dir]
    return opts


def tiny_cfg(extra: list[str] | None = None, base: str = "configs/shapes_ow/mask2former_mnv2.yaml"):
    return hyp2former.load_config(str(REPO / base), tiny_opts() + (extra or []))


def two_segment_instances(classes=(0, 25), size: int = 64):
    """GT ``Instances`` of a ``size``² image: a square of ``classes[0]`` and the rest as ``classes[1]``."""
    from detectron2.structures import BitMasks, Instances

    inst = Instances((size, size))
    inst.gt_classes = torch.tensor(list(classes))
    m = torch.zeros(2, size, size, dtype=torch.bool)
    m[0, 10:30, 10:30] = True
    m[1] = ~m[0]
    inst.gt_masks = BitMasks(m)
    return inst


def protocol_row(pq_unk: float, auroc: float) -> dict:
    """One evaluation row of ``owp.ROW_KEYS``, every value 1.0 but ``PQ_unk`` and ``AUROC_s``;
    its one held-out class ``star3`` has recall ``pq_unk``."""
    from hyp2former.experiments import protocol as owp

    r = {k: 1.0 for k in owp.ROW_KEYS}
    r.update(PQ_unk=pq_unk, AUROC_s=auroc, unknown_recall={"star3": pq_unk}, candidates={})
    return r
