"""The command-line tools write what they promise (tiny random-weight models, CPU)."""

import json
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest

from conftest import REPO, protocol_row, tiny_opts

SMALL = tiny_opts(datasets=False)


def _run(args, tmp_path):
    env = dict(os.environ, DETECTRON2_DATASETS=str(tmp_path / "ds"), OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=300)


def _images(folder):
    folder.mkdir()
    rng = np.random.default_rng(0)
    cv2.imwrite(str(folder / "noise.png"), rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    from skimage import data

    cv2.imwrite(str(folder / "astronaut.jpg"), data.astronaut()[::4, ::4, ::-1])
    return folder


def _demo_on_images(tmp_path, *opts: str):
    """The demo on a folder of two images (a small untrained model, every query an unknown
    candidate): (its stdout, the output folder)."""
    inp = _images(tmp_path / "in")
    out = tmp_path / "out"
    r = _run(["tools/demo.py", "--config-file", "configs/shapes_ow/hyp2former_mnv2.yaml", "--input", str(inp),
              "--output", str(out), "--opts", *SMALL, "MODEL.HYP2FORMER.MINING.MODE", "all_remaining",
              "MODEL.HYP2FORMER.EMBED_HEAD.DIM", "8", *opts], tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    return r.stdout, out


def test_demo_writes_overlay_png_and_json_for_a_folder(tmp_path):
    stdout, out = _demo_on_images(tmp_path, "MODEL.MASK_FORMER.TEST.OVERLAP_THRESHOLD", "0.0")
    for stem in ("noise", "astronaut"):
        overlay = cv2.imread(str(out / f"{stem}_overlay.png"))
        assert overlay is not None and overlay.shape[2] == 3
        pan = cv2.imread(str(out / f"{stem}_panoptic.png"))
        meta = json.loads((out / f"{stem}_segments.json").read_text())
        ids = pan[..., 2].astype(int) + 256 * pan[..., 1] + 65536 * pan[..., 0]
        assert set(np.unique(ids)) - {0} == {s["id"] for s in meta["segments"]}
    assert "segments" in stdout


def _video(path, frames: int = 3):
    """A small mp4 of shapes_ow val_open images (the first-32 subset)."""
    from detectron2.data import DatasetCatalog

    recs = DatasetCatalog.get("shapes_ow_first32_val_open")[:frames]
    first = cv2.imread(recs[0]["file_name"])
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 5.0, first.shape[1::-1])
    for rec in recs:
        writer.write(cv2.imread(rec["file_name"]))
    writer.release()
    return path


def test_demo_video_webcam_and_confidence_threshold(tmp_path):
    video = _video(tmp_path / "clip.mp4")
    zoo = ["--config-file", "zoo://shapes_ow/hyp2former_mnv2"]
    r = _run(["tools/demo.py", *zoo, "--video-input", str(video), "--output", str(tmp_path / "v")], tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "FutureWarning" not in r.stderr
    frames = [json.loads(x) for x in (tmp_path / "v" / "clip_segments.jsonl").read_text().splitlines()]
    assert [f["frame"] for f in frames] == [0, 1, 2] and all(f["segments"] for f in frames)
    cap = cv2.VideoCapture(str(tmp_path / "v" / "clip_overlay.mp4"))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 3
    # A camera given as a device path (the same clip stands in for /dev/video0), two frames, and
    # a confidence threshold no softmax score reaches: no known segment is left.
    r = _run(["tools/demo.py", *zoo, "--webcam", str(video), "--max-frames", "2", "--confidence-threshold", "1.0",
              "--output", str(tmp_path / "w")], tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    cam = [json.loads(x) for x in (tmp_path / "w" / "webcam_segments.jsonl").read_text().splitlines()]
    assert len(cam) == 2
    assert all(s["unknown"] for f in cam for s in f["segments"])
    assert sum(not s["unknown"] for f in frames for s in f["segments"]) > 0  # at the config's threshold
    r = _run(["tools/demo.py", *zoo, "--webcam", str(tmp_path / "none.mp4"), "--output", str(tmp_path / "x")],
             tmp_path)
    assert r.returncode != 0 and "cannot open" in r.stderr


def test_plot_hierarchy_distances_writes_a_png(tmp_path):
    inp = _images(tmp_path / "in")
    out = tmp_path / "tree.png"
    r = _run(["tools/plot_hierarchy_distances.py", "--config-file", "configs/shapes_ow/hyp2former_mnv2.yaml",
              "--input", str(inp / "noise.png"), "--output", str(out), "--opts", *SMALL,
              "MODEL.HYP2FORMER.EMBED_HEAD.DIM", "8", "MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD", "0.0",
              "MODEL.MASK_FORMER.TEST.OVERLAP_THRESHOLD", "0.0"], tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert set(summary["nearest_per_level"]) == {"0", "1", "2"}
    assert cv2.imread(str(out)) is not None


def test_demo_rejects_a_missing_input(tmp_path):
    r = _run(["tools/demo.py", "--config-file", "configs/shapes_ow/hyp2former_mnv2.yaml", "--input",
              str(tmp_path / "nope"), "--output", str(tmp_path / "o"), "--opts", *SMALL], tmp_path)
    assert r.returncode != 0 and "no such file or folder" in r.stderr


def test_plot_training_reads_metrics_and_writes_a_curve(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    lines = [{"iteration": i, "total_loss": 10.0 - i} for i in range(5)]
    lines.append({"iteration": 4, "panoptic_seg/PQ": 40.0, "panoptic_seg/PQ_th": 30.0, "panoptic_seg/PQ_st": 60.0})
    (run / "metrics.json").write_text("\n".join(json.dumps(x) for x in lines) + "\n")
    r = _run(["tools/plot_training.py", str(run)], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "40.00" in r.stdout and cv2.imread(str(run / "training_curve.png")) is not None
    other = tmp_path / "other"
    other.mkdir()
    (other / "config.yaml").write_text("DATASETS:\n  TEST: [shapes_ow_val_open_tune]\n")
    lines[-1]["panoptic_seg/PQ"] = 55.5
    (other / "metrics.json").write_text("\n".join(json.dumps(x) for x in lines) + "\n")
    both = tmp_path / "both.png"
    r = _run(["tools/plot_training.py", str(run), str(other), "--out", str(both)], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "40.00" in r.stdout and "55.50" in r.stdout and "evaluations on shapes_ow_val_open_tune" in r.stdout
    assert cv2.imread(str(both)) is not None


def _zoo_eval():
    from hyp2former.experiments import zoo_report

    return zoo_report


def test_zoo_eval_takes_a_training_output_folder_and_applies_no_setting_of_its_own(tmp_path):
    import hyp2former
    from hyp2former import model_zoo

    rd = _zoo_eval()
    cfg = hyp2former.load_config(str(REPO / "configs/shapes_ow/hyp2former_mnv2.yaml"),
                                 tiny_opts() + ["MODEL.HYP2FORMER.MINING.TOP_K", "3"])
    (tmp_path / "config.yaml").write_text(cfg.dump())
    got = rd.zoo_cfg(str(tmp_path), "hierarchy", "shapes_ow_val_open")
    assert got.MODEL.WEIGHTS == str(tmp_path / "model_final.pth")
    assert got.MODEL.HYP2FORMER.HYPERBOLIC_ON and got.MODEL.HYP2FORMER.MINING.TOP_K == 3
    assert got.DATASETS.TEST == ("shapes_ow_val_open",)
    # A folder's K (3, not the paper's) adds the config-K row; the paper's row keeps ceil(Q/10).
    rows = rd.table5_rows(str(tmp_path))
    assert [r.get("top_k") for r in rows] == [None, None, rd.PAPER_K, 3]
    # The zoo model: every setting is its config's (chosen on val_open_tune), none the tool's.
    zoo = rd.zoo_cfg(rd.HYP2FORMER, "closed", "shapes_ow_val_closed")
    shipped = model_zoo.get_config(rd.HYP2FORMER)
    assert zoo.MODEL.WEIGHTS == "zoo://" + rd.HYP2FORMER
    assert zoo.MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD == shipped.MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD
    assert rd.table5_rows(rd.HYP2FORMER)[-1]["top_k"] == shipped.MODEL.HYP2FORMER.MINING.TOP_K
    for source in (REPO / "tools" / "zoo_eval.py", REPO / "hyp2former" / "experiments" / "zoo_report.py"):
        text = source.read_text()
        assert "set_num_threads(os.cpu_count" not in text and "object_threshold=" not in text


def test_demo_spends_its_thread_budget_in_at_most_two_processes():
    rd = _zoo_eval()
    assert rd.worker_plan(1) == (1, 1)  # OMP_NUM_THREADS=1: one process, one thread
    assert rd.worker_plan(2) == (2, 1)
    assert rd.worker_plan(3) == (2, 1) and rd.worker_plan(8) == (2, 4)
    assert rd.worker_plan(4, tasks=1) == (1, 4)
    for n in range(1, 17):
        p, t = rd.worker_plan(n)
        assert p * t <= n  # never more threads than the budget


def test_zoo_eval_seed_table_uses_the_paper_tables_cells():
    """The demo's "Table 5 over seeds" cells are the paper tables' cells: ``m ± sd`` over two or
    more seeds, the value alone for one seed, "—" where no seed has a value (the baseline's AUROC)."""
    import math

    from hyp2former.experiments import protocol as owp

    rd = _zoo_eval()
    row = protocol_row
    seeds = {"two seeds": owp.seed_summary({42: row(10.0, 50.0), 43: row(14.0, 52.0)}),
             "one seed": owp.seed_summary({42: row(21.0, 55.0)}),
             "no AUROC": owp.seed_summary({42: row(30.0, math.nan), 43: row(32.0, math.nan)})}
    md = rd.markdown({"models": {}, "table5": [], "seeds_table5": seeds})
    assert "| two seeds | 42, 43 | 12.0 ± 2.8 | 1.0 ± 0.0 | 1.00 ± 0.00 | 51.0 ± 1.4 |" in md
    assert "| one seed | 42 | 21.0 | 1.0 | 1.00 | 55.0 |" in md
    assert "| no AUROC | 42, 43 | 31.0 ± 1.4 | 1.0 ± 0.0 | 1.00 ± 0.00 | — |" in md and "± —" not in md
    # The same summaries after a round trip through strict JSON (NaN written as null), as the
    # demo reads them from docs/paper_tables/tables.json.
    from hyp2former import jsonio

    again = json.loads(jsonio.dumps(seeds))
    assert rd.markdown({"models": {}, "table5": [], "seeds_table5": again}) == md


def test_zoo_eval_pairs_each_table5_row_with_the_first_on_the_same_images():
    from test_tradeoff import _block

    rd = _zoo_eval()

    def p(known, unknown, n):
        return {"per_image": _block(known, unknown, n, 0.05)}

    passes = [(p(62.0, 0.0, 40), p(55.0, 34.0, 60)), (p(62.0, 0.0, 40), p(55.0, 34.0, 60)),
              (p(50.0, 0.0, 40), p(55.0, 40.0, 60)), ({"metrics": {}}, p(55.0, 34.0, 60))]
    pairs = rd.paired_to_first(passes, resamples=200)
    assert pairs[0] is None and pairs[3] is None  # the first row; a pass without per-image sums
    assert (pairs[1]["PQ_unk"]["low"], pairs[1]["PQ_unk"]["high"]) == (0.0, 0.0)
    assert pairs[2]["PQ_unk"]["low"] > 0 and pairs[2]["PQ_known"]["high"] < 0
    rows = [{"row": f"r{i}", "hierarchy": True, "mining": "hierarchy", "unknown_recall": {}, "AUROC_s": 1.0,
             "false_unknown_stuff": 0, "false_unknown_clutter": 0, "false_unknown_known_thing": 0,
             **dict.fromkeys(("PQ_unk", "PQ_unk_within", "PQ_unk_outside", "SQ_unk", "RQ_unk", "PQ_known",
                              "PQ_known_open", "delta_PQ"), 1.0)} for i in range(4)]
    md = rd.markdown({"models": {}, "table5": rows, "table5_paired": pairs})
    assert "| r1 | +0.0 [+0.0, +0.0] | 0.000 |" in md and "| r2 | **+6.0" in md and "| r3 |" not in md.split(
        "Each row minus the first")[1]


def test_zoo_eval_pairs_the_road_anomaly_view_with_the_first_row():
    """Table 5's anomaly view: a row identical to the first differs by exactly 0; a row whose map
    ranks the obstacles better is ahead beyond the noise; a pass without anomaly frames is None."""
    from hyp2former_eval.anomaly import AnomalyAccumulator, ComponentRules, components_from_scores

    rd = _zoo_eval()
    rules = ComponentRules("none", 0, 0)

    def frames(noise: float) -> dict:
        rng = np.random.default_rng(0)
        acc = AnomalyAccumulator(rules)
        for i in range(40):
            labels = np.zeros((16, 16), np.uint8)
            labels[4:9, 4:9] = 1
            scores = np.clip(labels * 0.5 + rng.random(labels.shape) * noise, 0, 1)
            acc.add(i, labels, scores, components_from_scores(scores, labels, 0.5, rules))
        return {"anomaly_frames": acc.frames()}

    views = rd.anomaly_paired_to_first([frames(0.9), frames(0.9), frames(0.3), {}], resamples=200)
    assert "difference" not in views[0]["pixel/AUPRC"] and views[3] is None
    same = views[1]["pixel/AUPRC"]["difference"]
    assert (same["difference"], same["low"], same["high"]) == (0.0, 0.0, 0.0)
    better = views[2]["pixel/AUROC"]["difference"]
    assert better["low"] > 0 and better["sign_changes"] == 0.0
    rows = [{"row": f"r{i}", "unknown_recall": {}, "hierarchy": True, "mining": "m", "AUROC_s": 1.0,
             "false_unknown_stuff": 0, "false_unknown_clutter": 0, "false_unknown_known_thing": 0,
             **dict.fromkeys(("PQ_unk", "PQ_unk_within", "PQ_unk_outside", "SQ_unk", "RQ_unk", "PQ_known",
                              "PQ_known_open", "delta_PQ"), 1.0)} for i in range(4)]
    md = rd.markdown({"models": {}, "table5": rows, "table5_anomaly": views})
    section = md.split("## Table 5, the road-anomaly view")[1]
    assert "| r2 |" in section and "Δ **+" in section and "| r3 |" not in section


def test_demo_draws_and_writes_the_anomaly_map(tmp_path):
    from hyp2former_eval.files import read_anomaly_png

    _, out = _demo_on_images(tmp_path, "MODEL.HYP2FORMER.MINING.ANOMALY_MAP", "dense")

    for stem in ("noise", "astronaut"):
        overlay, both = cv2.imread(str(out / f"{stem}_overlay.png")), cv2.imread(str(out / f"{stem}_anomaly.png"))
        assert both.shape == (overlay.shape[0], 2 * overlay.shape[1], 3)  # the overlay and the heat map beside it
        assert np.array_equal(both[:, :overlay.shape[1]], overlay)
        amap = read_anomaly_png(out / f"{stem}_anomaly_map.png")
        assert amap.shape == {"noise": (48, 64), "astronaut": (128, 128)}[stem] and 0 <= amap.min() <= amap.max() <= 1


def test_gpu_check_dry_run_writes_every_stage(tmp_path):
    out = tmp_path / "gpu_check.json"
    r = _run(["benchmarks/gpu_check.py", "--dry-run", "--json", str(out)], tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    data = json.loads(out.read_text())
    assert data["dry_run"] and data["device"].startswith("CPU")
    assert data["amp_training"]["iterations"] == 2 and data["amp_training"]["precision"] == "bfloat16"
    assert {(x["space"], x["mining"]) for x in data["inference"]} == {
        (s, m) for s in ("euclidean (c = 0)", "hyperbolic (c = 0.1)") for m in ("closed", "hierarchy")}
    assert all(x["fps"] > 0 for x in data["inference"])
    assert "CUDAExecutionProvider" in data["onnxruntime_cuda"]["skipped"]  # the CPU wheel: skipped, and said so


def test_tune_mining_writes_every_trial_and_refuses_the_report_split(tiny_root, tmp_path, monkeypatch):
    import torch
    from detectron2.modeling import build_model

    import hyp2former
    from conftest import TINY_PREFIX

    cfg = hyp2former.load_config(str(REPO / "configs/shapes_ow/hyp2former_mnv2.yaml"),
                                 tiny_opts() + ["MODEL.HYP2FORMER.EMBED_HEAD.DIM", "8"])
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text(cfg.dump())
    torch.save({"model": build_model(cfg).state_dict()}, run / "model_final.pth")
    from hyp2former.experiments import tuning_cli as tm
    out = tmp_path / "tune.json"
    monkeypatch.setattr(sys, "argv", ["tune_mining.py", "--model", str(run), "--dataset",
                                      f"{TINY_PREFIX}_val_open_tune", "--top-k", "1,3", "--beta", "1,4",
                                      "--output", str(out)])
    assert tm.main() == 0
    data = json.loads(out.read_text())
    assert [(t["top_k"], t["beta"]) for t in data["trials"]] == [(1, 1.0), (3, 1.0), (1, 4.0), (3, 4.0)]
    best = max(t["PQ_unk"] for t in data["trials"])
    assert any(t["PQ_unk"] == best and (t["top_k"], t["beta"]) == (data["chosen"]["top_k"], data["chosen"]["beta"])
               for t in data["trials"])
    thr = tmp_path / "thr.json"
    monkeypatch.setattr(sys, "argv", ["tune_mining.py", "--model", str(run), "--dataset",
                                      f"{TINY_PREFIX}_val_open_tune", "--object-thresholds", "0.8,0.3",
                                      "--output", str(thr)])
    assert tm.main() == 0
    data = json.loads(thr.read_text())
    assert [t["object_mask_threshold"] for t in data["trials"]] == [0.8, 0.3] and data["mode"] == "closed"
    top = max(t["PQ_known"] for t in data["trials"])
    assert max((t for t in data["trials"] if t["PQ_known"] == top), key=lambda t: t["object_mask_threshold"])[
        "object_mask_threshold"] == data["chosen"]["object_mask_threshold"]
    # The second protocol: the mean of known and unknown PQ of the row's own mining mode.
    ow = tmp_path / "ow.json"
    monkeypatch.setattr(sys, "argv", ["tune_mining.py", "--model", str(run), "--dataset",
                                      f"{TINY_PREFIX}_val_open_tune", "--object-thresholds", "0.8,0.3",
                                      "--open-world", "hierarchy", "--output", str(ow)])
    assert tm.main() == 0
    data = json.loads(ow.read_text())
    assert data["protocol"] == "open_world" and data["mode"] == "hierarchy"
    assert all(t["mean_PQ"] == pytest.approx((t["PQ_known"] + t["PQ_unk"]) / 2) for t in data["trials"])
    top = max(round(t["mean_PQ"], 6) for t in data["trials"])
    assert max((t for t in data["trials"] if round(t["mean_PQ"], 6) == top), key=lambda t: t["object_mask_threshold"])[
        "object_mask_threshold"] == data["chosen"]["object_mask_threshold"]
    monkeypatch.setattr(sys, "argv", ["tune_mining.py", "--model", str(run), "--dataset", "shapes_ow_val_open"])
    with pytest.raises(SystemExit, match="report split"):
        tm.main()
