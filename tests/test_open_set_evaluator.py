"""The open-set PQ evaluator against panopticapi's pq_compute on random panoptic maps."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from detectron2.data import DatasetCatalog, MetadataCatalog

from conftest import TINY_PREFIX
from hyp2former.evaluation import OpenSetPanopticEvaluator, PQStat, pq_image
from hyp2former_runtime.panoptic_codec import id2rgb

CATS = [{"id": 1, "name": "a", "isthing": 1}, {"id": 2, "name": "b", "isthing": 1},
        {"id": 7, "name": "s", "isthing": 0}, {"id": 9, "name": "t", "isthing": 0},
        {"id": 100, "name": "unknown", "isthing": 1}]


def _random_image(rng, h=24, w=32, n_seg=6, p_void=0.1, crowd=True):
    ids = np.zeros((h, w), np.int64)
    segs = []
    for k in range(1, n_seg + 1):
        y, x = rng.integers(0, h - 4), rng.integers(0, w - 4)
        ids[y:y + rng.integers(3, h // 2), x:x + rng.integers(3, w // 2)] = k
    ids[rng.random((h, w)) < p_void] = 0
    for k in np.unique(ids):
        if k == 0:
            continue
        segs.append({"id": int(k), "category_id": int(rng.choice([c["id"] for c in CATS])),
                     "iscrowd": int(crowd and rng.random() < 0.15), "area": int((ids == k).sum())})
    return ids, segs


def _perturb(rng, ids, segs):
    """A prediction: GT-like with shifts, relabels, drops and extra segments."""
    pred = np.roll(ids, shift=int(rng.integers(-2, 3)), axis=int(rng.integers(0, 2))).copy()
    pred[rng.random(pred.shape) < 0.05] = 0
    extra = int(pred.max()) + 1
    pred[: rng.integers(0, 6), : rng.integers(0, 6)] = extra
    out = []
    for k in np.unique(pred):
        if k == 0:
            continue
        src = next((s for s in segs if s["id"] == k), None)
        cat = src["category_id"] if src is not None and rng.random() < 0.8 else int(rng.choice([c["id"] for c in CATS]))
        out.append({"id": int(k), "category_id": cat})
    return pred, out


def _write(folder: Path, anns, name):
    folder.mkdir(parents=True, exist_ok=True)
    from PIL import Image

    js = {"images": [], "annotations": [], "categories": CATS}
    for i, (ids, segs) in enumerate(anns):
        Image.fromarray(id2rgb(ids)).save(folder / f"{i}.png")
        js["images"].append({"id": i, "file_name": f"{i}.jpg", "height": ids.shape[0], "width": ids.shape[1]})
        js["annotations"].append({"image_id": i, "file_name": f"{i}.png", "segments_info": segs})
    (folder.parent / f"{name}.json").write_text(json.dumps(js))
    return str(folder.parent / f"{name}.json"), str(folder)


@pytest.mark.parametrize("seed", range(6))
def test_equals_pq_compute_on_random_maps(tmp_path, seed):
    from panopticapi.evaluation import pq_compute

    rng = np.random.default_rng(seed)
    gts, preds = [], []
    for i in range(8):
        ids, segs = _random_image(rng)
        gts.append((ids, segs))
        if i == 3:  # an empty prediction
            preds.append((np.zeros_like(ids), []))
        else:
            preds.append(_perturb(rng, ids, segs))
    gj, gf = _write(tmp_path / "gt", gts, "gt")
    pj, pf = _write(tmp_path / "pred", preds, "pred")
    ref = pq_compute(gj, pj, gf, pf)
    total = PQStat()
    for (gi, gs), (pi, ps) in zip(gts, preds):
        total += pq_image(gi, gs, pi, ps)[0]
    for group, ids in (("All", [c["id"] for c in CATS]), ("Things", [c["id"] for c in CATS if c["isthing"]]),
                       ("Stuff", [c["id"] for c in CATS if not c["isthing"]])):
        ours = total.average(ids)
        for k in ("pq", "sq", "rq", "n"):
            assert ours[k] == pytest.approx(ref[group][k], abs=1e-12), (group, k)
    per_ref = ref["per_class"] if "per_class" in ref else None
    if per_ref:
        per = total.per_category([c["id"] for c in CATS])
        for cid, v in per.items():
            assert v["pq"] == pytest.approx(per_ref[cid]["pq"], abs=1e-12)


def test_empty_everything_gives_zeros_not_division_by_zero():
    stat, _ = pq_image(np.zeros((4, 4)), [], np.zeros((4, 4)), [])
    assert stat.average([1, 2]) == {"pq": 0.0, "sq": 0.0, "rq": 0.0, "n": 0}


def test_prediction_ids_must_match_segments():
    with pytest.raises(ValueError, match="segments_info"):
        pq_image(np.zeros((2, 2)), [], np.ones((2, 2)), [])


def test_evaluator_on_val_open_gt_as_prediction(tiny_root, monkeypatch):
    import logging

    from hyp2former.evaluation import open_set_panoptic
    from hyp2former.evaluation.progress import INFERENCE_LOGGER

    monkeypatch.setattr(open_set_panoptic, "WARMUP_NOTE", 2)  # the tiny split has 4 images

    name = f"{TINY_PREFIX}_val_open"
    recs = DatasetCatalog.get(name)
    meta = MetadataCatalog.get(name)
    ev = OpenSetPanopticEvaluator(name)
    ev.reset()
    from hyp2former_eval.files import read_id_png

    # A handler on the logger itself: detectron2's setup_logger stops propagation to the root.
    seen: list[str] = []
    handler = logging.Handler(logging.INFO)
    handler.emit = lambda record: seen.append(record.getMessage())
    log = logging.getLogger(INFERENCE_LOGGER)
    level = log.level
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    for r in recs:
        ids = torch.from_numpy(read_id_png(r["pan_seg_file_name"]).astype(np.int32))
        infos = [{"id": s["id"], "category_id": s["category_id"], "isthing": s["isthing"]} for s in r["segments_info"]]
        ev.process([{"image_id": r["image_id"]}], [{"panoptic_seg": (ids, infos)}])
    # one progress line after the first images, before detectron2's own lines would start
    log.removeHandler(handler)
    log.setLevel(level)
    warm = [m for m in seen if m.startswith("Warm-up")]
    assert len(recs) > 2 and len(warm) == 1 and warm[0].startswith(f"Warm-up: 2 of {len(recs)} images in ")
    res = ev.evaluate()["panoptic_seg"]
    assert res["PQ"] == pytest.approx(100.0) and res["PQ_unk"] == pytest.approx(100.0)
    assert res["PQ_th"] == pytest.approx(100.0) and res["PQ_st"] == pytest.approx(100.0)
    recalls = {k: v for k, v in res.items() if k.startswith("unknown_recall/")}
    assert recalls and all(v == pytest.approx(100.0) for v in recalls.values())
    assert set(k.split("/")[1] for k in recalls) <= set(meta.held_out_classes.values())


def test_evaluator_bootstrap_intervals_from_the_config(tiny_root, tmp_path):
    """TEST.BOOTSTRAP.RESAMPLES reaches the detectron2 evaluator: results gain <key>/ci_low and
    /ci_high, the written report its intervals and per-image sums; a perfect prediction's
    intervals are points at 100."""
    from detectron2.config import get_cfg

    import hyp2former
    from hyp2former.evaluation import build_evaluator
    from hyp2former_eval.files import read_id_png

    name = f"{TINY_PREFIX}_val_open"
    cfg = hyp2former.add_hyp2former_config(get_cfg())
    cfg.TEST.BOOTSTRAP.RESAMPLES = 100
    cfg.TEST.BOOTSTRAP.SEED = 3
    ev = build_evaluator(cfg, name, str(tmp_path))
    ev.reset()
    recs = DatasetCatalog.get(name)
    for r in recs:
        ids = torch.from_numpy(read_id_png(r["pan_seg_file_name"]).astype(np.int32))
        infos = [{"id": s["id"], "category_id": s["category_id"], "isthing": s["isthing"]} for s in r["segments_info"]]
        ev.process([{"image_id": r["image_id"]}], [{"panoptic_seg": (ids, infos)}])
    res = ev.evaluate()["panoptic_seg"]
    for key in ("PQ", "PQ_th", "PQ_st", "PQ_unk", "SQ_unk", "RQ_all"):
        assert res[f"{key}/ci_low"] == pytest.approx(100.0) and res[f"{key}/ci_high"] == pytest.approx(100.0), key
    report = json.loads((tmp_path / "open_set_pq.json").read_text())
    assert report["intervals"]["resamples"] == 100 and report["intervals"]["seed"] == 3
    assert sorted(report["per_image"]["image_ids"]) == sorted(r["image_id"] for r in recs)


def test_evaluator_reports_segmentmeifyoucans_metrics_beside_pq(tiny_root, tmp_path):
    """On a split with ground-truth unknowns: the GT as prediction (every unknown segment exact)
    gives component sIoU, PPV and mean F1 of 100, and a map that is 1 exactly on the unknowns
    pixel AUPRC / AUROC 100 and FPR95 0, with intervals from the PQ intervals' resamples; a
    split without GT unknowns gets none of it."""
    from detectron2.config import get_cfg

    import hyp2former
    from hyp2former.evaluation import build_evaluator
    from hyp2former_eval.files import read_id_png

    cfg = hyp2former.add_hyp2former_config(get_cfg())
    cfg.TEST.BOOTSTRAP.RESAMPLES = 50
    for split in ("val_open", "val_closed"):
        name = f"{TINY_PREFIX}_{split}"
        recs = DatasetCatalog.get(name)  # (generated on first use)
        meta = MetadataCatalog.get(name)
        ev = build_evaluator(cfg, name, str(tmp_path / split))
        ev.reset()
        for r in recs:
            ids = torch.from_numpy(read_id_png(r["pan_seg_file_name"]).astype(np.int32))
            infos = [{"id": s["id"], "category_id": s["category_id"], "isthing": s["isthing"]}
                     for s in r["segments_info"]]
            unknown = [s["id"] for s in r["segments_info"] if s["category_id"] == meta.unknown_contiguous_id]
            amap = torch.from_numpy(np.isin(ids.numpy(), unknown).astype(np.float32))
            ev.process([{"image_id": r["image_id"]}], [{"panoptic_seg": (ids, infos), "anomaly_map": amap}])
        res = ev.evaluate()["panoptic_seg"]
        keys = {k for k in res if k.startswith("anomaly/")}
        if split == "val_closed":
            assert not keys
            continue
        for k in ("segments/sIoU", "segments/PPV", "segments/mean_F1", "map/mean_F1", "pixel/AUPRC", "pixel/AUROC"):
            assert res[f"anomaly/{k}"] == pytest.approx(100.0), k
            assert res[f"anomaly/{k}/ci_low"] == pytest.approx(100.0), k
        assert res["anomaly/pixel/FPR95"] == pytest.approx(0.0)
        report = json.loads((tmp_path / split / "open_set_pq.json").read_text())
        assert report["anomaly"]["rules"] == {"name": "SegEval-ObstacleTrack", "min_pred": 50, "min_gt": 10}
