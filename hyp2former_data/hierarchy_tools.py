"""Making hierarchy files: drafts from a dataset's categories or a user's tree, text and pictures.

``tools/make_hierarchy.py`` is the command line; the rules a file must follow are
:mod:`.hierarchy`'s (and docs/CUSTOM_DATASET.md, "The hierarchy file"). Two input forms of a
user's tree are accepted:

* the hierarchy format itself (nested mappings ending in lists of leaves), possibly without the
  ``ignored`` node (added) and with held-out classes as plain leaves (turned into markers);
* a flat ``{parents: {node: parent, ...}}`` mapping, one line per node, whose tops are
  ``object`` and ``background``; cycles and dangling parents are reported by node.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from .hierarchy import HELD_OUT_KEY, ROOT_CHILDREN, HierarchyError, HierarchyTree

__all__ = ["draft_from_categories", "dump_tree", "levels_text", "mark_held_out", "render_text",
           "tree_from_parents", "tree_layout", "normalize_tree", "draw_tree"]

ROOT = "root"


def draft_from_categories(categories: Sequence[dict], unknown: Iterable[str] = (), levels: int = 4,
                          rename: dict[str, str] | None = None) -> dict:
    """A draft tree: things under ``object``, stuff under ``background`` (by ``isthing``) and, with
    ``levels=4``, grouped by ``supercategory`` (a group named like a class is renamed, by ``rename``
    or with a ``_group`` suffix, since node names are unique). Unknown classes become
    ``{held_out: name}`` markers where they would sit. ``levels=3`` puts every class directly
    under its top node."""
    if levels not in (3, 4):
        raise HierarchyError(f"--levels: a draft has 3 (no groups) or 4 (supercategory groups) levels, got {levels}")
    rename = dict(rename or {})
    unknown = set(unknown)
    class_names = {c["name"] for c in categories}
    tree: dict = {"object": {} if levels == 4 else [], "background": {} if levels == 4 else []}
    for c in categories:
        top = "object" if c.get("isthing") else "background"
        leaf = {HELD_OUT_KEY: c["name"]} if c["name"] in unknown else c["name"]
        if levels == 3:
            tree[top].append(leaf)
            continue
        group = c.get("supercategory") or ("things" if c.get("isthing") else "stuff")
        if group in class_names or group in ROOT_CHILDREN or group == ROOT:
            group = rename.get(group, f"{group}_group")
        tree[top].setdefault(group, []).append(leaf)
    for top in ("object", "background"):
        if levels == 4:
            # A group whose classes are all held out would be an inner node with no known leaf.
            # (its held-out markers go with it: they serve analysis plots only).
            tree[top] = {g: v for g, v in tree[top].items() if any(isinstance(x, str) for x in v)}
    tree["ignored"] = []
    return {ROOT: tree}


def tree_from_parents(parents: dict, source: str = "<parents>") -> dict:
    """The nested tree of a flat ``{node: parent}`` mapping (tops: ``object`` / ``background``)."""
    parents = {str(k): (None if v is None else str(v)) for k, v in parents.items()}
    for node in parents:
        seen = [node]
        p = parents[node]
        while p is not None and p not in ("object", "background"):
            if p in seen:
                raise HierarchyError(f"{source}: node '{node}': cycle: {' -> '.join(seen + [p])}")
            if p not in parents:
                raise HierarchyError(f"{source}: node '{seen[-1]}': parent '{p}' is neither a node of the file nor "
                                     "object / background")
            seen.append(p)
            p = parents[p]
        if p is None:
            raise HierarchyError(f"{source}: node '{seen[-1]}': no parent; every chain must end at object or "
                                 "background")
    children: dict[str, list[str]] = {}
    for node, p in parents.items():
        children.setdefault(p, []).append(node)

    def build(node: str):
        kids = children.get(node, [])
        if all(k not in children for k in kids):
            return list(kids)
        leaves = [k for k in kids if k not in children]
        if leaves:
            raise HierarchyError(f"{source}: node '{node}': it has both leaves {leaves} and inner children; every leaf "
                                 "must be at the same depth")
        return {k: build(k) for k in kids}

    return {ROOT: {"object": build("object"), "background": build("background"), "ignored": []}}


def normalize_tree(tree: dict, source: str = "<tree>") -> dict:
    """A user's tree in either form (module docstring), with ``ignored`` present."""
    if not isinstance(tree, dict) or not tree:
        raise HierarchyError(f"{source}: node '<top>': expected a mapping (a nested tree, or {{parents: ...}})")
    if set(tree) == {"parents"}:
        if not isinstance(tree["parents"], dict):
            raise HierarchyError(f"{source}: node 'parents': must map each node to its parent")
        return tree_from_parents(tree["parents"], source)
    if len(tree) != 1:
        raise HierarchyError(f"{source}: node '<top>': the file must have exactly one top-level key (the root)")
    (root, body), = tree.items()
    if isinstance(body, dict) and "ignored" not in body:
        body = {**body, "ignored": []}
    return {root: body}


