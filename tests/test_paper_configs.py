"""Every paper config (COCO, Cityscapes) builds its full model on CPU and runs one training and one
inference step on a tiny input (the real architecture; only the image is small)."""

from pathlib import Path

import pytest
import torch
from detectron2.data import MetadataCatalog
from detectron2.modeling import build_model
from detectron2.structures import BitMasks, Instances

import hyp2former
from conftest import REPO

PAPER = sorted(str(p.relative_to(REPO)) for d in ("coco", "cityscapes") for p in (REPO / "configs" / d).glob("*.yaml")
               if not Path(p).name.startswith("Base-"))


def _batch(num_classes: int, side: int = 64):
    inst = Instances((side, side))
    inst.gt_classes = torch.tensor([0, num_classes - 1])
    m = torch.zeros(2, side, side, dtype=torch.bool)
    m[0, 8:30, 8:30] = True
    m[1] = ~m[0]
    inst.gt_masks = BitMasks(m)
    return [{"image": torch.randint(0, 255, (3, side, side), dtype=torch.uint8), "instances": inst}]


def test_the_paper_configs_are_all_there():
    names = {Path(p).stem for p in PAPER}
    assert {"hyp2former_R50_ow", "mask2former_R50_ow", "hyp2former_R50_h4", "hyp2former_R50_h3", "hyp2former_R50_h5",
            "hyp2former_R50_h4_leaf_only", "hyp2former_R50_h4_c0", "hyp2former_R50_h4_c0.5", "hyp2former_R50_h4_c1",
            "mask2former_R50"} <= names


@pytest.mark.parametrize("path", PAPER)
def test_one_training_and_one_inference_step(path):
    cfg = hyp2former.load_config(str(REPO / path), ["MODEL.DEVICE", "cpu", "MODEL.WEIGHTS", ""])
    assert cfg.MODEL.MASK_FORMER.NUM_OBJECT_QUERIES == 100 and cfg.MODEL.RESNETS.DEPTH == 50
    assert cfg.SOLVER.IMS_PER_BATCH == 96 and cfg.SOLVER.BASE_LR == pytest.approx(6e-4)
    if cfg.MODEL.HYP2FORMER.HYPERBOLIC_ON:
        h = cfg.MODEL.HYP2FORMER
        assert h.EMBED_HEAD.DIM == 256 and (h.LOSS.ALPHA_LEAF, h.LOSS.ALPHA_ANC, h.LOSS.DELTA, h.LOSS.WEIGHT) == (
            5.0, 2.5, 0.5, 0.5)
    torch.manual_seed(0)
    model = build_model(cfg)
    opt = hyp2former.build_optimizer(cfg, model)
    model.train()
    losses = model(_batch(cfg.MODEL.SEM_SEG_HEAD.NUM_CLASSES))
    total = sum(losses.values())
    assert torch.isfinite(total)
    assert ("loss_hyp" in losses) == cfg.MODEL.HYP2FORMER.HYPERBOLIC_ON
    assert len([k for k in losses if k.startswith("loss_ce")]) == cfg.MODEL.MASK_FORMER.DEC_LAYERS
    opt.zero_grad()
    total.backward()
    opt.step()
    model.eval()
    with torch.no_grad():
        out = model([{"image": torch.randint(0, 255, (3, 64, 64), dtype=torch.uint8)}])[0]
    assert out["panoptic_seg"][0].shape == (64, 64)
    meta = MetadataCatalog.get(cfg.DATASETS.TRAIN[0])
    assert len(meta.known_classes) == cfg.MODEL.SEM_SEG_HEAD.NUM_CLASSES
