"""The paper-tables tool: its plan, run states, seed summaries and tables (no training here)."""

from __future__ import annotations

import json
import math

import pytest

from conftest import REPO
from conftest import protocol_row as _row
from hyp2former.experiments import protocol as owp
from hyp2former.experiments.tables import markdown_tables
from hyp2former.experiments.tuning import TOP_K_GRID


def _tool():
    from hyp2former.experiments import paper_plan

    return paper_plan


def test_the_committed_plan_has_3_seeds_for_table5_and_2_for_every_ablation():
    pt = _tool()
    runs, tables = pt.load_plan(REPO / "docs" / "paper_tables" / "plan.yaml")
    seeds: dict[str, set[int]] = {}
    for r in runs:
        seeds.setdefault(r.recipe, set()).add(r.seed)
        assert (REPO / r.config).is_file()
    table5 = {row["recipe"] for row in tables["table5"]["rows"]}
    assert table5 == {"baseline", "hyp2former"} and all(len(seeds[r]) >= 3 for r in table5)
    assert all(len(s) >= 2 for s in seeds.values())
    assert {"table5", "table6", "table7", "curvature"} <= set(tables)
    assert runs[0].name == "baseline_s42" and runs[1].name == "hyp2former_s42"
    # The paper evaluates Tables 6, 7 and the curvature without mining (their default rows are
    # Table 5's "hierarchy, all remaining"): every recipe there has that row, and a mining row.
    for name in ("table6", "table7", "curvature"):
        rows = tables[name]["rows"]
        for recipe in {r["recipe"] for r in rows}:
            modes = {r["mining"] for r in rows if r["recipe"] == recipe}
            assert modes == {"all_remaining", "hierarchy"}, (name, recipe)


def test_plan_errors_name_the_problem(tmp_path):
    pt = _tool()
    bad = tmp_path / "plan.yaml"
    bad.write_text("recipes:\n  a: {config: x.yaml, seeds: [1]}\norder: [b_s1]\ntables: {}\n")
    with pytest.raises(SystemExit, match="b_s1"):
        pt.load_plan(bad)


def test_run_states(tmp_path):
    pt = _tool()
    assert pt.run_state(tmp_path) == "new"
    (tmp_path / "last_checkpoint").write_text("model_0000499.pth")
    assert pt.run_state(tmp_path) == "partial"
    (tmp_path / "model_final.pth").write_bytes(b"x")
    assert pt.run_state(tmp_path) == "partial"  # not done until train_done.json exists
    (tmp_path / "train_done.json").write_text("{}")
    assert pt.run_state(tmp_path) == "done"


def test_seed_summary_and_markdown():
    s = owp.seed_summary({42: _row(10.0, 60.0), 43: _row(14.0, math.nan)})
    assert s["PQ_unk"]["mean"] == pytest.approx(12.0) and s["PQ_unk"]["sd"] == pytest.approx(2.8284271)
    assert s["AUROC_s"]["mean"] == 60.0 and s["AUROC_s"]["sd"] == 0.0  # NaN seeds are left out
    assert s["unknown_recall"]["star3"]["per_seed"] == {42: 10.0, 43: 14.0}
    result = {"tables": {"table5": {"title": "T5", "rows": [
        {"label": "a", "recipe": "baseline", "mining": "all_remaining", "planned_seeds": 3, "summary": s},
        {"label": "b", "recipe": "hyp2former", "mining": "hierarchy", "planned_seeds": 3,
         "summary": owp.seed_summary({})}]}}}
    md = markdown_tables(result, "python tools/paper_tables.py")
    assert "| a | 2 of 3 | 12.0 ± 2.8 |" in md and "| b | 0 of 3 | not run yet" in md
    assert "s42: 10.0 / 1.0 / 60.0" in md and "s43: 14.0 / 1.0 / —" in md
    assert "| 1.00 ± 0.00 | 60.0 | " in md  # ΔPQ from 2 seeds; AUROC from 1 (one NaN): no ±


