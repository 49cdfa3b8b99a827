"""shapes_ow v2: every design rule of the generator's docstring, asserted."""

from __future__ import annotations

import hashlib
import json
from collections import Counter

import numpy as np
import pytest
import yaml
from detectron2.data import DatasetCatalog

from conftest import TINY_PREFIX
from hyp2former.data.datasets.shapes_ow.backgrounds import warped_voronoi
from hyp2former.data.datasets.shapes_ow.generator import (
    DISTINCTNESS_BOUND,
    GENERATOR_VERSION,
    OPEN_SPLITS,
    SPLITS,
    ShapesOWSpec,
    _render,
    best_aligned_iou,
    draw_shape,
    load_categories,
)
from hyp2former.hyperbolic.hierarchy import hierarchy_path

CATS = load_categories()
SAMPLE = ShapesOWSpec(num_images=tuple((s, 40) for s in SPLITS))  # the zoo's spec, 40 images a split


@pytest.fixture(scope="module")
def rendered() -> dict[str, list[tuple[np.ndarray, np.ndarray, list[dict]]]]:
    return {split: [_render(SAMPLE, split, i, CATS) for i in range(SAMPLE.count(split))] for split in SPLITS}


def _families() -> dict[str, list[str]]:
    fam: dict[str, list[str]] = {}
    for c in CATS["things"]:
        fam.setdefault(c["supercategory"], []).append(c["name"])
    return fam


def test_version_and_taxonomy_sizes():
    assert GENERATOR_VERSION == 2
    fam = _families()
    assert len(fam) >= 5 and all(len(v) >= 4 for v in fam.values()), fam
    groups = Counter(c["supercategory"] for c in CATS["stuff"])
    assert len(groups) >= 2 and all(n >= 2 for n in groups.values()), groups
    assert any(c.get("clutter") for c in CATS["stuff"])
    within = [c for c in CATS["held_out"] if c["kind"] == "within"]
    outside = [c for c in CATS["held_out"] if c["kind"] == "outside"]
    assert sorted(c["supercategory"] for c in within) == sorted(fam), "one held-out class per family"
    assert outside and all(c["supercategory"] not in fam for c in outside)
    ids = [c["id"] for c in CATS["things"] + CATS["held_out"] + CATS["stuff"]] + [CATS["unknown"]["id"]]
    assert len(ids) == len(set(ids))


def _walk(node, path=()):
    """(path, children) of every inner node of a parsed hierarchy file."""
    if isinstance(node, dict):
        yield path, list(node)
        for k, v in node.items():
            yield from _walk(v, path + (k,))
    elif isinstance(node, list):
        leaves = [x for x in node if not isinstance(x, dict)]
        if path[-1] != "ignored":
            yield path, leaves


@pytest.mark.parametrize("name, depth", [("shapes_ow_h3.yaml", 3), ("shapes_ow.yaml", 4), ("shapes_ow_h5.yaml", 5)])
def test_hierarchy_variants_share_the_classes_and_no_node_has_one_child(name, depth):
    tree = yaml.safe_load(hierarchy_path(name).read_text())
    leaves = []

    def collect(node):
        if isinstance(node, dict):
            for v in node.values():
                collect(v)
        else:
            leaves.extend(x for x in node if not isinstance(x, dict))

    collect(tree)
    assert sorted(leaves) == sorted(c["name"] for c in CATS["things"] + CATS["stuff"])
    for path, children in _walk(tree["root"], ("root",)):
        assert len(children) >= 2, f"{name}: {'/'.join(path)} has {len(children)} child(ren)"
    if depth == 4:  # H4's families are exactly the categories' supercategories
        assert {k: sorted(v) for k, v in _families().items()} == {
            k: sorted(x for x in v if not isinstance(x, dict)) for k, v in tree["root"]["object"].items()}


def test_within_family_unknowns_are_distinct_from_every_known_sibling():
    fam = _families()
    worst = {}
    for c in CATS["held_out"]:
        if c["kind"] != "within":
            continue
        ious = {k: best_aligned_iou(c["name"], k) for k in fam[c["supercategory"]]}
        worst[c["name"]] = max(ious.values())
        assert worst[c["name"]] <= DISTINCTNESS_BOUND, (c["name"], ious)
    assert len(worst) == len(fam)


