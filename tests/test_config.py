
import pytest
import torch
from detectron2.config import CfgNode as CN
from detectron2.config import get_cfg
from detectron2.modeling import META_ARCH_REGISTRY, SEM_SEG_HEADS_REGISTRY, build_model

import hyp2former
from conftest import REPO
from hyp2former.config import UnknownConfigKeyError
from hyp2former.modeling import HYP2FORMER_PIXEL_DECODER_REGISTRY, HYP2FORMER_TRANSFORMER_DECODER_REGISTRY

CONFIGS = sorted(str(p.relative_to(REPO)) for p in (REPO / "configs").rglob("*.yaml"))
MASK2FORMER_NAMES = ["MaskFormer", "MaskFormerHead", "MSDeformAttnPixelDecoder",
                     "MultiScaleMaskedTransformerDecoder"]


def test_there_are_configs():
    assert len(CONFIGS) >= 4


@pytest.mark.parametrize("path", CONFIGS)
def test_every_config_loads_and_builds(path):
    cfg = hyp2former.load_config(str(REPO / path), ["MODEL.DEVICE", "cpu"])
    model = build_model(cfg)
    assert isinstance(model, hyp2former.Hyp2Former)
    assert sum(p.numel() for p in model.parameters()) > 0


def test_import_registers_names_without_colliding_with_mask2former():
    assert "Hyp2Former" in META_ARCH_REGISTRY
    assert "Hyp2FormerHead" in SEM_SEG_HEADS_REGISTRY
    assert "H2FMSDeformAttnPixelDecoder" in HYP2FORMER_PIXEL_DECODER_REGISTRY
    assert "H2FMaskedTransformerDecoder" in HYP2FORMER_TRANSFORMER_DECODER_REGISTRY
    for name in MASK2FORMER_NAMES:
        assert name not in META_ARCH_REGISTRY and name not in SEM_SEG_HEADS_REGISTRY


def test_config_function_only_adds_missing_keys():
    cfg = get_cfg()
    # As Mask2Former's own add_maskformer2_config would have left it:
    cfg.MODEL.MASK_FORMER = CN()
    cfg.MODEL.MASK_FORMER.NUM_OBJECT_QUERIES = 77
    cfg.MODEL.MASK_FORMER.SOME_MASK2FORMER_ONLY_KEY = "kept"
    node = cfg.MODEL.MASK_FORMER
    hyp2former.add_hyp2former_config(cfg)
    assert cfg.MODEL.MASK_FORMER is node
    assert cfg.MODEL.MASK_FORMER.NUM_OBJECT_QUERIES == 77
    assert cfg.MODEL.MASK_FORMER.SOME_MASK2FORMER_ONLY_KEY == "kept"
    assert cfg.MODEL.MASK_FORMER.DICE_WEIGHT == 5.0
    before = cfg.dump()
    hyp2former.add_hyp2former_config(cfg)
    assert cfg.dump() == before


def test_unknown_key_mentions_the_config_function(tmp_path):
    with pytest.raises(UnknownConfigKeyError, match="add_hyp2former_config"):
        hyp2former.load_config(str(REPO / CONFIGS[0]), ["MODEL.HYP2FORMER.NO_SUCH_KEY", "1"])
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"_BASE_: {REPO / 'configs/shapes_ow/Base-shapes_ow.yaml'}\nMODEL:\n  NOT_A_KEY: 3\n")
    with pytest.raises(KeyError, match="add_hyp2former_config"):
        hyp2former.load_config(str(bad))


@pytest.mark.parametrize(
    "opts, match",
    [
        (["MODEL.SEM_SEG_HEAD.NUM_CLASSES", "0"], "NUM_CLASSES"),
        (["MODEL.MASK_FORMER.DEC_LAYERS", "1"], "DEC_LAYERS"),
        (["MODEL.MASK_FORMER.TEST.OVERLAP_THRESHOLD", "2.0"], "overlap_threshold"),
        (["MODEL.SEM_SEG_HEAD.DEFORMABLE_ATTENTION_BACKEND", "cuda"], "DEFORMABLE_ATTENTION_BACKEND"),
        (["MODEL.MASK_FORMER.IMPORTANCE_SAMPLE_RATIO", "1.5"], "importance_sample_ratio"),
        (["MODEL.MOBILENET_V2.NORM", "LN"], "MOBILENET_V2.NORM"),
    ],
)
def test_impossible_values_rejected_at_build_time(opts, match):
    from conftest import tiny_cfg

    with pytest.raises((ValueError, NotImplementedError), match=match):
        build_model(tiny_cfg(opts))


@pytest.mark.parametrize("base", ["configs/shapes_ow/mask2former_mnv2.yaml", "configs/shapes_ow/hyp2former_mnv2.yaml"])
def test_tiny_model_forward_backward_every_parameter_gets_a_gradient(tiny_root, base):
    from conftest import tiny_cfg

    torch.manual_seed(0)
    model = build_model(tiny_cfg(["MODEL.HYP2FORMER.EMBED_HEAD.DIM", "8"], base=base))
    if "hyp2former" in base:
        assert model.hyperbolic is not None and model.hyperbolic.proxies.tangent.requires_grad
    model.train()
    from detectron2.structures import BitMasks, Instances

    inst = Instances((64, 64))
    inst.gt_classes = torch.tensor([0, 9])
    m = torch.zeros(2, 64, 64, dtype=torch.bool)
    m[0, 10:30, 10:30] = True
    m[1] = ~m[0]
    inst.gt_masks = BitMasks(m)
    empty = Instances((64, 64))
    empty.gt_classes = torch.zeros(0, dtype=torch.long)
    empty.gt_masks = BitMasks(torch.zeros(0, 64, 64, dtype=torch.bool))
    batch = [{"image": torch.randint(0, 255, (3, 64, 64), dtype=torch.uint8), "instances": inst},
             {"image": torch.randint(0, 255, (3, 64, 64), dtype=torch.uint8), "instances": empty}]
    losses = model(batch)
    total = sum(losses.values())
    assert torch.isfinite(total)
    assert ("loss_hyp" in losses) == ("hyp2former" in base)
    total.backward()
    no_grad = [n for n, p in model.named_parameters() if p.requires_grad and p.grad is None]
    assert no_grad == []
    model.eval()
    with torch.no_grad():
        out = model([{"image": batch[0]["image"], "height": 32, "width": 48}])
    pan, info = out[0]["panoptic_seg"]
    assert pan.shape == (32, 48)
