"""Config keys of Hyp2Former.

``add_hyp2former_config(cfg)`` adds every key the project reads. Keys that mean the same thing
as in Mask2Former keep Mask2Former's names (``MODEL.MASK_FORMER.*``, ``MODEL.SEM_SEG_HEAD.*``,
``INPUT.*``, ``SOLVER.*``); everything new sits under ``MODEL.HYP2FORMER.*``.

The function only *adds missing* keys: it never replaces an existing node or value, so it can
be called after Mask2Former's own ``add_maskformer2_config`` (or twice) and both keep working.

Loading a file (and ``zoo://`` names) is :func:`hyp2former.model_zoo.load_config`, exported as
``hyp2former.load_config``; this module imports nothing of the zoo.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from detectron2.config import CfgNode as CN

from hyp2former_eval.user_errors import MissingInputError, UserInputError

__all__ = ["ConfigTypeError", "add_hyp2former_config", "config_file_path", "merge_into", "UnknownConfigKeyError"]


class UnknownConfigKeyError(UserInputError, KeyError):
    """A config file or override names a key that no config function added."""

    def __str__(self) -> str:  # KeyError's str() would quote the whole message
        return str(self.args[0])


class ConfigTypeError(UserInputError, ValueError):
    """A config file or override gives a key a value of another type than its default."""


def _setdefault(node: CN, key: str, value: Any, comment: str = "") -> None:
    """Set ``node[key] = value`` unless the key exists. ``comment`` documents the key."""
    del comment  # documentation only; kept beside each key for readers of this file
    if key not in node:
        node[key] = value


def _subnode(node: CN, key: str) -> CN:
    if key not in node:
        node[key] = CN()
    return node[key]


def add_hyp2former_config(cfg: CN) -> CN:
    """Add Hyp2Former's keys (and the Mask2Former keys it reuses) to ``cfg`` in place.

    Returns ``cfg`` for chaining. Existing keys are left untouched.
    """
    d = _setdefault

    # ---------------------------------------------------------------- DATASETS
    d(cfg.DATASETS, "REGISTER", [], "dataset description files (.yaml/.json, docs/CUSTOM_DATASET.md) or importable "
      "modules; every tool registers them when it loads the config (hyp2former.data.core.description)")

    d(cfg.MODEL, "PRECISION", "float32", "inference precision of the network: float32, or bfloat16 (torch.autocast "
      "around backbone, pixel decoder and decoder; the hyperbolic branch, the distances and the post-processing "
      "stay float32; docs/BENCHMARKS.md and docs/RESULTS.md give its speed and accuracy). Training: SOLVER.AMP")
    d(cfg.MODEL, "COMPILE", False, "inference: torch.compile the backbone and the head (pixel decoder + decoder) on "
      "first use (CPU inductor: minutes to compile, again for each new input size until torch turns to dynamic "
      "shapes; outputs equal to eager within float round-off; docs/BENCHMARKS.md says when it pays)")
    d(cfg.MODEL, "FOLD_NORMS", False, "inference: run a copy of the backbone with its batch norms (frozen, or BN's "
      "running statistics) folded into the convolutions before them (one pass over each activation less; outputs "
      "equal within float round-off; the weights, state dict and training untouched; docs/BENCHMARKS.md: the gain)")
    d(cfg.MODEL, "CHANNELS_LAST", False, "inference: run a copy of the backbone (the same as FOLD_NORMS') in "
      "channels-last memory format, its outputs made contiguous for the pixel decoder (outputs equal within float "
      "round-off; docs/BENCHMARKS.md: the gain)")

    # ---------------------------------------------------------------- INPUT
    inp = cfg.INPUT
    d(inp, "DATASET_MAPPER_NAME", "PanopticDatasetMapper", "name in HYP2FORMER_MAPPER_REGISTRY")
    d(inp, "AUGMENTATION", "lsj", "train augmentation: lsj (COCO recipe) or multiscale_crop (Cityscapes)")
    d(inp, "IMAGE_SIZE", 1024, "side of the square crop of large-scale jitter, px")
    d(inp, "MIN_SCALE", 0.1, "LSJ: smallest resize factor of IMAGE_SIZE")
    d(inp, "MAX_SCALE", 2.0, "LSJ: largest resize factor of IMAGE_SIZE")
    d(inp, "COLOR_AUG_SSD", False, "photometric augmentation (SSD-style)")
    d(inp, "SIZE_DIVISIBILITY", -1, "pad train images to a multiple; -1 = use the model's")
    _subnode(inp, "CROP")
    d(inp.CROP, "SINGLE_CATEGORY_MAX_AREA", 1.0, "max share of one class in a crop")

    # ---------------------------------------------------------------- TEST
    bs = _subnode(cfg.TEST, "BOOTSTRAP")
    d(bs, "RESAMPLES", 0, "open-set evaluator: resample the images this many times for percentile intervals of "
      "every PQ/SQ/RQ total (0: none; 1000 takes about a second)")
    d(bs, "SEED", 0, "the resampling's random seed (same seed, same intervals)")
    d(bs, "CI", 0.95, "the intervals' coverage")
    d(cfg.TEST, "PREDICTIONS_DIR", "", "open-set evaluator: also write each evaluated dataset's predictions to "
      "<dir>/<dataset>/ (COCO panoptic PNGs + predictions.json, dataset ids: the input of python -m hyp2former_eval "
      "and tools/results_page.py); '': none")

    # ---------------------------------------------------------------- SOLVER
    sol = cfg.SOLVER
    d(sol, "OPTIMIZER", "ADAMW", "ADAMW or SGD")
    d(sol, "BACKBONE_MULTIPLIER", 0.1, "lr multiplier of the backbone")
    d(sol, "WEIGHT_DECAY_EMBED", 0.0, "weight decay of nn.Embedding weights (queries)")
    d(sol.AMP, "PRECISION", "auto", "with SOLVER.AMP.ENABLED: auto (CUDA fp16 + grad scaler, CPU bf16), "
      "float16 (CUDA) or bfloat16")
    # SOLVER.CLIP_GRADIENTS.* exists in detectron2; Mask2Former uses CLIP_TYPE full_model.

    # ---------------------------------------------------------------- MASK_FORMER
    mf = _subnode(cfg.MODEL, "MASK_FORMER")
    d(mf, "TRANSFORMER_DECODER_NAME", "H2FMaskedTransformerDecoder", "decoder registry name")
    d(mf, "TRANSFORMER_IN_FEATURE", "multi_scale_pixel_decoder", "decoder input")
    d(mf, "DEEP_SUPERVISION", True, "losses on every decoder stage")
    d(mf, "NO_OBJECT_WEIGHT", 0.1, "CE weight of the no-object class")
    d(mf, "CLASS_WEIGHT", 2.0, "weight of the classification loss (and matching cost)")
    d(mf, "DICE_WEIGHT", 5.0, "weight of the dice loss (and matching cost)")
    d(mf, "MASK_WEIGHT", 5.0, "weight of the sigmoid BCE mask loss (and matching cost)")
    d(mf, "NHEADS", 8, "attention heads in the transformer decoder")
    d(mf, "DROPOUT", 0.0, "dropout in the transformer decoder")
    d(mf, "DIM_FEEDFORWARD", 2048, "FFN width of the transformer decoder")
    d(mf, "ENC_LAYERS", 0, "unused (kept for Mask2Former config compatibility)")
    d(mf, "DEC_LAYERS", 10, "decoder layers + 1 (the prediction on the learnable queries)")
    d(mf, "PRE_NORM", False, "pre-norm transformer layers")
    d(mf, "HIDDEN_DIM", 256, "query / decoder width")
    d(mf, "NUM_OBJECT_QUERIES", 100, "Q, number of queries")
    d(mf, "ENFORCE_INPUT_PROJ", False, "always add a 1x1 projection on decoder inputs")
    d(mf, "SIZE_DIVISIBILITY", 32, "pad images to a multiple of this, px")
    d(mf, "TRAIN_NUM_POINTS", 112 * 112, "points sampled per mask for the mask losses")
    d(mf, "OVERSAMPLE_RATIO", 3.0, "uncertainty sampling: candidates per point")
    d(mf, "IMPORTANCE_SAMPLE_RATIO", 0.75, "uncertainty sampling: share of uncertain points")
    t = _subnode(mf, "TEST")
    d(t, "SEMANTIC_ON", False, "also return sem_seg")
    d(t, "INSTANCE_ON", False, "also return instances")
    d(t, "PANOPTIC_ON", True, "return panoptic_seg")
    d(t, "OBJECT_MASK_THRESHOLD", 0.8, "min class score of a kept known query")
    d(t, "OVERLAP_THRESHOLD", 0.8, "min kept area / original area of a segment")
    d(t, "SEM_SEG_POSTPROCESSING_BEFORE_INFERENCE", False, "unused, Mask2Former compat")

    # ---------------------------------------------------------------- SEM_SEG_HEAD
    ssh = cfg.MODEL.SEM_SEG_HEAD
    d(ssh, "MASK_DIM", 256, "channels of the per-pixel mask embedding")
    d(ssh, "TRANSFORMER_ENC_LAYERS", 6, "deformable encoder layers in the pixel decoder")
    d(ssh, "PIXEL_DECODER_NAME", "H2FMSDeformAttnPixelDecoder", "pixel decoder registry name")
    d(ssh, "DEFORMABLE_TRANSFORMER_ENCODER_IN_FEATURES", ["res3", "res4", "res5"], "levels")
    d(ssh, "DEFORMABLE_TRANSFORMER_ENCODER_N_POINTS", 4, "sampling points per level/head")
    d(ssh, "DEFORMABLE_TRANSFORMER_ENCODER_N_HEADS", 8, "deformable attention heads")
    d(ssh, "DEFORMABLE_TRANSFORMER_ENCODER_DIM_FEEDFORWARD", 1024, "encoder FFN width")
    d(ssh, "DEFORMABLE_ATTENTION_BACKEND", "pytorch", "deformable attention kernel")

    # ---------------------------------------------------------------- MOBILENET (backbone)
    mnv2 = _subnode(cfg.MODEL, "MOBILENET_V2")
    d(mnv2, "OUT_FEATURES", ["res2", "res3", "res4", "res5"], "stages returned")
    d(mnv2, "FREEZE_AT", 0, "freeze the stem and the first N stages (0 = train all)")
    d(mnv2, "NORM", "FrozenBN", "BN, FrozenBN or SyncBN")
    d(mnv2, "PRETRAINED", "", "'' or 'fdet-offline' (ImageNet weights shipped on PyPI)")

    # ---------------------------------------------------------------- HYP2FORMER
    h = _subnode(cfg.MODEL, "HYP2FORMER")
    d(h, "HYPERBOLIC_ON", False, "hyperbolic embeddings + L_hyp; off = the Mask2Former baseline")
    d(h, "CURVATURE", 0.1, "c of the Lorentz model (curvature -c); 0 = Euclidean limit")
    d(h, "LEARN_CURVATURE", False, "learn log(c) (needs c > 0)")
    d(h, "HIERARCHY", "", "hierarchy YAML (path or packaged name); '' = train dataset's metadata")
    d(h, "PROXY_INIT_STD", 0.0, "std of initial leaf tangent vectors; 0 = 1/sqrt(D)")
    eh = _subnode(h, "EMBED_HEAD")
    d(eh, "NAME", "LorentzEmbeddingHead", "name in HYP2FORMER_EMBEDDING_HEAD_REGISTRY")
    d(eh, "DIM", 256, "D, hyperbolic embedding dimension")
    d(eh, "PROJECTION", "linear", "linear (bias-free) or identity (needs DIM == HIDDEN_DIM)")
    d(eh, "LEARN_SCALE", True, "learnable scale alpha before exp_map0 (init 1/sqrt(D), <= 1)")
    lo = _subnode(h, "LOSS")
    d(lo, "WEIGHT", 0.5, "lambda, weight of L_hyp at every deep-supervision stage")
    d(lo, "ALPHA_LEAF", 5.0, "scale of level-0 proxies")
    d(lo, "ALPHA_ANC", 2.5, "scale of ancestor proxies (levels >= 1)")
    d(lo, "DELTA", 0.5, "margin")
    d(lo, "LEAF_ONLY", False, "ablation: L_leaf without L_ancestor")
    d(lo, "EXCLUDE_ROOT", True, "drop the root (positive for every sample) from the loss")
    d(lo, "USE_IGNORED", True, "unmatched queries are pulled to the `ignored` proxy")
    mi = _subnode(h, "MINING")
    d(mi, "MODE", "closed", "panoptic inference hook: closed | all_remaining | hierarchy")
    d(mi, "TOP_K", 0, "unknowns per image at most (hierarchy mode); 0 = ceil(Q / 10)")
    # The paper's rule by default: chosen on shapes_ow val_open_tune against 'segments' (docs/tradeoff/).
    d(mi, "TOP_K_SCOPE", "queries", "what K counts: 'queries' (the top-K candidates enter the mask competition, "
      "the paper's rule) or 'segments' (top-K of the candidates that win a segment in it)")
    d(mi, "BETA", 4.0, "weight of S_hier in s = S_div + beta * S_hier (COCO 4, Cityscapes 1)")
    d(mi, "LEVEL_SCORES", [2.0, 4.0, 2.0], "a_l of S_hier for levels 0..L-2 (H4: 2, 4, 2)")
    d(mi, "DIV_WEIGHTS", [2.0, 3.0, 3.0, 0.5], "w_i of S_div: object subtree, then levels 0..L-2")
    d(mi, "DIAGNOSTICS", False, "inference also returns every candidate's mask, s and object consistency "
      "(mining_candidates) for the evaluator's AUROC of s; costs one mask upsampling per candidate")
    d(mi, "ANOMALY_MAP", "", "inference also returns a per-pixel unknown score anomaly_map [H, W] in [0, 1] "
      "(docs/METHOD.md, modeling/postprocess/anomaly.py): '' (off) | 'segment' (the competition score of the "
      "pixel's unknown segment, 0 elsewhere) | 'dense' (the best unknown candidate's objectness x mask "
      "probability, before the cap) | 'hierarchy' (every query's hierarchy score weighted by its share of the "
      "pixel; MODE hierarchy) | 'rba' (RbA's rejected-by-all score) | 'max_softmax' | 'max_logit' (of the "
      "per-pixel class scores)")
    # null (None) so that YAML and the command line may give a string or a number (yacs accepts
    # any type in place of None): null / 'objectness' = 1 - p(no-object); a number in [0, 1].
    d(mi, "UNKNOWN_SCORE", None, "competition score of unknowns: 'objectness' (default; null) or a number")
    # Two opt-in extensions, NOT the paper's method (modeling/postprocess/extensions.py); off by default.
    mq = _subnode(mi, "MASK_QUALITY")
    d(mq, "POWER", 0.0, "extension: unknown competition score = objectness * mask quality^POWER; 0 = off")
    d(mq, "MIN_SCORE", 0.0, "extension: unknown candidates whose competition score is <= this are dropped; 0 = off")
    kr = _subnode(mi, "KNOWN_REJECTION")
    d(kr, "MEASURE", "", "extension: '' (off) | 'entropy' (normalised, in [0, 1]) | 'leaf_distance'; a kept known "
      "thing query whose measure is above THRESHOLD becomes an unknown candidate")
    d(kr, "THRESHOLD", 0.0, "extension: the KNOWN_REJECTION.MEASURE value above which a known query is rejected")
    pg = _subnode(h, "PARAM_GROUP")
    d(pg, "LR_MULTIPLIER", 100.0, "lr multiplier of proxies, scale and curvature (Proxy Anchor: 100)")
    d(pg, "WEIGHT_DECAY", 0.0, "weight decay of that group")
    return cfg


ZOO_PREFIX = "zoo://"


def config_file_path(config_file: str) -> str:
    """The file to merge for ``config_file``: a zoo model name ``zoo://NAME`` means its
    ``zoo://NAME/config.yaml`` (read through detectron2's ``PathManager``); anything else is
    returned as it is."""
    if config_file.startswith(ZOO_PREFIX) and not config_file.endswith((".yaml", ".yml")):
        return config_file.rstrip("/") + "/config.yaml"
    return config_file


def merge_into(cfg: CN, config_file: str | None, opts: list[str]) -> None:
    """Merge a file (a path or ``zoo://NAME``) and overrides into ``cfg``, explaining unknown keys
    (the loaders then register what ``DATASETS.REGISTER`` describes:
    :func:`hyp2former.data.core.description.register_datasets_from_cfg`)."""
    where = config_file or "opts"
    if config_file and not config_file.startswith(ZOO_PREFIX) and "://" not in config_file \
            and not Path(config_file).is_file():
        raise MissingInputError(f"the config file {config_file} does not exist (looked in {Path.cwd()})")
    try:
        if config_file:
            cfg.merge_from_file(config_file_path(config_file))
        where = "the command-line overrides"
        if opts:
            cfg.merge_from_list(opts)
    except ValueError as e:  # yacs: a value of another type than the key's default
        raise ConfigTypeError(f"{e} (in {where}); give the value in the key's type (e.g. -1.0 for a float)") from e
    except (KeyError, AssertionError) as e:
        # yacs raises KeyError for unknown keys in files, AssertionError in merge_from_list.
        if isinstance(e, AssertionError) and "Non-existent key" not in str(e):
            raise
        raise UnknownConfigKeyError(
            f"{e.args[0] if e.args else e} (in {where}). Hyp2Former keys "
            "exist only after `add_hyp2former_config(cfg)`: build the cfg with "
            "`hyp2former.add_hyp2former_config(get_cfg())` or `hyp2former.load_config(...)`, "
            "and check the key's spelling."
        ) from e