def test_tuned_k_is_chosen_on_the_tuning_split_only(monkeypatch, tmp_path):
    """``hierarchy_tuned``: the K with the highest unknown PQ on val_open_tune (ties: the smaller
    K); val_open is never evaluated while choosing."""
    pt = _tool()
    seen = []
    pq = {1: 10.0, 2: 30.0, 3: 31.0, 4: 31.0, 6: 20.0}

    def fake(model, mode, dataset, cache_dir=None, top_k=None, **kw):
        seen.append((dataset, top_k))
        return {"metrics": {"PQ_unk": pq[top_k], "PQ": 25.0}}

    monkeypatch.setattr(owp, "evaluate", fake)
    rec = pt.tune_top_k(tmp_path, tmp_path / "eval")
    assert rec["chosen_top_k"] == 3 and [t["top_k"] for t in rec["trials"]] == list(TOP_K_GRID)
    assert {d for d, _ in seen} == {pt.TUNE} and pt.OPEN not in {d for d, _ in seen}


def test_plan_has_the_tuned_row_and_the_markdown_names_each_seeds_k():
    pt = _tool()
    _, tables = pt.load_plan(REPO / "docs" / "paper_tables" / "plan.yaml")
    assert pt.TUNED in {r["mining"] for r in tables["table5"]["rows"]}
    s = owp.seed_summary({42: _row(10.0, 60.0), 43: _row(14.0, 55.0)})
    result = {"tables": {"table5": {"title": "T5", "rows": [
        {"label": "t", "recipe": "hyp2former", "mining": pt.TUNED, "planned_seeds": 3, "summary": s,
         "chosen_top_k": {42: 6, 43: 4}}]}}}
    assert "(K chosen on val_open_tune: s42: 6, s43: 4)" in markdown_tables(result, "cmd")


def test_protocol_overrides_reach_the_config_and_the_cache_key(tmp_path, monkeypatch):
    from conftest import tiny_cfg

    cfg = owp._configure(tiny_cfg(), "hierarchy", "x", 6, None, None, False, 0.4)
    assert cfg.MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD == 0.4 and cfg.MODEL.HYP2FORMER.MINING.TOP_K == 6
    (tmp_path / "closed_t0.4__d.json").write_text('{"metrics": {"PQ": 1.0}}')
    (tmp_path / "closed__d.json").write_text('{"metrics": {"PQ": 2.0}}')
    assert owp.evaluate("m", "closed", "d", tmp_path, object_threshold=0.4)["metrics"]["PQ"] == 1.0
    assert owp.evaluate("m", "closed", "d", tmp_path)["metrics"]["PQ"] == 2.0


def test_object_threshold_is_chosen_on_the_tuning_split_in_closed_mode(monkeypatch, tmp_path):
    pt = _tool()
    seen = []
    pq = {0.8: 26.0, 0.7: 30.0, 0.6: 34.0, 0.5: 38.7, 0.4: 38.7, 0.3: 38.0}

    def fake(model, mode, dataset, cache_dir=None, object_threshold=None, **kw):
        seen.append((mode, dataset))
        return {"metrics": {"PQ": pq[object_threshold], "PQ_th": 0.0, "PQ_st": 0.0}}

    monkeypatch.setattr(owp, "evaluate", fake)
    rec = pt.tune_object_threshold(tmp_path, tmp_path / "eval")
    assert rec["chosen_object_mask_threshold"] == 0.5  # tie 0.5 / 0.4: the higher threshold
    assert set(seen) == {("closed", pt.TUNE)}


def _baseline_plan(tmp_path, seeds: list[int]):
    """A plan of the baseline recipe with ``seeds`` and one Table 5 row."""
    plan = tmp_path / "plan.yaml"
    plan.write_text(
        f"recipes:\n  baseline: {{config: configs/shapes_ow/mask2former_mnv2.yaml, seeds: {seeds}}}\n"
        "tables:\n  table5:\n    title: T5\n    rows:\n"
        "      - {label: a, recipe: baseline, mining: all_remaining}\n")
    return plan


def _fake_training(pt, monkeypatch) -> list[list[str]]:
    """Training subprocesses that finish at once; returns the list their commands go into."""
    launched: list[list[str]] = []

    class FakePopen:
        def __init__(self, cmd, **kw):
            launched.append(cmd)
            self.returncode = 0

        def poll(self):
            return 0

    monkeypatch.setattr(pt.subprocess, "Popen", FakePopen)
    monkeypatch.setattr(pt.time, "sleep", lambda s: None)
    monkeypatch.setattr(pt, "_git_commit", lambda: "abc")
    return launched


