"""Hyp2Former's model zoo: checkpoints trained on ``shapes_ow`` that ship inside the package.

Each model lives in ``checkpoints/<name with / as __>/`` with ``config.yaml`` (the exact
training config), ``model_final_fp16.pth`` (weights stored as fp16), ``log.txt``,
``metrics.json`` and ``train_info.json`` (command, iterations, wall time, hardware).

    from hyp2former import model_zoo
    cfg = model_zoo.get_config("shapes_ow/mask2former_mnv2")
    model = model_zoo.get("shapes_ow/mask2former_mnv2")        # built + weights loaded

``zoo://NAME`` is a detectron2 path (``PathManager``, registered at import): the packaged
weights, for ``MODEL.WEIGHTS``, ``DetectionCheckpointer`` and ``DefaultPredictor``;
``zoo://NAME/config.yaml`` (or ``--config-file zoo://NAME``) is the config, which carries the
object threshold and mining settings chosen for the model on ``val_open_tune``. In the shape of
``detectron2.model_zoo``: :func:`get_config_file` (a local path) and :func:`get_checkpoint_url`.
"""

from .zoo import (
    ZOO_MODELS,
    get,
    get_checkpoint_path,
    get_checkpoint_url,
    get_config,
    get_config_file,
    list_models,
    load_checkpoint,
    load_config,
)

__all__ = ["ZOO_MODELS", "get", "get_checkpoint_path", "get_checkpoint_url", "get_config", "get_config_file",
           "list_models", "load_checkpoint", "load_config"]
