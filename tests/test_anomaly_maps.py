"""The dense anomaly maps (``MINING.ANOMALY_MAP``: ``hierarchy``, ``rba``, ``max_softmax``,
``max_logit`` beside ``dense``): each equals its definition (docs/METHOD.md) computed here
independently in NumPy, stays in [0, 1], and the exported post-processing's fixed-shape form
(traced for every map, ONNX for every map: here, and ``hierarchy`` in ``tests/test_export.py``)
gives the eager model's map; the default map is the one the recorded tuning chose."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from detectron2.modeling import build_model
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import tiny_cfg
from hyp2former.export.exporter import _post_args, trace_postprocess
from hyp2former.export.modules import ExportableNetwork, ExportablePostprocess
from hyp2former.modeling.postprocess import PostProcessor, QuerySelection
from hyp2former.modeling.postprocess.anomaly import (
    ANOMALY_MAPS,
    DENSE_MAPS,
    class_scores,
    dense_map,
    low_resolution_map,
)
from hyp2former_runtime.backends import size_carrier

K = 3  # known classes; no-object is logit K


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


def _softmax(x: np.ndarray, axis: int) -> np.ndarray:
    e = np.exp(x - x.max(axis=axis, keepdims=True))
    return e / e.sum(axis=axis, keepdims=True)


def _reference(kind: str, cls: np.ndarray, masks: np.ndarray, candidate: np.ndarray, s: np.ndarray) -> np.ndarray:
    """The maps' definitions, pixel by pixel (float64)."""
    p = _softmax(cls, 1)  # [Q, K+1]
    sig = _sigmoid(masks)  # [Q, h, w]
    q, h, w = masks.shape
    out = np.zeros((h, w))
    for y in range(h):
        for x in range(w):
            m = sig[:, y, x]
            sem = np.array([sum(p[i, k] * m[i] for i in range(q)) for k in range(K)])  # Mask2Former's l_k(x)
            if kind == "rba":
                out[y, x] = np.exp(-np.tanh(sem).sum())  # exp(RbA), RbA = -sum_k tanh(l_k)
            elif kind == "max_softmax":
                out[y, x] = 1.0 - _softmax(sem, 0).max()
            elif kind == "max_logit":
                out[y, x] = np.exp(-sem.max())
            elif kind == "hierarchy":
                share = (1.0 - p[:, K]) * m
                evidence = np.where(candidate, 1.0 - np.exp(-np.maximum(s, 0.0)), 0.0)
                out[y, x] = (share * evidence).sum() / (share.sum() + 1e-6)
            else:  # dense: the best candidate's objectness x mask probability
                obj = 1.0 - p[:, K]
                out[y, x] = max([obj[i] * m[i] for i in range(q) if candidate[i]], default=0.0)
    return out


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), q=st.integers(1, 7), kind=st.sampled_from(DENSE_MAPS))
def test_each_map_is_its_definition(seed, q, kind):
    rng = np.random.default_rng(seed)
    cls = rng.normal(0, 3, (q, K + 1))
    masks = rng.normal(0, 4, (q, 3, 5))
    candidate = rng.random(q) < 0.6
    s = rng.normal(1, 2, q)  # the mining score can be negative: u = 0 there
    obj = torch.tensor(1.0 - _softmax(cls, 1)[:, K], dtype=torch.float32)
    unknown = QuerySelection(torch.tensor(candidate), torch.full((q,), K + 1), obj, rank=torch.tensor(s).float())
    got = low_resolution_map(kind, torch.tensor(cls).float(), torch.tensor(masks).float(), unknown)
    assert got.shape == (1, 3, 5) and got.dtype == torch.float32
    assert ((got >= 0) & (got <= 1)).all()
    np.testing.assert_allclose(got[0].numpy(), _reference(kind, cls, masks, candidate, s), rtol=1e-5, atol=1e-6)


def test_the_class_scores_are_mask2formers_semantic_inference():
    g = torch.Generator().manual_seed(0)
    cls, masks = torch.randn(6, K + 1, generator=g), torch.randn(6, 4, 4, generator=g)
    want = torch.einsum("qc,qhw->chw", cls.softmax(-1)[:, :-1], masks.sigmoid())
    assert torch.allclose(class_scores(cls, masks), want, atol=1e-6)


