"""Export for deployment: a model's network and post-processing as ONNX or TorchScript graphs
plus ``runtime.json``, run by :mod:`hyp2former_runtime` without detectron2
(``tools/export_model.py`` is the command line)."""

from .exporter import FORMATS, check_export, export_model
from .modules import ExportableNetwork, ExportablePostprocess
from .spec import runtime_spec

__all__ = ["FORMATS", "ExportableNetwork", "ExportablePostprocess", "check_export", "export_model", "runtime_spec"]