def test_a_recorded_run_is_not_trained_again_and_enters_the_tables(monkeypatch, tmp_path):
    """On a fresh clone the weights of runs trained elsewhere are gone; their committed records
    (metrics, config, log, train_info) stand for them: no retraining, same tables."""
    pt = _tool()
    plan = _baseline_plan(tmp_path, [42, 43])
    runs, tables = pt.load_plan(plan)
    docs, work = tmp_path / "docs", tmp_path / "work"
    rec = docs / "runs" / "baseline_s42"
    rec.mkdir(parents=True)
    for f in ("config.yaml", "log.txt", "train_info.json"):
        (rec / f).write_text("{}")
    (rec / "metrics.json").write_text(json.dumps(
        {"run": "baseline_s42", "recipe": "baseline", "seed": 42, "rows": {"all_remaining": _row(21.0, 55.0)},
         "object_threshold_tuning": {"chosen_object_mask_threshold": 0.3}}))
    launched = _fake_training(pt, monkeypatch)
    pt.train_all(runs, work, docs, jobs=2, threads=1)
    assert [c[c.index("SEED") + 1] for c in launched] == ["43"]  # only the unrecorded run trains
    # A record without its log is not a finished run.
    (rec / "log.txt").unlink()
    assert pt.recorded(runs[0], docs) is None
    (rec / "log.txt").write_text("{}")
    monkeypatch.setattr(pt, "evaluate_run", lambda *a: pytest.fail("a recorded run was evaluated"))
    (work / "baseline_s43" / "train_done.json").unlink()  # s43 unfinished: left out
    result = pt.evaluate_and_tabulate(runs, tables, work, docs, plan)
    row = result["tables"]["table5"]["rows"][0]
    assert row["summary"]["seeds"] == [42] and row["summary"]["PQ_unk"]["mean"] == 21.0
    assert row["object_threshold"] == {42: 0.3}
    assert "| a | 1 of 2 | 21.0 | " in (docs / "tables.md").read_text()  # one seed: no ± 0.0


def test_interrupted_runs_resume_before_new_ones_start(monkeypatch, tmp_path):
    """A run with a checkpoint is resumed before any new run starts, whatever its plan position,
    so that partial progress is not left waiting behind new runs."""
    pt = _tool()
    plan = _baseline_plan(tmp_path, [42, 43, 44])
    runs, _ = pt.load_plan(plan)
    work = tmp_path / "work"
    (work / "baseline_s44").mkdir(parents=True)
    (work / "baseline_s44" / "last_checkpoint").write_text("model_0000499.pth")
    launched = _fake_training(pt, monkeypatch)
    pt.train_all(runs, work, tmp_path / "docs", jobs=1, threads=1)
    assert [c[c.index("SEED") + 1] for c in launched] == ["44", "42", "43"]
    assert "--resume" in launched[0] and not any("--resume" in c for c in launched[1:])


def test_a_snapshot_of_an_interrupted_run_resumes_it_on_another_machine(monkeypatch, tmp_path):
    """``--snapshot`` copies the last checkpoint, log and command of an interrupted run to
    ``docs/resume/<run>/``; a machine whose work folder is empty restores it and resumes."""
    pt = _tool()
    plan = _baseline_plan(tmp_path, [42])
    runs, _ = pt.load_plan(plan)
    work, docs = tmp_path / "work", tmp_path / "docs"
    run = work / "baseline_s42"
    run.mkdir(parents=True)
    assert pt.snapshot_partial(runs[0], run, docs) is None  # nothing to snapshot yet
    (run / "model_0000499.pth").write_bytes(b"old")
    (run / "model_0000999.pth").write_bytes(b"weights")
    (run / "last_checkpoint").write_text("model_0000999.pth")
    (run / "log.txt").write_text("log")
    snap = pt.snapshot_partial(runs[0], run, docs)
    assert sorted(p.name for p in snap.iterdir()) == ["command.json", "last_checkpoint", "log.txt",
                                                     "model_0000999.pth"]
    assert "--resume" in json.loads((snap / "command.json").read_text())["command"]
    other = tmp_path / "other_machine"
    launched = _fake_training(pt, monkeypatch)
    pt.train_all(runs, other, docs, jobs=1, threads=1)
    assert (other / "baseline_s42" / "model_0000999.pth").read_bytes() == b"weights"
    assert len(launched) == 1 and "--resume" in launched[0]
    assert not (docs / "resume" / "baseline_s42").exists()  # the finished run no longer needs it
    # Negative control: without the snapshot another machine starts from iteration 0.
    launched.clear()
    pt.train_all(runs, tmp_path / "third_machine", docs, jobs=1, threads=1)
    assert len(launched) == 1 and "--resume" not in launched[0]


