"""Evaluation passes that differ only after the network reuse its outputs, with the same metrics."""

from __future__ import annotations

import json

import pytest
from detectron2.data import DatasetCatalog

from conftest import TINY_PREFIX
from hyp2former.experiments import protocol as owp

ZOO = "shapes_ow/hyp2former_mnv2"


def _same(a: dict, b: dict) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)  # NaN (no ranked candidate) == NaN


@pytest.fixture()
def fresh_memo():
    owp.clear_memo()
    yield
    owp.clear_memo()


def test_reused_forward_gives_the_same_metrics_in_every_mode(tiny_root, fresh_memo):
    split = f"{TINY_PREFIX}_val_open"
    settings = [("closed", {"object_threshold": 0.3}), ("hierarchy", {"diagnostics": True, "object_threshold": 0.3}),
                ("hierarchy", {"top_k": 1, "object_threshold": 0.5}), ("all_remaining", {"object_threshold": 0.8})]
    plain = [owp.evaluate(ZOO, mode, split, reuse_forward=False, **kw) for mode, kw in settings]
    assert not any(r["forward_reused"] for r in plain)
    reused = [owp.evaluate(ZOO, mode, split, **kw) for mode, kw in settings]
    assert [r["forward_reused"] for r in reused] == [False, True, True, True]
    memo = next(v for k, v in owp._MEMO.items() if k[0] == ZOO and k[3] == split)
    assert len(memo) == len(DatasetCatalog.get(split)) == 4  # one entry per image
    again = owp.evaluate(*[ZOO, settings[1][0], split], **settings[1][1])  # post-processing left the memo intact
    for p, r in zip(plain, reused):
        assert _same(r["metrics"], p["metrics"])
    assert _same(again["metrics"], plain[1]["metrics"])
    # The settings matter (the memo holds network outputs, not results).
    assert not _same(plain[0]["metrics"], plain[3]["metrics"]) and "PQ_unk" in plain[1]["metrics"]
    assert "AUROC_s" in plain[1]["metrics"]


def test_memo_is_per_split_and_bounded(tiny_root, fresh_memo, monkeypatch):
    owp.evaluate(ZOO, "closed", f"{TINY_PREFIX}_val_closed")
    assert not owp.evaluate(ZOO, "closed", f"{TINY_PREFIX}_val_open")["forward_reused"]  # another split
    assert owp.evaluate(ZOO, "all_remaining", f"{TINY_PREFIX}_val_closed")["forward_reused"]
    monkeypatch.setattr(owp, "MEMO_MODELS", 1)
    owp.evaluate("shapes_ow/mask2former_mnv2", "closed", f"{TINY_PREFIX}_val_closed")
    assert {k[0] for k in owp._MEMO} == {"shapes_ow/mask2former_mnv2"}  # the older model was dropped


def test_loading_in_process_gives_the_same_metrics(tiny_root, fresh_memo, monkeypatch):
    """``loader_workers=0`` (the demo's passes) loads images in the process; the metrics are the
    config's worker processes' to the digit."""
    import detectron2.data

    seen = []
    real = detectron2.data.build_detection_test_loader

    def spy(*args, **kwargs):
        loader = real(*args, **kwargs)
        seen.append(loader.num_workers)
        return loader

    monkeypatch.setattr(detectron2.data, "build_detection_test_loader", spy)
    split = f"{TINY_PREFIX}_val_open"
    workers = owp.evaluate(ZOO, "hierarchy", split, reuse_forward=False, diagnostics=True)
    here = owp.evaluate(ZOO, "hierarchy", split, reuse_forward=False, diagnostics=True, loader_workers=0)
    assert seen[0] == owp.model_config(ZOO).DATALOADER.NUM_WORKERS > 0 and seen[1] == 0
    assert _same(here["metrics"], workers["metrics"])
