
import re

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


# One impossible value per key that add_hyp2former_config adds (and NUM_CLASSES).
BAD_VALUES = {
    "DATASETS.REGISTER": [""], "INPUT.DATASET_MAPPER_NAME": "", "INPUT.AUGMENTATION": "mixup", "INPUT.IMAGE_SIZE": 0,
    "INPUT.MIN_SCALE": -0.5, "INPUT.MAX_SCALE": 0.0, "INPUT.COLOR_AUG_SSD": 1, "INPUT.SIZE_DIVISIBILITY": -2,
    "INPUT.CROP.SINGLE_CATEGORY_MAX_AREA": 1.5, "SOLVER.OPTIMIZER": "LAMB", "SOLVER.BACKBONE_MULTIPLIER": -0.1,
    "SOLVER.WEIGHT_DECAY_EMBED": -1.0, "SOLVER.AMP.PRECISION": "fp8", "MODEL.MASK_FORMER.TRANSFORMER_DECODER_NAME": "",
    "MODEL.MASK_FORMER.TRANSFORMER_IN_FEATURE": "", "MODEL.MASK_FORMER.DEEP_SUPERVISION": "yes",
    "MODEL.MASK_FORMER.NO_OBJECT_WEIGHT": -0.1, "MODEL.MASK_FORMER.CLASS_WEIGHT": -2.0,
    "MODEL.MASK_FORMER.DICE_WEIGHT": float("nan"), "MODEL.MASK_FORMER.MASK_WEIGHT": -5.0,
    "MODEL.MASK_FORMER.NHEADS": 0, "MODEL.MASK_FORMER.DROPOUT": 1.0, "MODEL.MASK_FORMER.DIM_FEEDFORWARD": 0,
    "MODEL.MASK_FORMER.ENC_LAYERS": -1, "MODEL.MASK_FORMER.DEC_LAYERS": 0, "MODEL.MASK_FORMER.PRE_NORM": 0,
    "MODEL.MASK_FORMER.HIDDEN_DIM": 0, "MODEL.MASK_FORMER.NUM_OBJECT_QUERIES": 0,
    "MODEL.MASK_FORMER.ENFORCE_INPUT_PROJ": "no", "MODEL.MASK_FORMER.SIZE_DIVISIBILITY": -32,
    "MODEL.MASK_FORMER.TRAIN_NUM_POINTS": 0, "MODEL.MASK_FORMER.OVERSAMPLE_RATIO": 0.5,
    "MODEL.MASK_FORMER.IMPORTANCE_SAMPLE_RATIO": 1.5, "MODEL.MASK_FORMER.TEST.SEMANTIC_ON": 2,
    "MODEL.MASK_FORMER.TEST.INSTANCE_ON": "on", "MODEL.MASK_FORMER.TEST.PANOPTIC_ON": None,
    "MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD": -0.1, "MODEL.MASK_FORMER.TEST.OVERLAP_THRESHOLD": 2.0,
    "MODEL.MASK_FORMER.TEST.SEM_SEG_POSTPROCESSING_BEFORE_INFERENCE": 1,
    "MODEL.SEM_SEG_HEAD.NUM_CLASSES": 0, "MODEL.SEM_SEG_HEAD.MASK_DIM": 0,
    "MODEL.SEM_SEG_HEAD.TRANSFORMER_ENC_LAYERS": -1, "MODEL.SEM_SEG_HEAD.PIXEL_DECODER_NAME": "",
    "MODEL.SEM_SEG_HEAD.DEFORMABLE_TRANSFORMER_ENCODER_IN_FEATURES": ["res6"],
    "MODEL.SEM_SEG_HEAD.DEFORMABLE_TRANSFORMER_ENCODER_N_POINTS": 0,
    "MODEL.SEM_SEG_HEAD.DEFORMABLE_TRANSFORMER_ENCODER_N_HEADS": 0,
    "MODEL.SEM_SEG_HEAD.DEFORMABLE_TRANSFORMER_ENCODER_DIM_FEEDFORWARD": -4,
    "MODEL.SEM_SEG_HEAD.DEFORMABLE_ATTENTION_BACKEND": "", "MODEL.MOBILENET_V2.OUT_FEATURES": [],
    "MODEL.MOBILENET_V2.FREEZE_AT": -1, "MODEL.MOBILENET_V2.NORM": "LN", "MODEL.MOBILENET_V2.PRETRAINED": "imagenet",
    "MODEL.HYP2FORMER.HYPERBOLIC_ON": "true", "MODEL.HYP2FORMER.CURVATURE": -0.1,
    "MODEL.HYP2FORMER.LEARN_CURVATURE": 1, "MODEL.HYP2FORMER.HIERARCHY": 3, "MODEL.HYP2FORMER.PROXY_INIT_STD": -1.0,
    "MODEL.HYP2FORMER.EMBED_HEAD.NAME": "", "MODEL.HYP2FORMER.EMBED_HEAD.DIM": 0,
    "MODEL.HYP2FORMER.EMBED_HEAD.PROJECTION": "mlp", "MODEL.HYP2FORMER.EMBED_HEAD.LEARN_SCALE": "yes",
    "MODEL.HYP2FORMER.LOSS.WEIGHT": -0.5, "MODEL.HYP2FORMER.LOSS.ALPHA_LEAF": 0.0,
    "MODEL.HYP2FORMER.LOSS.ALPHA_ANC": -2.5, "MODEL.HYP2FORMER.LOSS.DELTA": -0.5,
    "MODEL.HYP2FORMER.LOSS.LEAF_ONLY": 0, "MODEL.HYP2FORMER.LOSS.EXCLUDE_ROOT": "no",
    "MODEL.HYP2FORMER.LOSS.USE_IGNORED": None, "MODEL.HYP2FORMER.MINING.MODE": "",
    "MODEL.HYP2FORMER.MINING.TOP_K": -3, "MODEL.HYP2FORMER.MINING.TOP_K_SCOPE": "pixels",
    "MODEL.HYP2FORMER.MINING.BETA": -1.0, "MODEL.HYP2FORMER.MINING.LEVEL_SCORES": [2.0, -4.0, 2.0],
    "MODEL.HYP2FORMER.MINING.DIV_WEIGHTS": [], "MODEL.HYP2FORMER.MINING.DIAGNOSTICS": "no",
    "MODEL.HYP2FORMER.MINING.ANOMALY_MAP": "heat",
    "MODEL.HYP2FORMER.MINING.UNKNOWN_SCORE": 1.5, "MODEL.HYP2FORMER.MINING.MASK_QUALITY.POWER": -1.0,
    "MODEL.HYP2FORMER.MINING.MASK_QUALITY.MIN_SCORE": 1.0, "MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.MEASURE": "margin",
    "MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.THRESHOLD": float("nan"),
    "MODEL.HYP2FORMER.PARAM_GROUP.LR_MULTIPLIER": -100.0,
    "MODEL.HYP2FORMER.PARAM_GROUP.WEIGHT_DECAY": -0.05,
    "TEST.BOOTSTRAP.RESAMPLES": -1, "TEST.BOOTSTRAP.SEED": 0.5, "TEST.BOOTSTRAP.CI": 95.0,
    "TEST.PREDICTIONS_DIR": 3, "MODEL.PRECISION": "float16", "MODEL.COMPILE": "yes", "MODEL.FOLD_NORMS": "yes",
    "MODEL.CHANNELS_LAST": 1,
}


