"""Hyp2Former: hierarchy-aware hyperbolic embeddings for open-set panoptic segmentation.

``import hyp2former`` registers every component in detectron2's registries (meta-architecture
``Hyp2Former``, head ``Hyp2FormerHead``, backbone ``build_mobilenet_v2_backbone``) and in the
project's own (pixel decoders, transformer decoders, mappers, evaluators), and registers the
built-in datasets (lazily: no data is read at import).
"""

__version__ = "0.1.0"

from .quiet import drop_cpu_only_cuda_notice, importing_dependencies

drop_cpu_only_cuda_notice()
with importing_dependencies():
    from . import (
        data,  # noqa: F401  (registers datasets and mappers)
        modeling,  # noqa: F401  (registers the model components)
    )
    from .config import add_hyp2former_config
    from .data import build_mapper
    from .evaluation import build_evaluator
    from .model_zoo import load_config
    from .modeling import Hyp2Former, Hyp2FormerHead
    from .solver import build_optimizer

__all__ = [
    "__version__",
    "add_hyp2former_config",
    "load_config",
    "build_mapper",
    "build_evaluator",
    "build_optimizer",
    "Hyp2Former",
    "Hyp2FormerHead",
]
