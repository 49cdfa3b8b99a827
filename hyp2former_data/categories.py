"""Category lists of a COCO-panoptic-format dataset: reading a JSON's lists, naming the unknown
(held-out) classes, reading a class-list file; the errors name the file and the closest names.

Data that comes already split names its held-out classes in a top-level ``held_out_categories``
list of its open JSON (``[{"id", "name"}, ...]``, optional ``supercategory`` and ``kind``), since
its ``categories`` no longer hold them (the segments of those classes are relabelled ``unknown``,
each with its class in ``original_category_id``). :func:`read_held_out` reads that list and
:func:`with_held_out` joins it to the categories, so a held-out class can be named everywhere a
category can."""

from __future__ import annotations

import difflib
import json
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

from hyp2former_eval.user_errors import UserInputError

__all__ = ["UNKNOWN_CATEGORY", "UNKNOWN_COLOR", "OpenWorldSpecError", "is_unknown_category", "read_class_list",
           "read_coco_json", "read_held_out", "resolve_unknown", "with_held_out"]

UNKNOWN_COLOR = (255, 0, 0)  # red, as in the paper's figures
# The open-set `unknown` thing category of real datasets (COCO open-world, Lost&Found): one id
# outside COCO's (1..200) and Cityscapes' (0..33) ranges.
UNKNOWN_CATEGORY = {"id": 201, "name": "unknown", "isthing": 1, "color": list(UNKNOWN_COLOR),
                    "supercategory": "unknown"}


class OpenWorldSpecError(UserInputError, ValueError):
    """An open-world split or registration cannot be made as asked (a class that is not in the
    dataset, a bad fraction)."""


def read_coco_json(path: str | os.PathLike, what: str, keys: Sequence[str] = ("images", "annotations", "categories")
                   ) -> dict:
    """A COCO-format JSON file with the list fields ``keys``, or :class:`OpenWorldSpecError` naming
    the file (``what``: how the user gave it, e.g. ``--train-json``)."""
    p = Path(path)
    if not p.is_file():
        raise OpenWorldSpecError(f"{what} {p} does not exist")
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise OpenWorldSpecError(f"{what} {p} is not valid JSON ({e})") from None
    for key in keys:
        if not isinstance(data, dict) or not isinstance(data.get(key), list):
            raise OpenWorldSpecError(f"{what} {p} has no '{key}' list: not a COCO panoptic JSON")
    return data


def read_class_list(p: Path) -> list[str]:
    """Class names of a list file: one per line, ``#`` comments."""
    return [ln.strip() for ln in p.read_text().splitlines() if ln.strip() and not ln.startswith("#")]


def read_held_out(data: dict, source: str) -> list[dict]:
    """The ``held_out_categories`` of a COCO panoptic JSON (``[]`` when it has none), each entry a
    thing category (``isthing`` 1) with an int ``id`` and a str ``name``; a malformed entry is an
    :class:`OpenWorldSpecError` naming ``source`` and the entry."""
    held = data.get("held_out_categories", []) if isinstance(data, dict) else []
    if not isinstance(held, list):
        raise OpenWorldSpecError(f"{source}: 'held_out_categories' is a list of {{id, name}} entries")
    out = []
    for i, c in enumerate(held):
        if not (isinstance(c, dict) and isinstance(c.get("id"), int) and isinstance(c.get("name"), str)):
            raise OpenWorldSpecError(f"{source}: held_out_categories[{i}] is {c!r}; each entry is "
                                     '{"id": <int, the class\'s original_category_id>, "name": <str>}')
        out.append({**c, "isthing": 1})
    return out


def is_unknown_category(category: dict, name: str = "unknown") -> bool:
    """Whether a ``categories`` entry is the open-set unknown category: a *thing* named ``name``
    (an open JSON lists it; it is no class of the hierarchy). A stuff category of that name is
    an ordinary class here, refused where the unknown category is declared
    (:func:`~.metadata.openworld_metadata`)."""
    return category["name"] == name and bool(category.get("isthing"))


def with_held_out(categories: Sequence[dict], held_out: Sequence[dict], source: str) -> list[dict]:
    """``categories`` followed by each held-out category they do not list (by id); a held-out id
    that the categories give another name is an :class:`OpenWorldSpecError` naming ``source``."""
    by_id = {c["id"]: c for c in categories}
    out = list(categories)
    for c in held_out:
        known = by_id.get(c["id"])
        if known is None:
            out.append(c)
            by_id[c["id"]] = c
        elif known["name"] != c["name"]:
            raise OpenWorldSpecError(f"{source}: held_out_categories names id {c['id']} '{c['name']}', its "
                                     f"categories '{known['name']}'; one id is one class")
    return out


def _close(name: str, names: Iterable[str]) -> str:
    near = difflib.get_close_matches(name, list(names), n=3, cutoff=0.6)
    return f" (closest: {', '.join(near)})" if near else ""


def resolve_unknown(categories: Sequence[dict], unknown: Sequence[str], source: str = "the categories") -> set[int]:
    """Category ids of the unknown class names; each must be a *thing* category of the list."""
    by_name = {c["name"]: c for c in categories}
    ids = set()
    for name in unknown:
        if name not in by_name:
            raise OpenWorldSpecError(f"unknown class '{name}' is not a category of {source}{_close(name, by_name)}")
        if not by_name[name].get("isthing"):
            raise OpenWorldSpecError(f"unknown class '{name}' is a stuff category of {source}: only things can be "
                                     "unknown instances")
        ids.add(by_name[name]["id"])
    if not ids:
        raise OpenWorldSpecError("no unknown classes given")
    return ids
