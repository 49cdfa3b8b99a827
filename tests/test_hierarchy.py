"""Hierarchy files: schema validation with errors naming the node, tensors, packaged files."""

import json

import pytest
import torch

from conftest import COCO_CATEGORIES
from hyp2former.hyperbolic import HierarchyError, hierarchy_path, load_hierarchy

CLASSES = ["cat", "dog", "car", "sky", "road"]
THINGS = ["cat", "dog", "car"]


def tree(obj=None, bg=None, extra=None):
    t = {"root": {"object": obj or {"animal": ["cat", "dog"], "vehicle": ["car"]},
                  "background": bg or {"scene": ["sky", "road"]}, "ignored": []}}
    if extra:
        t["root"].update(extra)
    return t


def test_tensors():
    h = load_hierarchy(tree(), CLASSES, THINGS)
    assert h.names[:5] == CLASSES and h.names[5] == "ignored" and h.names[-1] == "root"
    assert h.depth == 4
    lv = dict(zip(h.names, h.level.tolist()))
    assert lv == {"cat": 0, "dog": 0, "car": 0, "sky": 0, "road": 0, "ignored": 2, "animal": 1,
                  "vehicle": 1, "scene": 1, "object": 2, "background": 2, "root": 3}
    assert h.names[h.parent[h.index("cat")]] == "animal"
    anc = {h.names[j] for j in h.ancestors[h.index("dog")].nonzero().squeeze(1).tolist()}
    assert anc == {"dog", "animal", "object", "root"}
    assert {h.names[i] for i in h.object_mask.nonzero().squeeze(1).tolist()} == {
        "object", "animal", "vehicle", "cat", "dog", "car"}
    assert h.child_matrix[h.index("animal")].sum() == 2
    assert h.learnable.sum() == len(CLASSES) + 1


@pytest.mark.parametrize(
    "bad, match",
    [
        (tree(obj={"animal": ["cat", "dog"], "vehicle": ["car", "cat"]}), "cat.*duplicate"),
        (tree(obj={"animal": ["cat", "dog"], "vehicle": ["car", "horse"]}), "horse.*not a dataset class"),
        (tree(obj={"animal": ["cat"], "vehicle": ["car"]}), r"missing.*\['dog'\]"),
        (tree(bg={"scene": ["sky", "road", "car"]}), "car"),
        (tree(obj={"animal": ["cat", "dog", "road"], "vehicle": ["car"]}, bg={"scene": ["sky"]}),
         "road.*stuff class under 'object'"),
        (tree(obj={"animal": ["cat", "dog"], "vehicle": {"wheels": ["car"]}}), "animal/cat.*leaf at level 1"),
        (tree(extra={"unknown": []}), "exactly"),
        ({"root": {"object": {"animal": ["cat", "dog"], "vehicle": ["car"]},
                   "background": {"scene": ["sky", "road"]}, "ignored": ["x"]}}, "ignored"),
        (tree(obj={"animal": {"animal": ["cat", "dog"]}, "vehicle": {"v": ["car"]}}), "cycle"),
        ({"a": {}, "b": {}}, "exactly one top-level key"),
    ],
)
def test_bad_files_name_the_node(bad, match):
    with pytest.raises(HierarchyError, match=match):
        load_hierarchy(bad, CLASSES, THINGS)


def test_bad_yaml_file_names_the_file(tmp_path):
    p = tmp_path / "h.yaml"
    p.write_text("root:\n  object:\n    animal: [cat, dog, dog]\n  background:\n    s: [sky, road]\n  ignored: []\n")
    with pytest.raises(HierarchyError) as e:
        load_hierarchy(str(p), CLASSES + ["car"], THINGS)
    assert str(p) in str(e.value) and "root/object/animal/dog" in str(e.value)


def test_held_out_classes_are_recorded_but_not_nodes():
    t = tree(obj={"animal": ["cat", "dog", {"held_out": "bear"}], "vehicle": ["car"]})
    h = load_hierarchy(t, CLASSES, THINGS)
    assert h.held_out == {"bear": "animal"} and "bear" not in h.names


def _coco():
    cats = json.loads((COCO_CATEGORIES).read_text())
    return [c["name"] for c in cats], [c["name"] for c in cats if c["isthing"]]


def test_packaged_shapes_and_coco_files():
    from hyp2former.data.datasets.shapes_ow.register import shapes_ow_metadata

    m = shapes_ow_metadata()
    things = [m["known_classes"][i] for i in m["thing_ids"]]
    within = {m["held_out_classes"][i] for i, k in m["held_out_kinds"].items() if k == "within"}
    for name, depth, held in (("shapes_ow_h3.yaml", 3, set()), ("shapes_ow.yaml", 4, within),
                              ("shapes_ow_h5.yaml", 5, within)):
        h = load_hierarchy(name, m["known_classes"], things)
        assert h.depth == depth and h.num_classes == 28 and set(h.held_out) == held, name
    names, things = _coco()
    h = load_hierarchy("coco_panoptic_h4.yaml", names, things)
    assert h.depth == 4 and h.num_classes == 133
    unknown = hierarchy_path("../splits/coco_openworld_unknown.txt").read_text().split("\n")
    unknown = [u for u in unknown if u and not u.startswith("#")]
    assert len(unknown) == 16
    known = [n for n in names if n not in unknown]
    h = load_hierarchy("coco_openworld_h4.yaml", known, [t for t in things if t not in unknown])
    assert h.num_classes == 117 and set(h.held_out) == set(unknown)


@pytest.mark.parametrize("name, depth", [("cityscapes_h3.yaml", 3), ("cityscapes_h4.yaml", 4),
                                         ("cityscapes_h5.yaml", 5)])
def test_packaged_cityscapes_files(name, depth):
    from hyp2former_data.cityscapes import CITYSCAPES_CLASSES, CITYSCAPES_THINGS

    h = load_hierarchy(name, CITYSCAPES_CLASSES, CITYSCAPES_THINGS)
    assert h.depth == depth and h.num_classes == 19
    assert torch.equal(h.level[: h.num_classes], torch.zeros(19, dtype=torch.long))


def test_a_misspelt_held_out_marker_is_named_with_the_closest_category(tmp_path):
    """``{held_out: crosss}`` for the held-out class ``cross`` stops the registration, naming the
    marker and the category it was probably meant to be."""
    from hyp2former.data import openworld_metadata

    cats = [{"id": 1, "name": "apple", "isthing": 1}, {"id": 2, "name": "pear", "isthing": 1},
            {"id": 3, "name": "cross", "isthing": 1}, {"id": 4, "name": "table", "isthing": 0}]
    good, bad = tmp_path / "good.yaml", tmp_path / "bad.yaml"
    for path, marker in ((good, "cross"), (bad, "crosss")):
        path.write_text(f"root:\n  object: [apple, pear, {{held_out: {marker}}}]\n  background: [table]\n"
                        "  ignored: []\n")
    assert openworld_metadata(cats, good, ["cross"], name="fruit")["held_out_classes"] == {3: "cross"}
    with pytest.raises(HierarchyError) as e:
        openworld_metadata(cats, bad, ["cross"], name="fruit")
    assert "'crosss'" in str(e.value) and "closest category: 'cross'" in str(e.value) and "bad.yaml" in str(e.value)
