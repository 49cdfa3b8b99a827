"""Open-world splits of any COCO-panoptic-format dataset: the unknown classes, and the JSONs.

Two training-set rules (``TRAIN_RULES``):

* ``remove`` (the Hyp2Former paper's, and U3HS' / P2F's): every training image that holds any
  segment of an unknown class (crowd segments included) is left out; the categories are the
  known ones.
* ``void`` (EOPSN's): every training image is kept; the unknown classes' segments leave
  ``segments_info``, so their pixels are VOID (no target, no loss on them as a class).

Validation: ``val_open`` (images with >= 1 unknown segment; each relabelled to the one
``unknown`` thing category, its class kept in ``original_category_id``), ``val_closed`` (the other
images, known categories only) and, for protocols that score every image at once (EOPSN),
``val_all`` (all images, relabelled the same way). With ``tune_fraction`` a share of the
validation images (chosen by a seeded hash of the image id, so a split never depends on the
order of the file) becomes ``val_open_tune`` / ``val_closed_tune``, made for choosing settings,
and leaves the report splits. Data that comes already split makes its tuning splits the same way
from its own open (and closed) validation JSON (:func:`split_tune`): an image's part depends only on
the seed and its id, so both routes choose the same images.

Segment ids are never changed, so the dataset's own PNG folders serve every JSON. Output is
deterministic: images sorted by id, keys sorted when written.
"""

from __future__ import annotations

import hashlib
from collections import Counter

from .categories import UNKNOWN_CATEGORY, OpenWorldSpecError

__all__ = ["TRAIN_RULES", "instance_counts", "least_frequent", "split_train", "split_tune", "split_val"]

TRAIN_RULES = {
    "remove": "training images with any unknown-class segment are left out (Hyp2Former paper)",
    "void": "every training image is kept; unknown-class segments become VOID (EOPSN)",
}


def instance_counts(data: dict) -> Counter:
    """Segments per category id over ``data``'s annotations (crowd segments counted once each)."""
    return Counter(s["category_id"] for a in data["annotations"] for s in a["segments_info"])


def least_frequent(data: dict, fraction: float) -> list[str]:
    """The ``round(fraction * T)`` thing classes with the fewest instances in ``data`` (T: thing
    classes of its categories). Ties: the lower category id first. Returns names, rarest first."""
    if not 0 < fraction < 1:
        raise OpenWorldSpecError(f"--least-frequent takes a fraction in (0, 1), got {fraction}")
    counts = instance_counts(data)
    things = [c for c in data["categories"] if c.get("isthing")]
    n = round(fraction * len(things))
    if n < 1:
        raise OpenWorldSpecError(f"{fraction} of {len(things)} thing classes rounds to no class")
    ranked = sorted(things, key=lambda c: (counts.get(c["id"], 0), c["id"]))
    return [c["name"] for c in ranked[:n]]


def _pack(data: dict, anns: list[dict], cats: list[dict], description: str) -> dict:
    images = {img["id"]: img for img in data["images"]}
    return {
        "info": {"description": description},
        "licenses": data.get("licenses", []),
        "images": [images[a["image_id"]] for a in anns],
        "annotations": anns,
        "categories": cats,
    }


def _known_categories(data: dict, unknown_ids: set[int]) -> list[dict]:
    return sorted((c for c in data["categories"] if c["id"] not in unknown_ids), key=lambda c: c["id"])


def _has_unknown(ann: dict, unknown_ids: set[int]) -> bool:
    return any(s["category_id"] in unknown_ids for s in ann["segments_info"])


def _describe(description: str, what: str) -> str:
    return f"{description}, open-world {what} (Hyp2Former split)"


def split_train(data: dict, unknown_ids: set[int], rule: str = "remove", description: str = "panoptic") -> dict:
    """The training JSON of ``data`` under ``rule`` (``TRAIN_RULES``)."""
    if rule not in TRAIN_RULES:
        raise OpenWorldSpecError(f"unknown training rule {rule!r}; choose one of {sorted(TRAIN_RULES)}")
    anns = sorted(data["annotations"], key=lambda a: a["image_id"])
    if rule == "remove":
        kept = [a for a in anns if not _has_unknown(a, unknown_ids)]
    else:
        kept = [{**a, "segments_info": [s for s in a["segments_info"] if s["category_id"] not in unknown_ids]}
                for a in anns]
    return _pack(data, kept, _known_categories(data, unknown_ids), _describe(description, "train"))


