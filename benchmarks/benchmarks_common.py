"""Helpers shared by the benchmark scripts (run as ``python benchmarks/<script>.py``). Light: a
script imports :func:`help_first` before torch, so that ``--help`` answers at once."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from hyp2former_eval import jsonio
from hyp2former_eval.command import help_wanted

__all__ = ["help_first", "register_coco133", "write_json"]


def register_coco133() -> str:
    """A metadata-only dataset name with the 133 COCO classes and the COCO H4 hierarchy
    (registered, as the model's build requires; it holds no images)."""
    from detectron2.data import DatasetCatalog, MetadataCatalog

    from hyp2former.data import panoptic_metadata
    from hyp2former_data.coco import coco_categories

    name = "bench_coco133_metadata"
    if name not in DatasetCatalog.list():
        DatasetCatalog.register(name, _no_images)
    meta = MetadataCatalog.get(name)
    if getattr(meta, "known_classes", None) is None:
        meta.set(**panoptic_metadata(coco_categories()), hierarchy="coco_panoptic_h4.yaml")
    return name


def _no_images() -> list[dict]:
    raise RuntimeError("bench_coco133_metadata holds metadata only (the benchmarks build models from it)")


def write_json(path: str, payload: dict) -> None:
    """Write a benchmark's figures (the ``--json PATH`` convention), with the thread count."""
    if not path:
        return
    import torch

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(jsonio.dumps({**payload, "threads": torch.get_num_threads(), "torch": torch.__version__},
                                     indent=2))


def help_first(parser: Callable[[], argparse.ArgumentParser]) -> None:
    """Print ``parser()``'s help and exit 0 when the command line asks for it; call it above the
    script's heavy imports (torch, detectron2, the package)."""
    if help_wanted(sys.argv[1:]):
        parser().print_help()
        raise SystemExit(0)