def test_the_hierarchy_map_leaves_no_pixel_at_zero_where_a_candidate_has_evidence():
    """Two queries: a confident known one over the left half and a candidate (``s = ln 2``:
    evidence 1/2) over the right half. Every pixel is > 0 (the candidate's mask probability is
    never 0), the right half near 1/2, the left half near 0; the ``dense`` map on the same
    queries reaches only where the candidate's mask does."""
    masks = torch.full((2, 2, 4), -8.0)
    masks[0, :, :2] = 8.0
    masks[1, :, 2:] = 8.0
    cls = torch.tensor([[6.0, 0.0, 0.0, -6.0], [0.0, 0.0, 0.0, -6.0]])
    unknown = QuerySelection(torch.tensor([False, True]), torch.full((2,), K + 1), torch.ones(2),
                             rank=torch.tensor([5.0, float(np.log(2.0))]))
    h = low_resolution_map("hierarchy", cls, masks, unknown)[0]
    assert (h > 0).all()
    assert torch.allclose(h[:, 2:], torch.full((2, 2), 0.5), atol=1e-3) and (h[:, :2] < 1e-3).all()
    d = low_resolution_map("dense", cls, masks, unknown)[0]
    assert (d[:, :2] < 1e-3).all() and (d[:, 2:] > 0.99).all()


def test_rba_ranks_the_pixel_no_class_claims_highest():
    """RbA's reading: a pixel every query rejects (all masks off) scores above one a class claims."""
    cls = torch.tensor([[5.0, 0.0, 0.0, 0.0], [0.0, 5.0, 0.0, 0.0]])
    masks = torch.full((2, 1, 3), -8.0)
    masks[0, 0, 0] = 8.0
    masks[1, 0, 1] = 8.0
    for kind in ("rba", "max_logit", "max_softmax"):
        m = low_resolution_map(kind, cls, masks, None)[0, 0]
        assert m[2] > m[0] and m[2] > m[1], kind


def test_the_maps_are_checked_at_build_time():
    from hyp2former.config_check import RULES

    rule = RULES["MODEL.HYP2FORMER.MINING.ANOMALY_MAP"]  # the config's choices are the maps, in order
    assert rule.allowed == "one of " + ", ".join(repr(m) for m in ANOMALY_MAPS) and not rule.ok("heat")
    with pytest.raises(ValueError, match="needs MODEL.HYP2FORMER.MINING.MODE hierarchy"):
        PostProcessor(num_classes=K, thing_ids=[0], unknown_id=K + 1, anomaly_map="hierarchy")
    for kind in ("rba", "max_softmax", "max_logit"):  # no unknown class needed
        assert PostProcessor(num_classes=K, thing_ids=[0], anomaly_map=kind).anomaly_map_kind == kind


@pytest.fixture(scope="module")
def hierarchy_model(tiny_root):
    torch.manual_seed(0)
    cfg = tiny_cfg(["MODEL.HYP2FORMER.MINING.MODE", "hierarchy", "MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD", "0.3",
                    "MODEL.HYP2FORMER.MINING.ANOMALY_MAP", "hierarchy"], base="configs/shapes_ow/hyp2former_mnv2.yaml")
    return build_model(cfg).eval()


def _network_outputs(model) -> tuple:
    """The exported network's outputs on a 64 x 64 input (to trace at) and a 96 x 64 one (to run
    at), and the latter's query-proxy distances."""
    net = ExportableNetwork(model)
    with torch.no_grad():
        outs_trace = net(torch.randn(1, 3, 64, 64, generator=torch.Generator().manual_seed(1)))
        outs = net(torch.randn(1, 3, 96, 64, generator=torch.Generator().manual_seed(2)))
    return outs_trace, outs, model.hyperbolic.distances(outs[2], outs[3])


def test_every_dense_map_is_the_same_in_the_traced_post_processing(hierarchy_model):
    """For each map: the eager pipeline's ``anomaly_map`` (through ``forward``, at an output size
    other than the input's) equals the traced fixed-shape graph's last output, traced at one size
    and run at another; and the maps differ from each other."""
    model = hierarchy_model
    outs_trace, outs, distances = _network_outputs(model)
    maps = {}
    try:
        for kind in DENSE_MAPS:
            model.postprocess.anomaly_map_kind = kind
            post = ExportablePostprocess(model)
            assert post.output_names[-1] == "anomaly"
            traced = trace_postprocess(post, outs_trace, (64, 64))
            with torch.no_grad():
                got = traced(*_post_args(outs, (90, 60), (120, 80), size=size_carrier))[-1]
                (res,) = model.postprocess(outs[0], outs[1], distances, (96, 64), [(90, 60)], [(120, 80)])
            eager = res["anomaly_map"]
            assert eager.shape == (120, 80) and ((eager >= 0) & (eager <= 1)).all()
            assert (got - eager).abs().max() < 1e-5, kind
            maps[kind] = eager
    finally:
        model.postprocess.anomaly_map_kind = "hierarchy"
    for a in DENSE_MAPS:
        for b in DENSE_MAPS:
            assert a == b or not torch.allclose(maps[a], maps[b]), (a, b)
    padded = dense_map("rba", outs[0][0], outs[1][0], None, (96, 64), (90, 60), (120, 80))
    assert torch.equal(padded, maps["rba"])  # (the map of a model without the mining: the same function)


