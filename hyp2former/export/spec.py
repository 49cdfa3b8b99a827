"""``runtime.json``: what a runtime needs beside the exported graphs (no detectron2 to read a
config or a dataset's metadata from)."""

from __future__ import annotations

from torch import nn

from hyp2former_runtime.runtime import SPEC_VERSION

from ..evaluation.export import contiguous_to_dataset
from ..modeling.postprocess.anomaly import DENSE_MAPS
from .modules import NETWORK_OUTPUTS, postprocess_inputs, postprocess_outputs

__all__ = ["SPEC_VERSION", "runtime_spec"]


def _mining(cfg, model: nn.Module) -> dict:
    m = cfg.MODEL.HYP2FORMER.MINING
    mining = model.postprocess.mining
    hook = mining.hook
    out = {"mode": m.MODE, "unknown_score": getattr(hook, "unknown_score", None)}
    if hasattr(hook, "top_k"):  # hierarchy mining: the settings it was built with
        out.update(top_k=hook.top_k, top_k_scope=hook.top_k_scope, beta=hook.beta,
                   level_scores=[float(v) for v in m.LEVEL_SCORES], div_weights=[float(v) for v in m.DIV_WEIGHTS])
    # The opt-in extensions (not the paper's), when on.
    if mining.mask_quality is not None:
        out["mask_quality"] = {"power": mining.mask_quality.power, "min_score": mining.mask_quality.min_score}
    if mining.known_rejection is not None:
        out["known_rejection"] = {"measure": mining.known_rejection.measure,
                                  "threshold": mining.known_rejection.threshold}
    return out


def runtime_spec(cfg, model: nn.Module, meta, files: dict[str, str], fmt: str, mask_stride: int) -> dict:
    """The spec of an exported model.

    Args:
        cfg: the model's config (thresholds, mining, normalisation, test-time resize).
        model: the built model (its hierarchy and its hook's settings).
        meta: the dataset metadata that names the classes (``DATASETS.TEST[0]``'s).
        files: graph name (``network``, ``postprocess``) -> file name.
        fmt: ``onnx`` or ``torchscript``.
        mask_stride: padded input size / mask size.
    """
    pi = model.postprocess
    num_classes = pi.num_classes
    to_dataset = contiguous_to_dataset(meta)
    colors = list(getattr(meta, "stuff_colors", []) or [])
    names = list(getattr(meta, "known_classes", []) or meta.stuff_classes[:num_classes])
    classes = [{"contiguous_id": c, "dataset_id": to_dataset.get(c), "name": names[c],
                "isthing": bool(pi.is_thing[c]), "color": list(colors[c]) if c < len(colors) else [128, 128, 128]}
               for c in range(num_classes)]
    unknown = None
    if pi.unknown_id is not None:
        unknown = {"contiguous_id": pi.unknown_id, "dataset_id": to_dataset.get(pi.unknown_id), "name": "unknown",
                   "isthing": True, "color": list(getattr(meta, "unknown_color", (220, 20, 60)))}
    hierarchy = None
    if model.hyperbolic is not None:
        h = model.hyperbolic.hierarchy
        hierarchy = {"names": list(h.names), "parent": h.parent.tolist(), "level": h.level.tolist(),
                     "source": h.source, "curvature": float(model.hyperbolic.curvature())}
    return {
        "spec_version": SPEC_VERSION,
        "format": fmt,
        "precision": str(model.precision),  # the network's (MODEL.PRECISION); its outputs are float32
        "files": files,
        "network_outputs": list(NETWORK_OUTPUTS if hierarchy is not None else NETWORK_OUTPUTS[:2]),
        "postprocess_inputs": list(postprocess_inputs(hierarchy is not None)),
        "postprocess_outputs": list(postprocess_outputs(pi.anomaly_map_kind in DENSE_MAPS)),
        "anomaly_map": pi.anomaly_map_kind,  # MODEL.HYP2FORMER.MINING.ANOMALY_MAP ('': none)
        "input": {
            "format": cfg.INPUT.FORMAT,
            "pixel_mean": [float(v) for v in cfg.MODEL.PIXEL_MEAN],
            "pixel_std": [float(v) for v in cfg.MODEL.PIXEL_STD],
            "min_size_test": int(cfg.INPUT.MIN_SIZE_TEST),
            "max_size_test": int(cfg.INPUT.MAX_SIZE_TEST),
            "resize": "shortest_edge_bilinear",
            "size_divisibility": int(model.size_divisibility),
            "mask_stride": mask_stride,
        },
        "num_queries": int(model.num_queries),
        "num_classes": num_classes,
        "no_object_index": num_classes,
        "classes": classes,
        "unknown": unknown,
        "label_divisor": int(getattr(meta, "label_divisor", 1000)),
        "hierarchy": hierarchy,
        "thresholds": {"object_mask_threshold": float(pi.object_mask_threshold),
                       "overlap_threshold": float(pi.overlap_threshold)},
        "mining": _mining(cfg, model),
    }
