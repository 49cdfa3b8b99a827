"""Model zoo lookup and checkpoint loading (see the package docstring)."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import torch
from torch import nn

from hyp2former_eval.user_errors import UserInputError

from ..config import add_hyp2former_config, config_file_path, merge_into
from ..data.core.description import register_datasets_from_cfg
from .paths import PREFIX as URI
from .paths import WEIGHTS_FILE, check_config_file, check_weights, list_models, register_zoo_handler, resolve
from .paths import folder as _folder

__all__ = ["ZOO_MODELS", "ZooModelNotFoundError", "get", "get_checkpoint_path", "get_checkpoint_url", "get_config",
           "get_config_file", "list_models", "load_checkpoint", "load_config"]

logger = logging.getLogger(__name__)

register_zoo_handler()
ZOO_MODELS = tuple(list_models())


class ZooModelNotFoundError(UserInputError, KeyError):
    """A zoo name that no packaged model has (the message lists the names there are)."""

    def __str__(self) -> str:  # KeyError's str() would quote the message
        return str(self.args[0])


def _check(name: str) -> Path:
    folder = _folder(name)
    if not (folder / "config.yaml").is_file():
        raise ZooModelNotFoundError(f"no zoo model {name!r} (and no training output folder of that name); "
                                    f"available: {list_models()}")
    return folder


def get_checkpoint_path(name: str) -> Path:
    """Path of the packaged fp16 weights of ``name``."""
    path = _check(name) / WEIGHTS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"zoo model {name!r} has a config but no weights at {path}")
    return path


def get_config_file(name: str) -> str:
    """Local path of the zoo model's ``config.yaml`` (as ``detectron2.model_zoo.get_config_file``).

    The file is the training config with the settings chosen for the model on
    ``val_open_tune`` (object threshold, mining) and ``MODEL.WEIGHTS: zoo://NAME``.
    """
    return str(_check(name) / "config.yaml")


def get_checkpoint_url(name: str) -> str:
    """``zoo://NAME``: the weights as a path that detectron2's ``PathManager`` resolves
    (``MODEL.WEIGHTS``, ``DetectionCheckpointer``), as ``detectron2.model_zoo.get_checkpoint_url``."""
    _check(name)
    return URI + name


def load_config(config_file: str, opts: list[str] | None = None, weights_must_exist: bool = True):
    """Build a cfg with every Hyp2Former key, merge ``config_file`` then ``opts``.

    ``config_file`` may be ``zoo://NAME`` (the zoo model's config, weights included) or any
    path ``PathManager`` reads. ``weights_must_exist``: a ``MODEL.WEIGHTS`` that names no file or
    zoo model is an error (off for a run that resumes from its own last checkpoint).

    Raises:
        UnknownConfigKeyError: a key in the file or ``opts`` does not exist; the message
            says to call ``add_hyp2former_config`` when building the cfg by hand.
        MissingInputError: a ``zoo://`` name the zoo lacks (the message lists its names), or a
            ``MODEL.WEIGHTS`` file that does not exist.
    """
    from detectron2.config import get_cfg

    if config_file:
        check_config_file(config_file_path(config_file))
    cfg = add_hyp2former_config(get_cfg())
    merge_into(cfg, config_file, opts or [])
    if weights_must_exist:
        check_weights(cfg.MODEL.WEIGHTS)
    register_datasets_from_cfg(cfg, config_file_path(config_file) if config_file else None)
    return cfg


def get_config(name: str, trained: bool = True):
    """The zoo model's config (a detectron2 CfgNode): its training config with the settings
    chosen on ``val_open_tune``; ``MODEL.WEIGHTS`` is ``zoo://NAME`` if ``trained``, else ``""``."""
    from detectron2.config import get_cfg

    cfg = add_hyp2former_config(get_cfg())
    merge_into(cfg, get_config_file(name), [])
    cfg.MODEL.WEIGHTS = URI + name if trained else ""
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
        weights = str(resolve(weights))
    if weights.endswith("_fp16.pth"):
        state = torch.load(weights, map_location="cpu", weights_only=True)["model"]
        own = model.state_dict()
        state = {k: v.to(own[k].dtype) if k in own else v for k, v in state.items()}
        model.load_state_dict(state, strict=True)
        logger.info("loaded zoo weights %s", weights)
        return
    from detectron2.checkpoint import DetectionCheckpointer

    DetectionCheckpointer(model).load(weights)