def _keys(node, prefix=""):
    for k, v in node.items():
        if isinstance(v, CN):
            yield from _keys(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}"


def test_every_added_key_has_a_rule_and_a_bad_value():
    from hyp2former.config_check import RULES

    added = set(_keys(hyp2former.add_hyp2former_config(get_cfg()))) - set(_keys(get_cfg()))
    assert added <= set(RULES), sorted(added - set(RULES))
    assert set(RULES) == set(BAD_VALUES)


@pytest.mark.parametrize("key", sorted(BAD_VALUES))
def test_each_impossible_value_is_refused_naming_key_and_range(key):
    from hyp2former.config_check import ConfigValueError, validate_config

    cfg = hyp2former.add_hyp2former_config(get_cfg())
    node, leaf = cfg, key.split(".")
    for part in leaf[:-1]:
        node = node[part]
    node[leaf[-1]] = BAD_VALUES[key]
    with pytest.raises(ConfigValueError, match=re.escape(key) + " must be "):
        validate_config(cfg)


def test_defaults_and_every_config_file_pass_the_checks():
    from hyp2former.config_check import validate_config

    validate_config(hyp2former.add_hyp2former_config(get_cfg()))
    for path in CONFIGS:
        validate_config(hyp2former.load_config(str(REPO / path)))