def _tune_share(image_id, seed: int) -> float:
    digest = hashlib.sha256(f"{seed}:{image_id}".encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2**64


def split_tune(data: dict, tune_fraction: float, seed: int = 0, what: str = "the JSON") -> tuple[dict, dict]:
    """(report part, tuning part) of a validation JSON that is already split: the images whose
    seeded hash falls under ``tune_fraction`` form the tuning part (as in :func:`split_val`);
    every other top-level key (``held_out_categories``, ``categories``) is kept in both."""
    if not 0 < tune_fraction < 1:
        raise OpenWorldSpecError(f"--tune-fraction takes a fraction in (0, 1), got {tune_fraction}")
    anns = sorted(data["annotations"], key=lambda a: a["image_id"])
    tune = {a["image_id"] for a in anns if _tune_share(a["image_id"], seed) < tune_fraction}
    description = (data.get("info") or {}).get("description", "panoptic")
    parts = []
    for chosen, label in ((False, "report part"), (True, "tuning part")):
        kept = [a for a in anns if (a["image_id"] in tune) == chosen]
        if not kept:
            raise OpenWorldSpecError(f"the {label} of {what} is empty: {tune_fraction} of its {len(anns)} images "
                                     "gives it none; change --tune-fraction or --seed")
        extra = {k: v for k, v in data.items() if k not in ("info", "images", "annotations")}
        parts.append({**extra, **_pack(data, kept, data["categories"], f"{description}, {label} (Hyp2Former split)")})
    return parts[0], parts[1]


def split_val(data: dict, unknown_ids: set[int], description: str = "panoptic", with_all: bool = False,
              tune_fraction: float = 0.0, seed: int = 0) -> dict[str, dict]:
    """The validation JSONs of ``data``: ``val_open`` and ``val_closed`` (and ``val_all``,
    ``val_open_tune``, ``val_closed_tune`` as asked; module docstring)."""
    if not 0 <= tune_fraction < 1:
        raise OpenWorldSpecError(f"--tune-fraction takes a fraction in [0, 1), got {tune_fraction}")
    known = _known_categories(data, unknown_ids)

    def relabel(a: dict) -> dict:
        segs = [{**s, "original_category_id": s["category_id"], "category_id": UNKNOWN_CATEGORY["id"]}
                if s["category_id"] in unknown_ids else s for s in a["segments_info"]]
        return {**a, "segments_info": segs}

    anns = sorted(data["annotations"], key=lambda a: a["image_id"])
    tune = {a["image_id"] for a in anns if tune_fraction and _tune_share(a["image_id"], seed) < tune_fraction}
    opened = [relabel(a) for a in anns if _has_unknown(a, unknown_ids)]
    closed = [a for a in anns if not _has_unknown(a, unknown_ids)]
    out = {}
    if tune_fraction:
        out["val_open_tune"] = _pack(data, [a for a in opened if a["image_id"] in tune], known + [UNKNOWN_CATEGORY],
                                     _describe(description, "val tuning split (images with unknowns)"))
        out["val_closed_tune"] = _pack(data, [a for a in closed if a["image_id"] in tune], known,
                                       _describe(description, "val tuning split (known classes only)"))
        opened = [a for a in opened if a["image_id"] not in tune]
        closed = [a for a in closed if a["image_id"] not in tune]
    out["val_open"] = _pack(data, opened, known + [UNKNOWN_CATEGORY],
                            _describe(description, "val (images with unknowns)"))
    out["val_closed"] = _pack(data, closed, known, _describe(description, "val (known classes only)"))
    if with_all:
        out["val_all"] = _pack(data, [relabel(a) for a in anns if a["image_id"] not in tune],
                               known + [UNKNOWN_CATEGORY], _describe(description, "val (every image)"))
    for name, js in out.items():
        if tune_fraction and name.endswith("_tune") and not js["images"]:
            raise OpenWorldSpecError(f"{name} is empty: {tune_fraction} of the validation images holds none of "
                                     "its kind; raise --tune-fraction or choose another --seed")
    return out
