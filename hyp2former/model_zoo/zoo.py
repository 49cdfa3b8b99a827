"""Model zoo lookup and checkpoint loading (see the package docstring)."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import torch
from torch import nn

from ..config import add_hyp2former_config, merge_into

__all__ = ["ZOO_MODELS", "get", "get_checkpoint_path", "get_config", "list_models", "load_checkpoint",
           "load_config"]

logger = logging.getLogger(__name__)

ROOT = Path(__file__).resolve().parent / "checkpoints"
WEIGHTS_FILE = "model_final_fp16.pth"
URI = "zoo://"


def _folder(name: str) -> Path:
    return ROOT / name.replace("/", "__")


def list_models() -> list[str]:
    """Names of the models whose folder holds a config and weights."""
    if not ROOT.is_dir():
        return []
    return sorted(
        p.name.replace("__", "/") for p in ROOT.iterdir()
        if (p / "config.yaml").is_file() and (p / WEIGHTS_FILE).is_file()
    )


ZOO_MODELS = tuple(list_models())


def _check(name: str) -> Path:
    folder = _folder(name)
    if not (folder / "config.yaml").is_file():
        raise KeyError(f"no zoo model {name!r}; available: {list_models()}")
    return folder


def get_checkpoint_path(name: str) -> Path:
    """Path of the packaged fp16 weights of ``name``."""
    path = _check(name) / WEIGHTS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"zoo model {name!r} has a config but no weights at {path}")
    return path


def load_config(config_file: str, opts: list[str] | None = None):
    """Build a cfg with every Hyp2Former key, merge ``config_file`` then ``opts``.

    ``config_file`` may be ``zoo://NAME``: the zoo model's training config, with
    ``MODEL.WEIGHTS`` pointing at its packaged weights.

    Raises:
        UnknownConfigKeyError: a key in the file or ``opts`` does not exist; the message
            says to call ``add_hyp2former_config`` when building the cfg by hand.
    """
    from detectron2.config import get_cfg

    if config_file.startswith(URI):
        cfg = get_config(config_file[len(URI):])
        merge_into(cfg, None, opts or [])
        return cfg
    cfg = add_hyp2former_config(get_cfg())
    merge_into(cfg, config_file, opts or [])
    return cfg


def get_config(name: str, trained: bool = True):
    """The model's training config (a detectron2 CfgNode); ``MODEL.WEIGHTS`` set if ``trained``."""
    from detectron2.config import get_cfg

    cfg = add_hyp2former_config(get_cfg())
    merge_into(cfg, str(_check(name) / "config.yaml"), [])
    if trained:
        cfg.MODEL.WEIGHTS = URI + name
    return cfg


def get(name: str, trained: bool = True, device: str = "cpu") -> nn.Module:
    """Build the zoo model ``name`` in eval mode (with weights if ``trained``)."""
    from detectron2.modeling import build_model

    cfg = get_config(name, trained)
    cfg.MODEL.DEVICE = device
    model = build_model(cfg)
    if trained:
        load_checkpoint(model, cfg.MODEL.WEIGHTS)
    return model.eval()


def train_info(name: str) -> dict:
    return json.loads((_check(name) / "train_info.json").read_text())


def load_checkpoint(model: nn.Module, weights: str) -> None:
    """Load ``weights`` into ``model``: a ``zoo://`` name, a zoo fp16 file, or any detectron2
    checkpoint. ``""`` loads nothing.

    Zoo files hold ``{"model": state_dict (floating tensors in fp16)}``; they are cast to the
    model's parameter dtypes and loaded strictly (every key must match).
    """
    if not weights:
        return
    if weights.startswith(URI):
        weights = str(get_checkpoint_path(weights[len(URI):]))
    if weights.endswith("_fp16.pth"):
        state = torch.load(weights, map_location="cpu", weights_only=True)["model"]
        own = model.state_dict()
        state = {k: v.to(own[k].dtype) if k in own else v for k, v in state.items()}
        model.load_state_dict(state, strict=True)
        logger.info("loaded zoo weights %s", weights)
        return
    from detectron2.checkpoint import DetectionCheckpointer

    DetectionCheckpointer(model).load(weights)