@pytest.mark.parametrize("opts, match", [
    (["MODEL.HYP2FORMER.MINING.TOP_K", "-3"], "MINING.TOP_K must be an integer >= 0"),
    (["MODEL.HYP2FORMER.LOSS.WEIGHT", "-0.5"], "LOSS.WEIGHT must be a finite number in"),
    (["MODEL.SEM_SEG_HEAD.NUM_CLASSES", "10"], "NUM_CLASSES must equal the number of known classes"),
    (["MODEL.SEM_SEG_HEAD.NUM_CLASSES", "5"], "NUM_CLASSES must equal the number of known classes"),
    (["MODEL.MASK_FORMER.HIDDEN_DIM", "30", "MODEL.MASK_FORMER.NHEADS", "8"], "multiple of"),
    (["MODEL.SEM_SEG_HEAD.DEFORMABLE_ATTENTION_BACKEND", "cuda"], "DEFORMABLE_ATTENTION_BACKEND"),
])
@pytest.mark.parametrize("base", ["configs/shapes_ow/mask2former_mnv2.yaml", "configs/shapes_ow/hyp2former_mnv2.yaml"])
def test_impossible_values_rejected_when_the_model_is_built(tiny_root, opts, match, base):
    from conftest import tiny_cfg

    with pytest.raises((ValueError, NotImplementedError), match=match):
        build_model(tiny_cfg(opts, base=base))


def test_unknown_score_takes_a_number_from_yaml_and_the_command_line(tiny_root, tmp_path):
    from conftest import tiny_cfg

    f = tmp_path / "score.yaml"
    f.write_text(f"_BASE_: {REPO / 'configs/shapes_ow/hyp2former_mnv2.yaml'}\n"
                 "MODEL:\n  HYP2FORMER:\n    MINING:\n      MODE: all_remaining\n      UNKNOWN_SCORE: 0.5\n")
    assert hyp2former.load_config(str(f)).MODEL.HYP2FORMER.MINING.UNKNOWN_SCORE == 0.5
    cfg = tiny_cfg(["MODEL.HYP2FORMER.MINING.MODE", "all_remaining", "MODEL.HYP2FORMER.MINING.UNKNOWN_SCORE", "0.5"],
                   base="configs/shapes_ow/hyp2former_mnv2.yaml")
    assert build_model(cfg).postprocess.mining.hook.unknown_score == 0.5
    cfg = tiny_cfg(["MODEL.HYP2FORMER.MINING.MODE", "all_remaining", "MODEL.HYP2FORMER.MINING.UNKNOWN_SCORE",
                    "objectness"], base="configs/shapes_ow/hyp2former_mnv2.yaml")
    assert build_model(cfg).postprocess.mining.hook.unknown_score == "objectness"


@pytest.mark.parametrize("base", ["configs/shapes_ow/mask2former_mnv2.yaml", "configs/shapes_ow/hyp2former_mnv2.yaml"])
def test_tiny_model_forward_backward_every_parameter_gets_a_gradient(tiny_root, base):
    from conftest import tiny_cfg

    torch.manual_seed(0)
    model = build_model(tiny_cfg(["MODEL.HYP2FORMER.EMBED_HEAD.DIM", "8"], base=base))
    if "hyp2former" in base:
        assert model.hyperbolic is not None and model.hyperbolic.proxies.tangent.requires_grad
    model.train()
    from detectron2.structures import BitMasks, Instances

    from conftest import two_segment_instances

    inst = two_segment_instances((0, 9))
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