def test_one_mining_choice_rule_for_both_tools():
    """``tools/tune_mining.py`` (K and β) and ``tools/paper_tables.py`` (K) choose by the same rule."""
    trials = [{"top_k": 4, "beta": 1.0, "PQ_unk": 30.0}, {"top_k": 2, "beta": 4.0, "PQ_unk": 30.0 + 1e-9},
              {"top_k": 2, "beta": 1.0, "PQ_unk": 30.0}, {"top_k": 6, "beta": 1.0, "PQ_unk": 29.0}]
    assert owp.choose_mining(trials) == trials[2]  # tie to 1e-6: smaller K, then β nearest 1
    assert owp.choose_mining([{"top_k": 3, "PQ_unk": 1.0}, {"top_k": 1, "PQ_unk": 2.0}])["top_k"] == 1
    # The open-world threshold protocol: the mean of known and unknown PQ, ties to the higher threshold;
    # the closed protocol would choose otherwise on the same trials.
    ow = [{"object_mask_threshold": 0.8, "PQ_known": 40.0, "PQ_unk": 10.0},
          {"object_mask_threshold": 0.5, "PQ_known": 38.0, "PQ_unk": 14.0},
          {"object_mask_threshold": 0.3, "PQ_known": 36.0, "PQ_unk": 16.0}]
    assert owp.choose_open_world_threshold(ow) == 0.5 and owp.choose_object_threshold(ow) == 0.8
    # One sweep: both tools call hyp2former.experiments.tuning, which applies the rule.
    assert "protocol.choose_mining(trials)" in (REPO / "hyp2former" / "experiments" / "tuning.py").read_text()
    # The tools are thin command lines over library modules that call the one sweep.
    for tool, lib in (("paper_tables.py", "paper_plan.py"), ("tune_mining.py", "tuning_cli.py")):
        assert f"hyp2former.experiments.{lib[:-3]} import" in (REPO / "tools" / tool).read_text()
        text = (REPO / "hyp2former" / "experiments" / lib).read_text()
        assert "tuning.tune_top_k(" in text and "choose_mining" not in text