def mark_held_out(tree: dict, unknown: Iterable[str]) -> dict:
    """``tree`` with each leaf named in ``unknown`` turned into a ``{held_out: name}`` marker."""
    unknown = set(unknown)

    def walk(node):
        if isinstance(node, dict):
            return {k: walk(v) for k, v in node.items()}
        if isinstance(node, list):
            return [{HELD_OUT_KEY: x} if isinstance(x, str) and x in unknown else x for x in node]
        return node

    return walk(tree)


def dump_tree(tree: dict, header: str = "") -> str:
    """YAML text of ``tree`` (flow lists of leaves), ``header`` lines as ``#`` comments."""
    import yaml

    body = yaml.safe_dump(tree, sort_keys=False, default_flow_style=None, width=100, allow_unicode=True)
    return "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines()) + body


def render_text(h: HierarchyTree) -> str:
    """An indented picture of the tree, one node per line, held-out markers shown where they sit."""
    children: dict[int, list[int]] = {}
    for i, p in enumerate(h.parent):
        if p >= 0:
            children.setdefault(p, []).append(i)
    held_under: dict[str, list[str]] = {}
    for name, parent in h.held_out.items():
        held_under.setdefault(parent, []).append(name)
    lines: list[str] = []

    def walk(n: int, prefix: str, last: bool, top: bool) -> None:
        name = h.names[n]
        tag = " (class)" if n < h.num_classes else ""
        lines.append(name if top else f"{prefix}{'`-- ' if last else '|-- '}{name}{tag}")
        kids = [("node", k) for k in children.get(n, [])] + [("held", x) for x in held_under.get(name, [])]
        sub = "" if top else prefix + ("    " if last else "|   ")
        for j, (kind, k) in enumerate(kids):
            end = j == len(kids) - 1
            if kind == "node":
                walk(k, sub, end, False)
            else:
                lines.append(f"{sub}{'`-- ' if end else '|-- '}{k} (held out: unknown, no proxy)")

    walk(h.root, "", True, True)
    return "\n".join(lines)


def levels_text(h: HierarchyTree) -> str:
    """The levels the mining reads (level 0: the classes; the root at level L - 1), with their nodes."""
    out = [f"{h.depth} levels (H{h.depth}), {h.num_classes} known classes, {len(h.held_out)} held out"]
    for lvl in range(h.depth):
        names = [h.names[i] for i in range(h.num_nodes) if int(h.level[i]) == lvl and h.names[i] != "ignored"]
        what = "classes (leaf proxies)" if lvl == 0 else ("root" if lvl == h.depth - 1 else "inner nodes (centroids)")
        shown = ", ".join(names[:12]) + (f", ... ({len(names)} in all)" if len(names) > 12 else "")
        out.append(f"  level {lvl}: {what}: {shown}")
    return "\n".join(out)


def tree_layout(h: HierarchyTree) -> dict[int, tuple[float, float]]:
    """Node -> (x, y): leaves evenly spaced in tree order, parents at their children's mean; y: level."""
    children: dict[int, list[int]] = {}
    for i, p in enumerate(h.parent):
        if p >= 0:
            children.setdefault(p, []).append(i)
    pos: dict[int, tuple[float, float]] = {}
    counter = [0]

    def place(n: int) -> float:
        kids = children.get(n, [])
        if not kids:
            x = float(counter[0])
            counter[0] += 1
        else:
            xs = [place(k) for k in kids]
            x = sum(xs) / len(xs)
        pos[n] = (x, float(h.level[n]))
        return x

    place(h.root)
    return pos


def draw_tree(h: HierarchyTree, out, title: str = "") -> None:
    """A picture of the tree (PNG or any format matplotlib writes): one row per level."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pos = tree_layout(h)
    width = max(6.0, 0.45 * len([i for i in pos if int(h.level[i]) == 0]) + 2)
    fig, ax = plt.subplots(figsize=(width, 1.4 * h.depth + 1.5))
    for i, p in enumerate(h.parent):
        if p >= 0:
            (x0, y0), (x1, y1) = pos[i], pos[p]
            ax.plot([x0, x1], [y0, y1], color="0.6", lw=1, zorder=1)
    for i, (x, y) in pos.items():
        colour = "tab:blue" if h.under(i, "object") else ("tab:green" if h.under(i, "background") else "0.5")
        ax.scatter([x], [y], s=90, color=colour, zorder=2, edgecolors="k", linewidths=0.5)
        ax.annotate(h.names[i], (x, y), textcoords="offset points", xytext=(0, -10 if y == 0 else 8),
                    ha="right" if y == 0 else "center", va="top" if y == 0 else "bottom", fontsize=7,
                    rotation=60 if y == 0 else 0)
    ax.set_yticks(range(h.depth))
    ax.set_yticklabels([f"level {lvl}" for lvl in range(h.depth)])
    ax.set_xticks([])
    ax.set_ylim(-1.6, h.depth - 0.4)
    ax.set_title(title or f"{h.depth} levels, {h.num_classes} classes (blue: object, green: background)")
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