def test_out_of_taxonomy_unknowns_are_distinct_from_every_known_class():
    for c in CATS["held_out"]:
        if c["kind"] != "outside":
            continue
        ious = {k["name"]: best_aligned_iou(c["name"], k["name"]) for k in CATS["things"]}
        assert max(ious.values()) <= DISTINCTNESS_BOUND, (c["name"], sorted(ious.items(), key=lambda t: -t[1])[:3])


def test_best_aligned_iou_finds_a_rotated_copy_and_separates_different_shapes():
    assert best_aligned_iou("square", "square") > 0.97
    assert best_aligned_iou("triangle", "triangle") > 0.97
    assert best_aligned_iou("plus", "ring") < 0.6
    # The bars of a block shape are filled on their own (fillPoly would XOR their overlap).
    m = draw_shape(64, "plus", 32, 32, 20, 0.0)
    assert m[32, 32] and m.sum() > 0.5 * 40 * 40 * 0.56


def _clutter_ids():
    return {c["id"] for c in CATS["stuff"] if c.get("clutter")}


def test_clutter_and_several_stuff_regions_in_every_split(rendered):
    clutter = _clutter_ids()
    region_ids = {c["id"] for c in CATS["stuff"]} - clutter
    for split, images in rendered.items():
        with_clutter = sum(any(s["category_id"] in clutter for s in infos) for _, _, infos in images)
        regions = [sum(s["category_id"] in region_ids for s in infos) for _, _, infos in images]
        assert with_clutter >= 0.6 * len(images), split
        assert np.mean(regions) >= 1.5, split
        # Clutter is an evaluated segment, never VOID: its pixels carry its segment id.
        for _, ids, infos in images:
            for s in infos:
                if s["category_id"] in clutter:
                    assert (ids == s["id"]).sum() == s["area"] > 0


def _border_length(labels: np.ndarray) -> int:
    return int((np.diff(labels, axis=0) != 0).sum() + (np.diff(labels, axis=1) != 0).sum())


def test_stuff_borders_are_irregular():
    """The region borders wander off the straight Voronoi borders of the same cells: pixels
    relabelled per pixel of straight border (the mean displacement of the border, in px)."""
    shifts = []
    for i in range(30):
        warped = warped_voronoi(128, 3, np.random.default_rng(i))
        straight = warped_voronoi(128, 3, np.random.default_rng(i), warp=False)
        shifts.append((warped != straight).sum() / max(_border_length(straight), 1))
    assert np.median(shifts) > 2.0


def test_appearance_varies_within_a_stuff_class(rendered):
    """The same stuff class gets other colours in other images."""
    means: dict[int, list[np.ndarray]] = {}
    for image, ids, infos in rendered["train"]:
        for s in infos:
            if s["category_id"] > 40:
                means.setdefault(s["category_id"], []).append(image[ids == s["id"]].mean(0))
    spread = [np.std(np.stack(v), 0).mean() for v in means.values() if len(v) >= 5]
    assert spread and min(spread) > 20


def test_held_out_classes_only_in_the_open_splits(rendered):
    held = {c["id"] for c in CATS["held_out"]}
    for split, images in rendered.items():
        used = {s["category_id"] for _, _, infos in images for s in infos}
        if split in OPEN_SPLITS:
            assert used & held and all(any(s["category_id"] in held for s in infos) for _, _, infos in images)
            kinds = Counter(c["kind"] for c in CATS["held_out"] for _, _, infos in images
                            for s in infos if s["category_id"] == c["id"])
            assert kinds["within"] > 0 and kinds["outside"] > 0, (split, kinds)
        else:
            assert not used & held, split


def test_splits_are_disjoint_streams(rendered):
    digests = {split: {hashlib.sha256(img.tobytes()).hexdigest() for img, _, _ in images}
               for split, images in rendered.items()}
    for a in SPLITS:
        for b in SPLITS:
            if a < b:
                assert not digests[a] & digests[b], (a, b)


def test_generated_open_split_json_records_kind_and_original_class(tiny_root):
    DatasetCatalog.get(f"{TINY_PREFIX}_val_open_tune")  # generates the tiny copy
    data = json.loads((tiny_root / "annotations" / "panoptic_val_open_tune.json").read_text())
    held = {c["id"]: c["kind"] for c in CATS["held_out"]}
    unk = [s for a in data["annotations"] for s in a["segments_info"] if s["category_id"] == CATS["unknown"]["id"]]
    assert unk and all(held[s["original_category_id"]] == s["unknown_kind"] for s in unk)
    assert any(c["name"] == "unknown" for c in data["categories"])
