"""Class hierarchy files: reading and checking them, as lists (no torch).

Schema (DESIGN §4): a YAML file whose single top-level key is the root. Every node maps to its
children: a mapping for inner nodes, or a list of leaf names. The root's children are exactly
``object`` (things), ``background`` (stuff) and ``ignored`` (an empty list). Inside ``object``
and ``background`` every leaf sits at level 0 (the same depth); the root is level ``L - 1``.
A held-out (unknown) class may be recorded where it would sit, as a list item
``{held_out: name}``: it is *not* a node (it has no proxy) and serves analysis plots only.

Node order, fixed so that the model's tensors line up with it: the known dataset classes first,
in contiguous-id order (node ``i`` is class ``i``), then ``ignored``, then inner nodes by
increasing level (file order within a level), the root last. The model's tensors of a checked
tree are :class:`hyp2former.hyperbolic.Hierarchy` (``load_hierarchy``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from hyp2former_eval.user_errors import UserInputError

from .packaged import packaged

__all__ = ["HELD_OUT_KEY", "ROOT_CHILDREN", "HierarchyError", "HierarchyTree", "hierarchy_path", "parse_hierarchy"]

ROOT_CHILDREN = ("object", "background", "ignored")
HELD_OUT_KEY = "held_out"


class HierarchyError(UserInputError, ValueError):
    """A hierarchy file breaks the schema; the message names the file and the node."""


def hierarchy_path(name: str | os.PathLike) -> Path:
    """A path as given, or a file name in ``hyp2former/data/hierarchies/``."""
    p = Path(name)
    if p.is_file():
        return p
    packaged_file = packaged("hierarchies", str(name))
    if packaged_file.is_file():
        return packaged_file
    raise FileNotFoundError(f"hierarchy file {name!r} not found (as a path, or in {packaged_file.parent})")


@dataclass
class HierarchyTree:
    """A checked hierarchy as lists.

    Attributes:
        names: ``[N]`` node names in the order described in the module docstring.
        level: ``[N]``, 0 for leaves, ``depth - 1`` for the root.
        parent: ``[N]``, ``-1`` for the root.
        num_classes: ``K``, known classes (nodes ``0..K-1``).
        ignored: index of ``ignored``; root: index of the root.
        held_out: held-out class name -> name of the node it would sit under.
    """

    names: list[str]
    level: list[int]
    parent: list[int]
    num_classes: int
    ignored: int
    root: int
    source: str = ""
    held_out: dict[str, str] = field(default_factory=dict)

    @property
    def depth(self) -> int:
        """``L``, the number of levels."""
        return max(self.level) + 1

    @property
    def num_nodes(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def ancestors(self, i: int) -> list[int]:
        """``i`` and its ancestors, the root last."""
        out = [i]
        while self.parent[out[-1]] >= 0:
            out.append(self.parent[out[-1]])
        return out

    def under(self, i: int, top: str) -> bool:
        """Whether node ``i`` is ``top`` or below it (``top``: ``object`` / ``background``)."""
        return self.index(top) in self.ancestors(i)


def _err(source: str, path: list[str], msg: str) -> HierarchyError:
    where = "/".join(path) if path else "<top>"
    return HierarchyError(f"{source}: node '{where}': {msg}")


def parse_hierarchy(
    path_or_name: str | os.PathLike | dict,
    class_names: list[str],
    thing_classes: list[str] | set[str],
) -> HierarchyTree:
    """Read and validate a hierarchy against the dataset's known classes.

    Args:
        path_or_name: a YAML path, a file name in the packaged hierarchies, or the parsed dict.
        class_names: known class names in contiguous-id order.
        thing_classes: the names among them that are things.

    Raises:
        HierarchyError: the file breaks the schema (names the offending node).
    """
    if isinstance(path_or_name, dict):
        tree, source = path_or_name, "<dict>"
    else:
        p = hierarchy_path(path_or_name)
        source = str(p)
        with open(p) as f:
            tree = yaml.safe_load(f)
    if not isinstance(tree, dict) or len(tree) != 1:
        raise _err(source, [], "the file must have exactly one top-level key (the root)")
    thing_set = set(thing_classes)
    root_name, root_children = next(iter(tree.items()))
    if not isinstance(root_children, dict):
        raise _err(source, [str(root_name)], "the root must map to its children")
    if sorted(map(str, root_children)) != sorted(ROOT_CHILDREN):
        raise _err(source, [str(root_name)],
                   f"the root's children must be exactly {list(ROOT_CHILDREN)}, got {list(root_children)}")
    if root_children["ignored"] not in ([], None):
        raise _err(source, [str(root_name), "ignored"], "'ignored' must map to an empty list")

    parents: dict[str, str | None] = {str(root_name): None}
    depth_of: dict[str, int] = {str(root_name): 0}
    order: list[str] = [str(root_name)]
    held_out: dict[str, str] = {}
    leaves: dict[str, list[str]] = {}  # leaf -> path

    def add(name, parent: str, path: list[str]) -> str:
        if not isinstance(name, str) or not name:
            raise _err(source, path, f"node names must be non-empty strings, got {name!r}")
        if name in path:
            raise _err(source, path + [name], "cycle: the node is its own ancestor")
        if name in parents:
            raise _err(source, path + [name], "duplicate node name")
        parents[name] = parent
        depth_of[name] = len(path)
        order.append(name)
        return name

    def walk(node: str, children, path: list[str]) -> None:
        if isinstance(children, dict):
            if not children:
                raise _err(source, path, "an inner node needs children")
            for child, grand in children.items():
                add(child, node, path)
                walk(child, grand, path + [child])
        elif isinstance(children, list):
            if not children and node != "ignored":
                raise _err(source, path, "an empty list: a leaf must be listed by its parent")
            for item in children:
                if isinstance(item, dict) and set(item) == {HELD_OUT_KEY}:
                    held_out[str(item[HELD_OUT_KEY])] = node
                    continue
                add(item, node, path)
                leaves[item] = path + [item]
        elif children is None and node == "ignored":
            return
        else:
            raise _err(source, path, f"children must be a mapping or a list, got {type(children).__name__}")

    for child in ROOT_CHILDREN:
        add(child, str(root_name), [str(root_name)])
        if child == "ignored":
            continue
        walk(child, root_children[child], [str(root_name), child])

    depth = max(depth_of.values()) + 1  # L
    for leaf, path in leaves.items():
        if leaf not in class_names:
            raise _err(source, path, "leaf is not a dataset class")
        top = path[1]
        if top == "object" and leaf not in thing_set:
            raise _err(source, path, "a stuff class under 'object'")
        if top == "background" and leaf in thing_set:
            raise _err(source, path, "a thing class under 'background'")
        if depth_of[leaf] != depth - 1:
            raise _err(source, path, f"leaf at level {depth - 1 - depth_of[leaf]}; every leaf must be at level 0 "
                       f"(depth {depth - 1} below the root)")
    missing = [c for c in class_names if c not in leaves]
    if missing:
        raise _err(source, [str(root_name)], f"dataset classes missing from the hierarchy: {missing}")
    for name in ("object", "background"):
        if not any(path[1] == name for path in leaves.values()):
            raise _err(source, [str(root_name), name], "subtree without leaves")

    # Node order: classes, ignored, inner nodes by level (file order), root.
    inner = [n for n in order if n not in leaves and n != "ignored"]
    inner.sort(key=lambda n: -depth_of[n])  # stable: deeper (lower level) first
    names = list(class_names) + ["ignored"] + inner
    idx = {n: i for i, n in enumerate(names)}
    return HierarchyTree(
        names=names, level=[depth - 1 - depth_of[n] for n in names],
        parent=[idx[parents[n]] if parents[n] is not None else -1 for n in names],
        num_classes=len(class_names), ignored=idx["ignored"], root=idx[str(root_name)], source=source,
        held_out=held_out,
    )
