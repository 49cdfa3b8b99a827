"""Hyp2Former's model zoo: checkpoints trained on ``shapes_ow`` that ship inside the package.

Each model lives in ``checkpoints/<name with / as __>/`` with ``config.yaml`` (the exact
training config), ``model_final_fp16.pth`` (weights stored as fp16), ``log.txt``,
``metrics.json`` and ``train_info.json`` (command, iterations, wall time, hardware).

    from hyp2former import model_zoo
    cfg = model_zoo.get_config("shapes_ow/mask2former_mnv2")
    model = model_zoo.get("shapes_ow/mask2former_mnv2")        # built + weights loaded

``MODEL.WEIGHTS: "zoo://shapes_ow/mask2former_mnv2"`` resolves to the packaged file.
"""

from .zoo import ZOO_MODELS, get, get_checkpoint_path, get_config, list_models, load_checkpoint, load_config

__all__ = ["ZOO_MODELS", "get", "get_checkpoint_path", "get_config", "list_models", "load_checkpoint", "load_config"]