def test_open_world_and_extension_rows_choose_on_the_tuning_split_and_report_their_settings(monkeypatch, tmp_path):
    """A plan row with ``threshold: open_world`` or ``extension`` gets its own threshold / setting,
    chosen on val_open_tune only, and its report passes run with them; the table shows the claimed
    unknowns and each row's choice."""
    from hyp2former.experiments import tuning

    pt = _tool()
    plan = tmp_path / "plan.yaml"
    plan.write_text(
        "recipes:\n  hyp2former: {config: configs/shapes_ow/hyp2former_mnv2.yaml, seeds: [42]}\n"
        "tables:\n  table5:\n    title: T5\n    rows:\n"
        "      - {label: paper, recipe: hyp2former, mining: hierarchy}\n"
        "      - {label: ow, recipe: hyp2former, mining: hierarchy, threshold: open_world}\n"
        "      - {label: mq, recipe: hyp2former, mining: hierarchy, extension: mask_quality}\n"
        "      - {label: kr, recipe: hyp2former, mining: hierarchy, extension: known_rejection}\n")
    runs, tables = pt.load_plan(plan)
    seen = []

    def fake(model, mode, dataset, cache_dir=None, top_k=None, object_threshold=None, mining_opts=None, **kw):
        seen.append((mode, dataset, object_threshold, tuple(sorted((mining_opts or {}).items()))))
        t = object_threshold
        known = {0.8: 20.0, 0.7: 30.0, 0.6: 34.0, 0.5: 38.0, 0.4: 37.0, 0.3: 36.0}[t]
        unk = 0.0 if mode == "closed" else {0.8: 5.0, 0.7: 6.0, 0.6: 7.0, 0.5: 8.0, 0.4: 12.0, 0.3: 12.5}[t]
        opts = dict(mining_opts or {})
        if opts.get("MASK_QUALITY.MIN_SCORE") == 0.2 and opts.get("MASK_QUALITY.POWER") == 2.0:
            unk += 5.0
        if opts.get("KNOWN_REJECTION.MEASURE") == "leaf_distance" and opts.get("KNOWN_REJECTION.THRESHOLD") == 2.5:
            unk += 3.0
        m = {"PQ": known, "PQ_th": known, "PQ_st": known, "SQ": 80.0, "RQ": 50.0, "claimed_unknowns": 40 - unk,
             "claimed_unknowns/total": 100}
        if mode != "closed":
            m.update(PQ_unk=unk, SQ_unk=70.0, RQ_unk=unk, PQ_unk_within=unk, PQ_unk_outside=unk)
        return {"metrics": m, "s_per_image": 0.1}

    monkeypatch.setattr(owp, "evaluate", fake)
    monkeypatch.setattr(tuning, "leaf_distance_quantiles", lambda *a, **k: [1.5, 2.5])
    work = tmp_path / "work"
    out = pt.evaluate_run(runs[0], tables, work, tmp_path / "docs")
    rows = out["rows"]
    assert set(rows) == {"hierarchy", "hierarchy__open_world", "hierarchy__mask_quality",
                         "hierarchy__known_rejection"}
    # closed-known protocol: 0.5 (known PQ 38); open-world: (37 + 12) / 2 = 24.5 at 0.4 wins
    assert rows["hierarchy"]["object_threshold"] == 0.5 and rows["hierarchy__open_world"]["object_threshold"] == 0.4
    assert rows["hierarchy__mask_quality"]["mining_opts"] == {"MASK_QUALITY.POWER": 2.0, "MASK_QUALITY.MIN_SCORE": 0.2}
    assert rows["hierarchy__known_rejection"]["mining_opts"] == {"KNOWN_REJECTION.MEASURE": "leaf_distance",
                                                                "KNOWN_REJECTION.THRESHOLD": 2.5}
    assert rows["hierarchy__mask_quality"]["PQ_unk"] == 13.0 and rows["hierarchy"]["PQ_unk"] == 8.0
    assert rows["hierarchy__mask_quality"]["claimed_unknowns"] == 27.0
    ext = out["extension_tuning"]["hierarchy__known_rejection"]
    assert ext["trials"][0]["setting"] == {} and len(ext["trials"]) == 1 + len(tuning.ENTROPY_GRID) + 2
    # every choice on val_open_tune; the report splits run only with the chosen settings
    report = [s for s in seen if s[1] != pt.TUNE]
    assert {s[1] for s in report} == {pt.OPEN, pt.CLOSED}
    chosen = {(), (("MASK_QUALITY.MIN_SCORE", 0.2), ("MASK_QUALITY.POWER", 2.0)),
              (("KNOWN_REJECTION.MEASURE", "leaf_distance"), ("KNOWN_REJECTION.THRESHOLD", 2.5))}
    assert {s[3] for s in report} == chosen
    # ΔPQ of the open-world row is taken at its own threshold
    assert ("closed", pt.CLOSED, 0.4, ()) in seen
    result = {"tables": {"table5": {"title": "T5", "rows": [
        {**spec, "planned_seeds": 1, "summary": owp.seed_summary({42: rows[pt.row_key(spec)]}),
         "object_threshold": {42: rows[pt.row_key(spec)]["object_threshold"]},
         **({"extension_setting": {42: rows[pt.row_key(spec)]["mining_opts"]}} if spec.get("extension") else {})}
        for spec in tables["table5"]["rows"]]}}}
    md = markdown_tables(result, "cmd")
    assert "| mq | 1 of 1 | 13.0 |" in md and "| 27 |" in md
    assert "ow: s42: 8.0" not in md and "open-world threshold" in md
    assert "MASK_QUALITY.POWER 2, MASK_QUALITY.MIN_SCORE 0.2" in md


