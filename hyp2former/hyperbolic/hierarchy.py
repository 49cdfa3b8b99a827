"""Class hierarchies as the model's tensors: a checked hierarchy file -> :class:`Hierarchy`.

The file's schema, its checks and the node order are :mod:`hyp2former_data.hierarchy`'s (no
torch: ``tools/make_hierarchy.py`` runs on it); this module builds the tensors the proxies, the
loss and the mining read from the checked tree (:class:`~hyp2former_data.hierarchy.HierarchyTree`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import torch
from torch import Tensor

from hyp2former_data.hierarchy import (
    HELD_OUT_KEY,
    ROOT_CHILDREN,
    HierarchyError,
    HierarchyTree,
    hierarchy_path,
    parse_hierarchy,
)

__all__ = ["Hierarchy", "HierarchyError", "load_hierarchy", "hierarchy_path", "ROOT_CHILDREN", "HELD_OUT_KEY"]


@dataclass
class Hierarchy:
    """A validated hierarchy.

    Attributes:
        names: ``[N]`` node names in the order described in :mod:`hyp2former_data.hierarchy`.
        level: ``[N]`` long, 0 for leaves, ``depth - 1`` for the root.
        parent: ``[N]`` long, ``-1`` for the root.
        ancestors: ``[N, N]`` bool, ``ancestors[i, j]``: ``j`` is ``i`` or an ancestor of ``i``.
        child_matrix: ``[N, N]`` float, ``child_matrix[p, i] = 1`` when ``i`` is a child of ``p``.
        object_mask / background_mask: ``[N]`` bool, the subtree (its top node included).
        learnable: ``[N]`` bool, nodes with their own proxy parameter (leaves and ``ignored``).
        num_classes: ``K``, known classes (nodes ``0..K-1``).
        ignored: index of ``ignored``; root: index of the root.
        held_out: held-out class name -> name of the node it would sit under.
        tree: the checked tree as lists (what the drawing and text tools read).
    """

    names: list[str]
    level: Tensor
    parent: Tensor
    ancestors: Tensor
    child_matrix: Tensor
    object_mask: Tensor
    background_mask: Tensor
    learnable: Tensor
    num_classes: int
    ignored: int
    root: int
    source: str = ""
    held_out: dict[str, str] = field(default_factory=dict)
    tree: HierarchyTree | None = None

    @property
    def depth(self) -> int:
        """``L``, the number of levels."""
        return int(self.level.max()) + 1

    @property
    def num_nodes(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def levels_bottom_up(self) -> list[Tensor]:
        """Indices of the non-learnable nodes of each level ``1..L-1`` (centroid order)."""
        out = []
        for lvl in range(1, self.depth):
            idx = ((self.level == lvl) & ~self.learnable).nonzero().squeeze(1)
            if idx.numel():
                out.append(idx)
        return out

    @classmethod
    def from_tree(cls, tree: HierarchyTree) -> Hierarchy:
        """The tensors of a checked ``tree``."""
        n_nodes = tree.num_nodes
        parent = torch.tensor(tree.parent, dtype=torch.long)
        anc = torch.zeros(n_nodes, n_nodes, dtype=torch.bool)
        for i in range(n_nodes):
            anc[i, tree.ancestors(i)] = True
        child = torch.zeros(n_nodes, n_nodes)
        for i, p in enumerate(tree.parent):
            if p >= 0:
                child[p, i] = 1.0
        learnable = torch.zeros(n_nodes, dtype=torch.bool)
        learnable[: tree.num_classes] = True
        learnable[tree.ignored] = True
        return cls(
            names=list(tree.names), level=torch.tensor(tree.level, dtype=torch.long), parent=parent, ancestors=anc,
            child_matrix=child, object_mask=anc[:, tree.index("object")].clone(),
            background_mask=anc[:, tree.index("background")].clone(), learnable=learnable,
            num_classes=tree.num_classes, ignored=tree.ignored, root=tree.root, source=tree.source,
            held_out=dict(tree.held_out), tree=tree,
        )


def load_hierarchy(
    path_or_name: str | os.PathLike | dict,
    class_names: list[str],
    thing_classes: list[str] | set[str],
) -> Hierarchy:
    """The model's tensors of a hierarchy read and checked against the dataset's known classes
    by :func:`hyp2former_data.hierarchy.parse_hierarchy` (same arguments; raises its
    ``HierarchyError``, which names the file and the node)."""
    return Hierarchy.from_tree(parse_hierarchy(path_or_name, class_names, thing_classes))
