"""Draft, check and draw a class hierarchy file for a COCO-panoptic-format dataset.

    python tools/make_hierarchy.py --categories ANNOTATIONS.json [--unknown NAME ... | --unknown-list FILE]
        [--levels 3|4 | --tree TREE.yaml] --output H.yaml [--draw H.png]
    python tools/make_hierarchy.py --check H.yaml --categories ANNOTATIONS.json [--unknown ...] [--draw H.png]

``--categories``: any JSON with a COCO ``categories`` list (an annotation file, or the record
that ``tools/make_openworld_split.py`` writes), naming every class, known and unknown; for data
that comes already split, its open JSON, whose ``held_out_categories`` names the held-out classes
(they are unknown classes then, given ``--unknown`` or not). Its ``unknown`` category, if any, is
the open-set class and gets no place in the tree. The
draft puts things under ``object`` and stuff under ``background`` (``isthing``); ``--levels 4``
(default) groups them by ``supercategory``, ``--levels 3`` does not. ``--tree`` starts from your
own tree instead (the hierarchy format, or ``{parents: {node: parent}}``). Unknown classes become
``{held_out: name}`` markers. The result is checked against the categories as training will
check it (docs/CUSTOM_DATASET.md, "The hierarchy file", has the rules) and printed as a tree with
the levels the mining uses; ``--draw`` writes a picture. A broken rule is one ``error:`` line
naming the file and the node, exit status 2; nothing is written then.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import yaml

from hyp2former_eval.command import command_parser, run_command

from .hierarchy import HierarchyError


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python tools/make_hierarchy.py", __doc__)
    ap.add_argument("--categories", required=True, help="a JSON with the COCO 'categories' list (every class)")
    unk = ap.add_mutually_exclusive_group()
    unk.add_argument("--unknown", nargs="+", default=[], metavar="NAME", help="unknown (held-out) thing classes")
    unk.add_argument("--unknown-list", metavar="FILE", help="one unknown class per line")
    src = ap.add_mutually_exclusive_group()
    src.add_argument("--levels", type=int, default=4, help="draft depth: 4 (supercategory groups) or 3")
    src.add_argument("--tree", help="your own tree (YAML or JSON) to complete and check")
    src.add_argument("--check", help="an existing hierarchy file: check and show it, write nothing")
    ap.add_argument("--output", help="where to write the hierarchy file (not with --check)")
    ap.add_argument("--draw", help="also draw the tree into this image file")
    return ap


def _read_tree(path: Path):
    if not path.is_file():
        raise HierarchyError(f"{path}: the tree file does not exist")
    try:
        text = path.read_text()
        return json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (ValueError, yaml.YAMLError) as e:
        raise HierarchyError(f"{path}: cannot parse it ({e})") from None


def run(args: argparse.Namespace):
    from .categories import (
        UNKNOWN_CATEGORY,
        is_unknown_category,
        read_class_list,
        read_coco_json,
        read_held_out,
        resolve_unknown,
        with_held_out,
    )
    from .hierarchy import parse_hierarchy
    from .hierarchy_tools import draft_from_categories, dump_tree, mark_held_out, normalize_tree
    from .metadata import openworld_metadata

    cpath = Path(args.categories)
    data = read_coco_json(cpath, "--categories", ("categories",))
    held = read_held_out(data, f"--categories {cpath}")
    # the open-set `unknown` category of an open JSON is no class of the tree
    cats = [c for c in data["categories"] if not is_unknown_category(c, UNKNOWN_CATEGORY["name"])]
    every = with_held_out(cats, held, str(cpath))  # the held-out classes can be named too
    unknown = read_class_list(Path(args.unknown_list)) if args.unknown_list else list(args.unknown)
    unknown += [c["name"] for c in held if c["name"] not in unknown]
    if unknown:
        resolve_unknown(every, unknown, str(cpath))
    if args.check:
        target, text = Path(args.check), None
    else:
        if args.tree:
            tree = mark_held_out(normalize_tree(_read_tree(Path(args.tree)), args.tree), unknown)
            header = f"Completed by tools/make_hierarchy.py from {args.tree}."
        else:
            tree = draft_from_categories(every, unknown, args.levels)
            header = (f"Drafted by tools/make_hierarchy.py from the categories of {cpath.name} "
                      f"({args.levels} levels{', supercategory groups' if args.levels == 4 else ''}).")
        text = dump_tree(tree, header + "\nEdit freely; check again with: python tools/make_hierarchy.py --check FILE "
                         "--categories ...")
        target = Path(args.output)
        staged = target.with_name(target.name + ".checking")
        staged.parent.mkdir(parents=True, exist_ok=True)
        staged.write_text(text)
    try:
        check_path = target if args.check else staged
        meta = openworld_metadata(cats, str(check_path), unknown, name=cpath.name, held_out=held)
        known = meta["known_classes"]
        h = parse_hierarchy(str(check_path), known, [known[i] for i in meta["thing_ids"]])
    finally:
        if not args.check:
            staged.unlink(missing_ok=True)
    if text is not None:
        target.write_text(text)
    return h, target


def _main(args: argparse.Namespace) -> int:
    from .categories import OpenWorldSpecError
    from .hierarchy_tools import draw_tree, levels_text, render_text

    if not args.check and not args.output:
        parser().error("--output is required (unless --check)")
    try:
        h, target = run(args)
    except (HierarchyError, OpenWorldSpecError) as e:
        print(f"error: {e}".replace(".checking", ""), file=sys.stderr)
        return 2
    print(render_text(h))
    print(levels_text(h))
    if args.draw:
        draw_tree(h, args.draw)
        print(f"drawing -> {args.draw}")
    print(f"{'checked' if args.check else 'wrote'} {target}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python tools/make_hierarchy.py``: the exit status (bad input: one ``error:`` line, status 2)."""
    return run_command(parser(), _main, argv)