def test_the_default_map_is_the_one_the_recorded_script_chose_on_the_tuning_split():
    import json

    from conftest import REPO
    from hyp2former.experiments import anomaly_maps, defaults

    record = json.loads((REPO / defaults.ANOMALY_MAP_RECORD).read_text())
    tried = record["tried"]
    assert tried["dataset"] == defaults.TUNING_SPLIT and tried["model"] == defaults.HYP2FORMER
    assert record["rule_key"] == defaults.ANOMALY_MAP_RULE_KEY and record["rule"] == defaults.ANOMALY_MAP_RULE
    assert set(tried["maps"]) == set(DENSE_MAPS)  # every dense map was tried
    assert record["chosen"] == anomaly_maps.choose(tried) == defaults.ANOMALY_MAP


def test_compare_anomaly_maps_pairs_every_map_with_rba_and_refuses_to_choose_on_a_report_split(tiny_root, tmp_path):
    """The command on a trained run folder (the tiny model): each map's metrics with intervals,
    RbA first and unpaired, the others paired against it; the table; ``--choose`` on the tuning
    split records the choice; on a report split it stops with one line, exit 2."""
    import json

    import hyp2former
    from conftest import REPO, TINY_PREFIX, tiny_opts
    from hyp2former.experiments import anomaly_maps_cli

    cfg = hyp2former.load_config(str(REPO / "configs/shapes_ow/hyp2former_mnv2.yaml"),
                                 tiny_opts() + ["MODEL.HYP2FORMER.EMBED_HEAD.DIM", "8"])
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text(cfg.dump())
    torch.manual_seed(0)
    torch.save({"model": build_model(cfg).state_dict()}, run / "model_final.pth")
    out, record = tmp_path / "out", tmp_path / "choice.json"
    assert anomaly_maps_cli.main(["--model", str(run), "--dataset", f"{TINY_PREFIX}_val_open_tune", "--resamples",
                                  "20", "--output", str(out), "--choose", "--record", str(record)]) == 0
    (result,) = json.loads((out / "anomaly_maps.json").read_text())
    assert list(result["maps"]) == ["rba", "dense", "hierarchy", "max_softmax", "max_logit"]
    assert result["mode"] == "hierarchy" and result["reference"] == "rba"
    for kind, row in result["maps"].items():
        auprc = row["pixel/AUPRC"]
        assert auprc["low"] <= auprc["value"] <= auprc["high"]
        assert ("difference" in auprc) == (kind != "rba")
        if kind != "rba":
            want = auprc["value"] - result["maps"]["rba"]["pixel/AUPRC"]["value"]
            assert auprc["difference"]["difference"] == pytest.approx(want)
    assert 0 <= result["anomaly_pixels_at_zero"]["dense"] <= 100
    table = (out / "anomaly_maps.md").read_text()
    assert "| `hierarchy` |" in table and "| − `rba` |" in table
    chosen = json.loads(record.read_text())
    assert chosen["chosen"] == max(result["maps"], key=lambda k: result["maps"][k]["pixel/AUPRC"]["value"])
    with pytest.raises(SystemExit, match="report split") as stop:
        anomaly_maps_cli.main(["--model", str(run), "--choose", "--dataset", "shapes_ow_val_open",
                               "--output", str(tmp_path / "no")])
    assert stop.value.code == 2 and not (tmp_path / "no").exists()


@pytest.mark.parametrize("kind", ["dense", "rba", "max_softmax", "max_logit"])
def test_the_maps_are_exported_to_onnx_and_equal_the_eager_map(hierarchy_model, tmp_path, kind):
    """The post-processing graph alone (the network's graph does not depend on the map), exported
    by the exporter's own ONNX step (dynamic mask sizes) and run in ONNX Runtime at another size:
    its ``anomaly`` output equals the eager pipeline's map. (``hierarchy``, the default map, goes
    through the whole export and the runtime in ``tests/test_export.py``.)"""
    ort = pytest.importorskip("onnxruntime")
    from hyp2former.export.exporter import onnx_postprocess

    model = hierarchy_model
    outs_trace, outs, distances = _network_outputs(model)
    model.postprocess.anomaly_map_kind = kind
    try:
        post = ExportablePostprocess(model)
        path = tmp_path / "postprocess.onnx"
        onnx_postprocess(post, outs_trace, (64, 64), path)
        with torch.no_grad():
            (res,) = model.postprocess(outs[0], outs[1], distances, (96, 64), [(90, 60)], [(120, 80)])
    finally:
        model.postprocess.anomaly_map_kind = "hierarchy"
    args = _post_args(outs, (90, 60), (120, 80))
    feeds = {name: a.numpy() for name, a in zip(post.input_names, args)}
    got = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(["anomaly"], feeds)[0]
    assert got.shape == (120, 80)
    assert np.abs(got - res["anomaly_map"].numpy()).max() < 1e-5
