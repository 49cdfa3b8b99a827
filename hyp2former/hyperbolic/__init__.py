"""Hyperbolic parts of Hyp2Former: Lorentz maths, hierarchies, proxies, L_hyp, embedding head."""

from . import lorentz
from .branch import HyperbolicBranch, build_hyperbolic_branch
from .embedding_head import HYP2FORMER_EMBEDDING_HEAD_REGISTRY, Curvature, LorentzEmbeddingHead
from .hierarchy import Hierarchy, HierarchyError, hierarchy_path, load_hierarchy
from .loss import HierarchicalProxyAnchorLoss, hierarchical_proxy_anchor_loss
from .proxies import HYPERBOLIC_PARAM_GROUP, HierarchicalProxies

__all__ = [
    "lorentz",
    "Curvature",
    "HYP2FORMER_EMBEDDING_HEAD_REGISTRY",
    "HYPERBOLIC_PARAM_GROUP",
    "Hierarchy",
    "HierarchyError",
    "HierarchicalProxies",
    "HierarchicalProxyAnchorLoss",
    "HyperbolicBranch",
    "LorentzEmbeddingHead",
    "build_hyperbolic_branch",
    "hierarchical_proxy_anchor_loss",
    "hierarchy_path",
    "load_hierarchy",
]
