"""Dataset metadata from category lists (no torch): detectron2's panoptic conventions
(:func:`panoptic_metadata`) and an open-world dataset's, its hierarchy checked
(:func:`openworld_metadata`). ``hyp2former.data`` registers datasets with them."""

from __future__ import annotations

import difflib
import os
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path

from .categories import (
    UNKNOWN_CATEGORY,
    UNKNOWN_COLOR,
    OpenWorldSpecError,
    is_unknown_category,
    resolve_unknown,
    with_held_out,
)
from .hierarchy import HierarchyError, HierarchyTree, hierarchy_path, parse_hierarchy

__all__ = ["openworld_metadata", "panoptic_metadata"]


def panoptic_metadata(categories: list[dict], unknown: dict | None = None) -> dict:
    """Metadata for a list of COCO panoptic categories (``id``, ``name``, ``isthing``, ``color``).

    ``unknown`` (same fields) adds the open-set ``unknown`` thing class at contiguous id
    ``K + 1``. The returned dict follows detectron2's panoptic conventions (``thing_*`` and
    ``stuff_*`` maps into one contiguous space; ``stuff_classes`` lists every class by
    contiguous id) plus ``known_classes`` (all known), ``thing_ids`` (contiguous) and the
    ``unknown_*`` keys.
    """
    known = [c for c in categories if unknown is None or c["id"] != unknown["id"]]
    ids = [c["id"] for c in known]
    if len(set(ids)) != len(ids):
        raise ValueError(f"duplicate category ids in {ids}")
    thing_map = {c["id"]: i for i, c in enumerate(known) if c["isthing"]}
    stuff_map = {c["id"]: i for i, c in enumerate(known) if not c["isthing"]}
    names = [c["name"] for c in known]
    colors = [tuple(c.get("color", (128, 128, 128))) for c in known]
    meta = {
        "known_classes": names,
        "thing_ids": sorted(thing_map.values()),
        "thing_dataset_id_to_contiguous_id": thing_map,
        "stuff_dataset_id_to_contiguous_id": stuff_map,
        # detectron2's Visualizer indexes both lists by contiguous id.
        "thing_classes": list(names),
        "thing_colors": list(colors),
        "stuff_classes": list(names),
        "stuff_colors": list(colors),
        "label_divisor": 1000,
        "ignore_label": 255,
    }
    if unknown is not None:
        k = len(known)
        meta.update(
            {
                "unknown_dataset_id": unknown["id"],
                "unknown_contiguous_id": k + 1,
                "unknown_color": tuple(unknown.get("color", UNKNOWN_COLOR)),
            }
        )
        # Slot K is the model's no-object index; slot K+1 is `unknown`.
        for lst, val in (("thing_classes", "unknown"), ("stuff_classes", "unknown")):
            meta[lst] = meta[lst] + ["no-object", val]
        for lst in ("thing_colors", "stuff_colors"):
            meta[lst] = meta[lst] + [(0, 0, 0), meta["unknown_color"]]
    return meta


@lru_cache(maxsize=64)
def _checked_hierarchy(path: str, names: tuple[str, ...], things: tuple[str, ...]) -> HierarchyTree:
    return parse_hierarchy(path, list(names), list(things))


def _unknown_of(cats: Sequence[dict], unknown_category: dict | None) -> dict | None:
    """The open-set unknown category: the thing category the categories name so (its id theirs),
    else the given (a stuff category of that name is refused by :func:`openworld_metadata`)."""
    if unknown_category is None:
        return None
    listed = [c for c in cats if is_unknown_category(c, unknown_category["name"])]
    return {**unknown_category, **listed[0]} if listed else unknown_category


def openworld_metadata(
    categories: Sequence[dict],
    hierarchy: str | os.PathLike,
    unknown_classes: Sequence[str] = (),
    unknown_category: dict | None = UNKNOWN_CATEGORY,
    name: str = "dataset",
    held_out: Sequence[dict] = (),
) -> dict:
    """Metadata of an open-world dataset, the hierarchy checked.

    Args:
        categories: every class (``id``, ``name``, ``isthing``, optional ``color``), known and
            held out, in the order that gives the known classes their contiguous ids; the
            ``unknown`` category itself may be listed (it is left out of the known ones).
        hierarchy: a YAML path or a packaged file name (``hyp2former/data/hierarchies``).
        unknown_classes: held-out thing class names (they get no proxy; their GT segments are
            ``unknown``).
        unknown_category: the one ``unknown`` thing category of the open-set JSONs
            (``None``: a closed-world dataset with no unknown slot); a category of that name in
            ``categories`` takes its place (its id is the data's).
        held_out: held-out categories the list may lack (a pre-split JSON's
            ``held_out_categories``): each is a held-out class, named or not in ``unknown_classes``;
            their ``kind`` (``within`` / ``outside``), when every one has it, is ``held_out_kinds``.

    Raises:
        OpenWorldSpecError: an unknown class is not a thing category, or a duplicate id.
        HierarchyError: the hierarchy breaks a rule (names the dataset, the file and the node).
    """
    cats = with_held_out(list(categories), held_out, f"dataset '{name}'")
    unknown_category = _unknown_of(cats, unknown_category)
    unknown_classes = list(unknown_classes) + [c["name"] for c in held_out if c["name"] not in unknown_classes]
    held_ids = resolve_unknown(cats, unknown_classes, f"dataset '{name}'") if unknown_classes else set()
    unk_id = unknown_category["id"] if unknown_category else None
    known = [c for c in cats if c["id"] not in held_ids and c["id"] != unk_id]
    if unk_id is not None and any(c["name"] == unknown_category["name"] for c in known):
        raise OpenWorldSpecError(f"dataset '{name}': a known category is named '{unknown_category['name']}', the "
                                 "name of the open-set unknown class; rename it")
    try:
        meta = panoptic_metadata(known, unknown=unknown_category)
    except ValueError as e:
        raise OpenWorldSpecError(f"dataset '{name}': {e}") from None
    path = str(hierarchy_path(hierarchy))
    things = tuple(c["name"] for c in known if c["isthing"])
    try:
        tree = _checked_hierarchy(path, tuple(meta["known_classes"]), things)
    except HierarchyError as e:
        raise HierarchyError(f"dataset '{name}': {e}") from None
    all_names = [c["name"] for c in cats]
    stray = sorted(set(tree.held_out) - set(all_names))
    if stray:
        near = {h: difflib.get_close_matches(h, all_names, n=1, cutoff=0.6) for h in stray}
        hint = "; ".join(f"'{h}' (closest category: '{n[0]}')" if n else f"'{h}'" for h, n in near.items())
        raise HierarchyError(f"dataset '{name}': {path}: held-out marker(s) {hint} name no category of the dataset; "
                             "a {held_out: NAME} marker names one of its held-out classes")
    clash = sorted(set(tree.held_out) & set(meta["known_classes"]))
    if clash:
        raise HierarchyError(f"dataset '{name}': {path}: held-out markers {clash} name known classes; a class is "
                             "either a leaf (known) or {held_out: name} (unknown), not both")
    meta["hierarchy"] = str(hierarchy) if not Path(hierarchy).is_file() else str(Path(hierarchy).resolve())
    meta["held_out_classes"] = {c["id"]: c["name"] for c in cats if c["id"] in held_ids}
    if held_out and all(c.get("kind") in ("within", "outside") for c in held_out):
        meta["held_out_kinds"] = {c["id"]: c["kind"] for c in held_out}
    return meta
