"""A seconds-sized CPU model and dataset, for the tests, the dry runs of the GPU check and the
benchmarks that train (as detectron2 keeps its own helpers in ``detectron2.utils.testing``)."""

from __future__ import annotations

from .data.datasets.shapes_ow.generator import ShapesOWSpec

__all__ = ["TINY_PREFIX", "TINY_SPEC", "tiny_opts"]

# a 64-pixel shapes_ow copy of 23 images, registered as `shapes_ow_tiny_*` (register_shapes_ow)
TINY_SPEC = ShapesOWSpec(
    seed=7, image_size=64, num_images=(("train", 12), ("val_closed", 4), ("val_open", 4), ("val_open_tune", 3)),
    min_scale=8.0, max_scale=16.0,
)
TINY_PREFIX = "shapes_ow_tiny"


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