def test_plan_rows_with_a_bad_protocol_or_extension_are_refused(tmp_path):
    pt = _tool()
    for row, match in (("threshold: closed", "threshold"), ("extension: magic", "extension"),
                       ("extension: mask_quality", "not 'closed'")):
        plan = tmp_path / "plan.yaml"
        mining = "closed" if "not" in match else "hierarchy"
        plan.write_text("recipes:\n  h: {config: x.yaml, seeds: [1]}\ntables:\n  t:\n    title: T\n    rows:\n"
                        f"      - {{label: r, recipe: h, mining: {mining}, {row}}}\n")
        with pytest.raises(SystemExit, match=match):
            pt.load_plan(plan)


def test_a_keep_weights_run_publishes_fp16_weights_and_its_training_metrics(tmp_path):
    import torch

    pt = _tool()
    work, docs = tmp_path / "work", tmp_path / "docs"
    work.mkdir()
    torch.save({"model": {"w": torch.tensor([1.5, -2.25]), "n": torch.tensor([3])}, "optimizer": {}},
               work / "model_final.pth")
    (work / "metrics.json").write_text('{"iteration": 1, "total_loss": 2.0}\n')
    (work / "config.yaml").write_text("SEED: 42\n")
    pt.publish_run(pt.Run("hyp2former", 42, "c.yaml"), work, docs)
    assert not (docs / "runs" / "hyp2former_s42" / "model_final_fp16.pth").exists()  # off by default
    pt.publish_run(pt.Run("hyp2former", 42, "c.yaml", keep_weights=True), work, docs)
    rec = docs / "runs" / "hyp2former_s42"
    state = torch.load(rec / "model_final_fp16.pth", weights_only=False)
    assert set(state) == {"model"} and state["model"]["w"].dtype == torch.float16
    assert state["model"]["w"].tolist() == [1.5, -2.25] and state["model"]["n"].dtype == torch.long
    assert (rec / "train_metrics.json").read_text() == (work / "metrics.json").read_text()
    runs, _ = pt.load_plan(REPO / "docs" / "paper_tables_long" / "plan.yaml")
    assert all(r.keep_weights for r in runs)


def test_row_intervals_from_the_passes_per_image_sums_and_the_one_seed_cells():
    from test_tradeoff import _block

    def p(known, unknown, n, wobble=0.05):
        return {"per_image": _block(known, unknown, n, wobble)}

    closed, known, opened = p(62.0, 0.0, 40), p(61.0, 0.0, 40), p(55.0, 33.0, 60)
    iv = owp.row_intervals(closed, known, opened, resamples=300, seed=2)
    assert iv["resamples"] == 300
    for k in ("PQ_unk", "PQ_known", "PQ_known_open", "delta_PQ"):
        assert iv[k][0] < iv[k][1], k
    assert iv["PQ_unk"][0] < 33.0 < iv["PQ_unk"][1] and iv["PQ_known"][0] < 61.0 < iv["PQ_known"][1]
    assert iv["delta_PQ"][0] <= 1.0 <= iv["delta_PQ"][1]  # paired: closed minus the row's known PQ, about 1
    assert owp.row_intervals(closed, {"metrics": {}}, opened) is None  # a pass without per-image sums
    same = owp.row_intervals(known, known, opened, resamples=100)
    assert same["delta_PQ"] == [0.0, 0.0]
    s = owp.seed_summary({42: _row(33.0, 47.0)})
    result = {"tables": {"table5": {"title": "T5", "rows": [
        {"label": "a", "recipe": "baseline", "mining": "all_remaining", "planned_seeds": 1, "summary": s,
         "intervals": {42: iv}}]}}}
    md = markdown_tables(result, "cmd")
    assert f"| a | 1 of 1 | 33.0 [{iv['PQ_unk'][0]:.1f}, {iv['PQ_unk'][1]:.1f}] |" in md
    assert owp.format_interval(float("nan"), [1.0, 2.0]) == "—"
