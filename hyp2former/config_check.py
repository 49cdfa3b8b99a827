"""Impossible config values are refused when the model is built, naming the key and the range.

:data:`RULES` holds one rule per key that :func:`~hyp2former.config.add_hyp2former_config` adds
(a test checks that none is missing), plus the detectron2 keys the project reads with a
meaning of its own (``MODEL.SEM_SEG_HEAD.NUM_CLASSES``, checked against the training
dataset's metadata by :func:`check_num_classes`). :func:`validate_config` runs them all and
raises one :class:`ConfigValueError` listing every broken key.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from hyp2former_eval.user_errors import UserInputError

from .hyperbolic.embedding_head import curvature_problem

__all__ = ["ConfigValueError", "RULES", "check_num_classes", "validate_config"]


class ConfigValueError(UserInputError, ValueError):
    """One or more config values are impossible; the message names each key and its range."""


@dataclass(frozen=True)
class Rule:
    ok: Callable[[Any], bool]
    allowed: str


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _int(lo: int | None = None) -> Rule:
    def ok(v: Any) -> bool:
        return isinstance(v, int) and not isinstance(v, bool) and (lo is None or v >= lo)
    return Rule(ok, f"an integer >= {lo}" if lo is not None else "an integer")


def _num(lo: float | None = None, hi: float | None = None, lo_open: bool = False, hi_open: bool = False) -> Rule:
    def ok(v: Any) -> bool:
        if not _number(v):
            return False
        if lo is not None and (v <= lo if lo_open else v < lo):
            return False
        return not (hi is not None and (v >= hi if hi_open else v > hi))
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    return Rule(ok, f"a finite number in {left}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}{right}")


def _bool() -> Rule:
    return Rule(lambda v: isinstance(v, bool), "True or False")


def _choice(*values: str) -> Rule:
    return Rule(lambda v: v in values, "one of " + ", ".join(repr(x) for x in values))


def _name() -> Rule:
    return Rule(lambda v: isinstance(v, str) and bool(v.strip()), "a non-empty name")


def _str() -> Rule:
    return Rule(lambda v: isinstance(v, str), "a string")


def _list(item: Rule, min_len: int = 1) -> Rule:
    return Rule(lambda v: isinstance(v, (list, tuple)) and len(v) >= min_len and all(item.ok(x) for x in v),
                f"a list of at least {min_len} values, each {item.allowed}")


def _score(v: Any) -> bool:
    return v is None or v == "objectness" or (_number(v) and 0.0 <= v <= 1.0)


FEATURES = ("res2", "res3", "res4", "res5")
RULES: dict[str, Rule] = {
    # INPUT
    "INPUT.DATASET_MAPPER_NAME": _name(),
    # DATASETS
    "DATASETS.REGISTER": _list(_name(), min_len=0),
    "TEST.BOOTSTRAP.RESAMPLES": _int(0),
    "TEST.BOOTSTRAP.SEED": _int(0),
    "TEST.BOOTSTRAP.CI": _num(0.0, 1.0, lo_open=True, hi_open=True),
    "TEST.PREDICTIONS_DIR": _str(),
    "MODEL.PRECISION": _choice("float32", "bfloat16"),
    "MODEL.COMPILE": _bool(),
    "MODEL.FOLD_NORMS": _bool(),
    "MODEL.CHANNELS_LAST": _bool(),
    "INPUT.AUGMENTATION": _choice("lsj", "multiscale_crop"),
    "INPUT.IMAGE_SIZE": _int(1),
    "INPUT.MIN_SCALE": _num(0.0, lo_open=True),
    "INPUT.MAX_SCALE": _num(0.0, lo_open=True),
    "INPUT.COLOR_AUG_SSD": _bool(),
    "INPUT.SIZE_DIVISIBILITY": _int(-1),
    "INPUT.CROP.SINGLE_CATEGORY_MAX_AREA": _num(0.0, 1.0, lo_open=True),
    # SOLVER
    "SOLVER.OPTIMIZER": _choice("ADAMW", "SGD"),
    "SOLVER.BACKBONE_MULTIPLIER": _num(0.0),
    "SOLVER.WEIGHT_DECAY_EMBED": _num(0.0),
    "SOLVER.AMP.PRECISION": _choice("auto", "float16", "bfloat16"),
    # MODEL.MASK_FORMER
    "MODEL.MASK_FORMER.TRANSFORMER_DECODER_NAME": _name(),
    "MODEL.MASK_FORMER.TRANSFORMER_IN_FEATURE": _name(),
    "MODEL.MASK_FORMER.DEEP_SUPERVISION": _bool(),
    "MODEL.MASK_FORMER.NO_OBJECT_WEIGHT": _num(0.0),
    "MODEL.MASK_FORMER.CLASS_WEIGHT": _num(0.0),
    "MODEL.MASK_FORMER.DICE_WEIGHT": _num(0.0),
    "MODEL.MASK_FORMER.MASK_WEIGHT": _num(0.0),
    "MODEL.MASK_FORMER.NHEADS": _int(1),
    "MODEL.MASK_FORMER.DROPOUT": _num(0.0, 1.0, hi_open=True),
    "MODEL.MASK_FORMER.DIM_FEEDFORWARD": _int(1),
    "MODEL.MASK_FORMER.ENC_LAYERS": _int(0),
    "MODEL.MASK_FORMER.DEC_LAYERS": _int(1),
    "MODEL.MASK_FORMER.PRE_NORM": _bool(),
    "MODEL.MASK_FORMER.HIDDEN_DIM": _int(1),
    "MODEL.MASK_FORMER.NUM_OBJECT_QUERIES": _int(1),
    "MODEL.MASK_FORMER.ENFORCE_INPUT_PROJ": _bool(),
    "MODEL.MASK_FORMER.SIZE_DIVISIBILITY": _int(0),
    "MODEL.MASK_FORMER.TRAIN_NUM_POINTS": _int(1),
    "MODEL.MASK_FORMER.OVERSAMPLE_RATIO": _num(1.0),
    "MODEL.MASK_FORMER.IMPORTANCE_SAMPLE_RATIO": _num(0.0, 1.0),
    "MODEL.MASK_FORMER.TEST.SEMANTIC_ON": _bool(),
    "MODEL.MASK_FORMER.TEST.INSTANCE_ON": _bool(),
    "MODEL.MASK_FORMER.TEST.PANOPTIC_ON": _bool(),
    "MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD": _num(0.0, 1.0),
    "MODEL.MASK_FORMER.TEST.OVERLAP_THRESHOLD": _num(0.0, 1.0),
    "MODEL.MASK_FORMER.TEST.SEM_SEG_POSTPROCESSING_BEFORE_INFERENCE": _bool(),
    # MODEL.SEM_SEG_HEAD
    "MODEL.SEM_SEG_HEAD.NUM_CLASSES": _int(1),
    "MODEL.SEM_SEG_HEAD.MASK_DIM": _int(1),
    "MODEL.SEM_SEG_HEAD.TRANSFORMER_ENC_LAYERS": _int(0),
    "MODEL.SEM_SEG_HEAD.PIXEL_DECODER_NAME": _name(),
    "MODEL.SEM_SEG_HEAD.DEFORMABLE_TRANSFORMER_ENCODER_IN_FEATURES": _list(_choice(*FEATURES)),
    "MODEL.SEM_SEG_HEAD.DEFORMABLE_TRANSFORMER_ENCODER_N_POINTS": _int(1),
    "MODEL.SEM_SEG_HEAD.DEFORMABLE_TRANSFORMER_ENCODER_N_HEADS": _int(1),
    "MODEL.SEM_SEG_HEAD.DEFORMABLE_TRANSFORMER_ENCODER_DIM_FEEDFORWARD": _int(1),
    "MODEL.SEM_SEG_HEAD.DEFORMABLE_ATTENTION_BACKEND": _name(),
    # MODEL.MOBILENET_V2
    "MODEL.MOBILENET_V2.OUT_FEATURES": _list(_choice(*FEATURES)),
    "MODEL.MOBILENET_V2.FREEZE_AT": _int(0),
    "MODEL.MOBILENET_V2.NORM": _choice("BN", "FrozenBN", "SyncBN"),
    "MODEL.MOBILENET_V2.PRETRAINED": _choice("", "fdet-offline"),
    # MODEL.HYP2FORMER
    "MODEL.HYP2FORMER.HYPERBOLIC_ON": _bool(),
    "MODEL.HYP2FORMER.CURVATURE": _num(),  # its range: curvature_problem (cross-key checks below)
    "MODEL.HYP2FORMER.LEARN_CURVATURE": _bool(),
    "MODEL.HYP2FORMER.HIERARCHY": _str(),
    "MODEL.HYP2FORMER.PROXY_INIT_STD": _num(0.0),
    "MODEL.HYP2FORMER.EMBED_HEAD.NAME": _name(),
    "MODEL.HYP2FORMER.EMBED_HEAD.DIM": _int(1),
    "MODEL.HYP2FORMER.EMBED_HEAD.PROJECTION": _choice("linear", "identity"),
    "MODEL.HYP2FORMER.EMBED_HEAD.LEARN_SCALE": _bool(),
    "MODEL.HYP2FORMER.LOSS.WEIGHT": _num(0.0),
    "MODEL.HYP2FORMER.LOSS.ALPHA_LEAF": _num(0.0, lo_open=True),
    "MODEL.HYP2FORMER.LOSS.ALPHA_ANC": _num(0.0, lo_open=True),
    "MODEL.HYP2FORMER.LOSS.DELTA": _num(0.0),
    "MODEL.HYP2FORMER.LOSS.LEAF_ONLY": _bool(),
    "MODEL.HYP2FORMER.LOSS.EXCLUDE_ROOT": _bool(),
    "MODEL.HYP2FORMER.LOSS.USE_IGNORED": _bool(),
    "MODEL.HYP2FORMER.MINING.MODE": _name(),
    "MODEL.HYP2FORMER.MINING.TOP_K": Rule(lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
                                          "an integer >= 0 (0 = ceil(Q / 10))"),
    "MODEL.HYP2FORMER.MINING.TOP_K_SCOPE": _choice("segments", "queries"),
    "MODEL.HYP2FORMER.MINING.BETA": _num(0.0),
    "MODEL.HYP2FORMER.MINING.LEVEL_SCORES": _list(_num(0.0)),
    "MODEL.HYP2FORMER.MINING.DIV_WEIGHTS": _list(_num(0.0)),
    "MODEL.HYP2FORMER.MINING.DIAGNOSTICS": _bool(),
    # modeling/postprocess/anomaly.py's ANOMALY_MAPS (that module imports this one's package: a test keeps them equal)
    "MODEL.HYP2FORMER.MINING.ANOMALY_MAP": _choice("", "segment", "dense", "hierarchy", "rba", "max_softmax",
                                                   "max_logit"),
    "MODEL.HYP2FORMER.MINING.UNKNOWN_SCORE": Rule(_score, "'objectness' (or null) or a number in [0, 1]"),
    "MODEL.HYP2FORMER.MINING.MASK_QUALITY.POWER": _num(0.0),
    "MODEL.HYP2FORMER.MINING.MASK_QUALITY.MIN_SCORE": _num(0.0, 1.0, hi_open=True),
    "MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.MEASURE": _choice("", "entropy", "leaf_distance"),
    "MODEL.HYP2FORMER.MINING.KNOWN_REJECTION.THRESHOLD": _num(0.0),
    "MODEL.HYP2FORMER.PARAM_GROUP.LR_MULTIPLIER": _num(0.0),
    "MODEL.HYP2FORMER.PARAM_GROUP.WEIGHT_DECAY": _num(0.0),
}


def _get(cfg, key: str) -> Any:
    node = cfg
    for part in key.split("."):
        node = node[part]
    return node


def _relations(cfg) -> list[str]:
    """Checks that involve more than one key."""
    bad = []
    if cfg.INPUT.MIN_SCALE > cfg.INPUT.MAX_SCALE:
        bad.append(f"INPUT.MIN_SCALE ({cfg.INPUT.MIN_SCALE}) must be <= INPUT.MAX_SCALE ({cfg.INPUT.MAX_SCALE})")
    mf = cfg.MODEL.MASK_FORMER
    if mf.HIDDEN_DIM % mf.NHEADS:
        bad.append(f"MODEL.MASK_FORMER.HIDDEN_DIM ({mf.HIDDEN_DIM}) must be a multiple of "
                   f"MODEL.MASK_FORMER.NHEADS ({mf.NHEADS})")
    h = cfg.MODEL.HYP2FORMER
    if _number(h.CURVATURE) and isinstance(h.LEARN_CURVATURE, bool):
        problem = curvature_problem(h.CURVATURE, h.LEARN_CURVATURE)
        if problem:
            bad.append(f"MODEL.HYP2FORMER.CURVATURE must be {problem} (LEARN_CURVATURE {h.LEARN_CURVATURE})")
    if h.EMBED_HEAD.PROJECTION == "identity" and h.EMBED_HEAD.DIM != mf.HIDDEN_DIM:
        bad.append(f"MODEL.HYP2FORMER.EMBED_HEAD.PROJECTION 'identity' needs EMBED_HEAD.DIM ({h.EMBED_HEAD.DIM}) "
                   f"== MODEL.MASK_FORMER.HIDDEN_DIM ({mf.HIDDEN_DIM})")
    return bad


def validate_config(cfg) -> None:
    """Raise :class:`ConfigValueError` naming every key whose value is impossible."""
    bad = []
    for key, rule in RULES.items():
        try:
            value = _get(cfg, key)
        except (KeyError, AttributeError):
            continue  # a key of a config function the caller did not use
        if not rule.ok(value):
            bad.append(f"{key} must be {rule.allowed}, got {value!r}")
    if not bad:
        bad = _relations(cfg)
    if bad:
        raise ConfigValueError("impossible config values:\n  " + "\n  ".join(bad))


def check_num_classes(cfg, metadata, dataset: str) -> None:
    """``MODEL.SEM_SEG_HEAD.NUM_CLASSES`` must equal the known classes of the training data."""
    names = getattr(metadata, "known_classes", None)
    if names is None:
        contig = set(getattr(metadata, "thing_dataset_id_to_contiguous_id", {}).values())
        contig |= set(getattr(metadata, "stuff_dataset_id_to_contiguous_id", {}).values())
        if not contig:
            return  # a dataset without panoptic metadata: nothing to check against
        n = max(contig) + 1
    else:
        n = len(names)
    k = cfg.MODEL.SEM_SEG_HEAD.NUM_CLASSES
    if k != n:
        raise ConfigValueError(
            f"MODEL.SEM_SEG_HEAD.NUM_CLASSES must equal the number of known classes of the training dataset "
            f"{dataset!r} ({n}), got {k}: with more, the extra ids are trained as no-object; with fewer, "
            "labels fall outside the classifier")
