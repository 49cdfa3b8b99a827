"""The paper's ablations on ``shapes_ow`` v2, trained and evaluated by one command.

    python tools/paper_tables.py [--jobs 2] [--threads 1] [--runs baseline_s42,...]
        [--train-only | --eval-only] [--plan docs/paper_tables/plan.yaml]

(``make paper-tables`` runs it with the defaults.) The plan file lists the recipes, their seeds,
the training order and the tables. For every run ``<recipe>_s<seed>``, in the plan's order:

1. **Train** ``tools/train_net.py --config-file <recipe> SEED <seed> OUTPUT_DIR
   output/paper_tables/<run>`` (``--jobs`` runs at once, ``--threads`` torch threads each),
   skipping a run whose ``model_final.pth`` and ``train_done.json`` exist and continuing an
   interrupted one with ``--resume`` from its ``last_checkpoint``. A finished run's
   ``config.yaml``, ``log.txt`` and ``train_info.json`` are copied to
   ``docs/paper_tables/runs/<run>/``, ready to commit as it lands. A run that is not in
   ``output/`` but has a committed record there (trained earlier, possibly on
   another machine) is not trained again.
2. **Evaluate** every finished run with each mining mode its tables need (plus ``closed``), on
   ``val_closed`` and ``val_open``; each result is cached in ``output/paper_tables/<run>/eval/``
   and collected into ``docs/paper_tables/runs/<run>/metrics.json`` (a recorded run whose
   weights are not here enters the tables from that file). The mining settings are the
   config's (the paper's values and rules, β = 1 here), except for the ``hierarchy_tuned`` mode,
   whose K is chosen per run on ``val_open_tune`` (:func:`tune_top_k`, trials recorded); every
   run's object-mask threshold is chosen on ``val_open_tune`` too (:func:`tune_object_threshold`)
   and used in all its passes; none is read from ``val_open`` or ``val_closed``.
3. **Tables**: ``docs/paper_tables/tables.md`` and ``tables.json`` with, per row, mean ± sd over
   the finished seeds and the per-seed values; a row with fewer seeds than planned says so. A
   row of one seed whose evaluation kept per-image statistics (``per_image.json.gz`` beside its
   ``metrics.json``) shows the 95 % bootstrap interval over images of each PQ instead; runs
   recorded without them (their weights not kept) cannot have one. ``--eval-records``
   evaluates again the recorded runs that keep fp16 weights.

Interrupting the command loses at most the iterations since each run's last checkpoint.

The plan runner (this module) holds the command and its steps: the plan file, training every
run, the tuning on ``val_open_tune``, evaluation and the tables. It runs in a checkout (it starts
``tools/train_net.py`` and writes under ``docs/``).
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from hyp2former_eval.command import command_parser, run_command
from hyp2former_eval.user_errors import CommandError

from .. import jsonio
from ..lazy import lazy_module

# The model code loads when a plan runs, not for --help (hyp2former_eval.early_help).
owp = lazy_module("hyp2former.experiments.protocol")
tuning = lazy_module("hyp2former.experiments.tuning")
table_text = lazy_module("hyp2former.experiments.tables")

REPO = Path(__file__).resolve().parents[2]  # the checkout (tools/, docs/, output/)


@dataclass(frozen=True)
class Run:
    recipe: str
    seed: int
    config: str
    keep_weights: bool = False  # the recipe's ``keep_weights``: publish fp16 weights with the record

    @property
    def name(self) -> str:
        return f"{self.recipe}_s{self.seed}"


def load_plan(path: Path) -> tuple[list[Run], dict]:
    """Runs in training order and the table specs of a plan file; checks that they agree."""
    plan = yaml.safe_load(path.read_text())
    runs = {f"{r}_s{s}": Run(r, int(s), spec["config"], bool(spec.get("keep_weights", False)))
            for r, spec in plan["recipes"].items() for s in spec["seeds"]}
    order = plan.get("order") or list(runs)
    unknown = [n for n in order if n not in runs]
    if unknown:
        raise SystemExit(f"{path}: order names runs that no recipe defines: {unknown}")
    order += [n for n in runs if n not in order]
    for t, spec in plan["tables"].items():
        for row in spec["rows"]:
            where = f"{path}: table {t} row {row['label']!r}"
            if row["recipe"] not in plan["recipes"]:
                raise SystemExit(f"{where} names unknown recipe {row['recipe']!r}")
            if row.get("threshold", "closed_known") not in tuning.PROTOCOLS:
                raise SystemExit(f"{where}: threshold must be one of {sorted(tuning.PROTOCOLS)}, "
                                 f"got {row['threshold']!r}")
            if row.get("extension") and row["extension"] not in tuning.EXTENSIONS:
                raise SystemExit(f"{where}: extension must be one of {tuning.EXTENSIONS}, got {row['extension']!r}")
            if (row.get("extension") or row.get("threshold") == "open_world") and row["mining"] == "closed":
                raise SystemExit(f"{where}: an extension or the open-world threshold needs a mining mode, not 'closed'")
    return [runs[n] for n in order], plan["tables"]


def row_key(spec: dict) -> str:
    """Where a table row's results sit in a run's ``metrics.json`` ``rows``: the mining mode, then
    ``__open_world`` (the open-world threshold protocol) and ``__<extension>`` where the row sets them."""
    key = spec["mining"]
    if spec.get("threshold", "closed_known") == "open_world":
        key += "__open_world"
    if spec.get("extension"):
        key += "__" + spec["extension"]
    return key


def run_state(work: Path) -> str:
    """``done``, ``partial`` (a checkpoint to resume) or ``new``."""
    if (work / "model_final.pth").is_file() and (work / "train_done.json").is_file():
        return "done"
    if (work / "last_checkpoint").is_file():
        return "partial"
    return "new"


def recorded(run: Run, docs: Path) -> dict | None:
    """The committed metrics of a run finished earlier, on this machine or another one.

    ``docs/paper_tables/runs/<run>/`` holds them with the run's config, log and train_info once
    the run is trained and evaluated. The weights stay in ``output/`` (not committed), so on a
    fresh clone such a run is not trained again: its record is the result. Delete the folder
    to train and evaluate it again.
    """
    d = docs / "runs" / run.name
    if not all((d / f).is_file() for f in ("metrics.json", "train_info.json", "log.txt", "config.yaml")):
        return None

    rec = json.loads((d / "metrics.json").read_text())
    for r in rec.get("rows", {}).values():  # strict JSON writes NaN (no AUROC without a branch) as null
        r.update(jsonio.nan_for_null({k: v for k, v in r.items() if k != "unknown_recall"}))
    return rec


def train_command(run: Run, work: Path, resume: bool) -> list[str]:
    cmd = [sys.executable, "-W", "ignore", str(REPO / "tools" / "train_net.py"), "--config-file",
           str(REPO / run.config)]
    if resume:
        cmd.append("--resume")
    return cmd + ["SEED", str(run.seed), "OUTPUT_DIR", str(work)]


def _git_commit() -> str:
    """The code's commit (with ``+dirty`` when the working tree has changes), or ``unknown``."""
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO,
                               capture_output=True, text=True, check=True).stdout.strip()
        return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def publish_run(run: Run, work: Path, docs: Path) -> None:
    """Copy a run's config, log and train_info beside its metrics in ``docs``; its resume
    snapshot (if any) is no longer needed. A ``keep_weights`` recipe's run also gets its final
    weights as fp16 (``model_final_fp16.pth``, the model alone, as a zoo entry stores them) and
    its training metrics (``train_metrics.json``), so that another machine can package it
    (``tools/package_zoo_model.py --run`` that folder)."""
    dst = docs / "runs" / run.name
    dst.mkdir(parents=True, exist_ok=True)
    for f in ("config.yaml", "log.txt", "train_info.json"):
        if (work / f).is_file():
            shutil.copyfile(work / f, dst / f)
    if run.keep_weights and (work / "model_final.pth").is_file():
        import torch

        state = torch.load(work / "model_final.pth", map_location="cpu", weights_only=False)["model"]
        torch.save({"model": {k: v.half() if v.is_floating_point() else v for k, v in state.items()}},
                   dst / "model_final_fp16.pth")
        shutil.copyfile(work / "metrics.json", dst / "train_metrics.json")
    shutil.rmtree(docs / "resume" / run.name, ignore_errors=True)


SNAPSHOT_FILES = ("last_checkpoint", "config.yaml", "log.txt", "metrics.json", "started.json")


def snapshot_partial(run: Run, work: Path, docs: Path) -> Path | None:
    """Copy an interrupted run's last checkpoint, with its log, config, metrics and the command
    that continues it, to ``docs/resume/<run>/`` (to commit, so that another machine resumes
    it); ``None`` if the run has no checkpoint."""
    if run_state(work) != "partial":
        return None
    ckpt = work / (work / "last_checkpoint").read_text().strip()
    dst = docs / "resume" / run.name
    shutil.rmtree(dst, ignore_errors=True)
    dst.mkdir(parents=True)
    shutil.copyfile(ckpt, dst / ckpt.name)
    for f in SNAPSHOT_FILES:
        if (work / f).is_file():
            shutil.copyfile(work / f, dst / f)
    cmd = train_command(run, work, resume=True)
    started = json.loads((work / "started.json").read_text()) if (work / "started.json").is_file() else {}
    (dst / "command.json").write_text(json.dumps({
        "command": " ".join(["python"] + cmd[3:]).replace(str(REPO) + "/", ""),
        "checkpoint": ckpt.name, "git_commit_at_start": started.get("git_commit", "unknown"),
        "git_commit_at_snapshot": _git_commit()}, indent=2) + "\n")
    return dst


def restore_snapshot(run: Run, work: Path, docs: Path) -> bool:
    """Put a committed resume snapshot of ``run`` into its empty work folder; True if done."""
    src = docs / "resume" / run.name
    if run_state(work) != "new" or not (src / "last_checkpoint").is_file():
        return False
    work.mkdir(parents=True, exist_ok=True)
    for f in src.iterdir():
        if f.name != "command.json":
            shutil.copyfile(f, work / f.name)
    print(f"[paper-tables] {run.name}: restored its checkpoint from {src}", flush=True)
    return True


def train_all(runs: list[Run], work_root: Path, docs: Path, jobs: int, threads: int) -> None:
    """Train the runs that are not done, ``jobs`` at a time (subprocesses)."""
    # Interrupted runs first (plan order among them): their checkpoints are progress that a new
    # machine would lose, and finishing them first keeps at most `jobs` partial runs on disk.
    resume, start = [], []
    for r in runs:
        restore_snapshot(r, work_root / r.name, docs)
        state = run_state(work_root / r.name)
        if state == "done":
            publish_run(r, work_root / r.name, docs)
        elif state == "partial":
            resume.append(r)
        elif recorded(r, docs) is not None:
            print(f"[paper-tables] {r.name}: trained earlier, recorded in {docs / 'runs' / r.name} "
                  "(delete that folder to train it again)", flush=True)
        else:
            start.append(r)
    todo = resume + start
    active: list[tuple[Run, subprocess.Popen, float, list[str], str]] = []
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    while todo or active:
        while todo and len(active) < jobs:
            run = todo.pop(0)
            work = work_root / run.name
            work.mkdir(parents=True, exist_ok=True)
            state = run_state(work)
            cmd = train_command(run, work, resume=state == "partial")
            print(f"[paper-tables] train {run.name} ({'resume' if state == 'partial' else 'start'}): "
                  f"{' '.join(cmd[3:])}", flush=True)
            if not (work / "started.json").is_file():  # the code the run starts with, kept with its snapshots
                (work / "started.json").write_text(json.dumps({"git_commit": _git_commit(),
                                                               "command": " ".join(cmd[3:])}, indent=2))
            out = open(work / "stdout.txt", "a")
            active.append((run, subprocess.Popen(cmd, cwd=REPO, env=env, stdout=out, stderr=subprocess.STDOUT),
                           time.time(), cmd, _git_commit()))  # the code the run starts with
        time.sleep(5)
        for item in list(active):
            run, proc, start, cmd, commit = item
            if proc.poll() is None:
                continue
            active.remove(item)
            work = work_root / run.name
            if proc.returncode != 0:
                print(f"[paper-tables] {run.name} failed (exit {proc.returncode}); see {work / 'stdout.txt'}",
                      flush=True)
                continue
            info = {"command": " ".join(["OMP_NUM_THREADS=" + str(threads), "python"] + cmd[3:]).replace(
                        str(REPO) + "/", ""),
                    "seed": run.seed, "config": run.config,
                    "wall_s_last_segment": round(time.time() - start, 1),
                    "segments": (work / "log.txt").read_text().count("Starting training from iteration")
                    if (work / "log.txt").is_file() else 1,
                    "threads": threads, "concurrent_jobs": jobs, "git_commit_at_start": commit}
            (work / "train_done.json").write_text(json.dumps(info, indent=2))
            (work / "train_info.json").write_text(json.dumps(info, indent=2))
            publish_run(run, work, docs)
            print(f"[paper-tables] {run.name} finished in {info['wall_s_last_segment']:.0f} s", flush=True)


CLOSED, OPEN, TUNE = "shapes_ow_val_closed", "shapes_ow_val_open", "shapes_ow_val_open_tune"
# The ``hierarchy_tuned`` mining mode: hierarchy mining with the K of the tuning grid that gives
# the highest unknown PQ on val_open_tune, chosen per run; every run's object-mask threshold is
# chosen on val_open_tune too (hyp2former.experiments.tuning); val_open is only read with them.
TUNED = "hierarchy_tuned"


def tune_object_threshold(work: Path, cache: Path) -> dict:
    """Choose the run's object-mask threshold on val_open_tune; returns the trials and the choice."""

    rec = tuning.tune_object_threshold(str(work), TUNE, cache=cache, log=lambda *a: None)
    return {"split": TUNE, "mode": "closed", "grid": rec["grid"], "rule": rec["rule"], "trials": rec["trials"],
            "chosen_object_mask_threshold": rec["chosen"]["object_mask_threshold"]}


def tune_top_k(work: Path, cache: Path, object_threshold: float | None = None) -> dict:
    """Choose K for ``hierarchy_tuned`` on val_open_tune; returns the trials and the choice."""

    rec = tuning.tune_top_k(str(work), TUNE, object_threshold=object_threshold, cache=cache, log=lambda *a: None)
    return {"split": TUNE, "grid": rec["grid"], "rule": rec["rule"], "trials": rec["trials"],
            "chosen_top_k": rec["chosen"]["top_k"]}


def _quiet(*_args) -> None:
    """The tuning's log, silenced (its records hold every trial)."""


def _variants(tables: dict, recipe: str) -> dict[str, dict]:
    """The distinct rows of ``recipe`` in the tables, by :func:`row_key`."""
    return {row_key(r): r for t in tables.values() for r in t["rows"] if r["recipe"] == recipe}


def evaluate_run(run: Run, tables: dict, work: Path, docs: Path, cache: Path | None = None) -> dict:
    """Every pass the tables need for one finished run (cached); writes its metrics.json, and
    the report passes' per-image PQ sums to ``per_image.json.gz`` beside it (each row's
    ``intervals``: bootstrap intervals from them, :func:`~.protocol.row_intervals`).

    ``work``: the run's folder (a training output folder, or a published record that keeps its
    weights); ``cache``: where the passes are cached (default ``work/eval``).

    Each row's settings are chosen on val_open_tune: the object threshold by the closed-known
    protocol (or, in ``threshold: open_world`` rows, by the open-world one for the row's mode),
    K for ``hierarchy_tuned``, and an extension's setting for ``extension`` rows."""

    cache = cache or work / "eval"
    threshold = tune_object_threshold(work, cache)
    t = threshold["chosen_object_mask_threshold"]
    passes = {"closed__val_closed": owp.evaluate(str(work), "closed", CLOSED, cache, object_threshold=t)}
    k_tuning, open_world, extensions, rows = None, {}, {}, {}
    for key, spec in sorted(_variants(tables, run.recipe).items()):
        mining = spec["mining"]
        mode = "hierarchy" if mining == TUNED else mining
        k = None
        if mining == TUNED:
            k_tuning = k_tuning or tune_top_k(work, cache, t)
            k = k_tuning["chosen_top_k"]
        t_row = t
        if spec.get("threshold") == "open_world":
            ow_key = mode if k is None else f"{mode}_k{k}"
            if ow_key not in open_world:
                open_world[ow_key] = tuning.tune_object_threshold(str(work), TUNE, cache=cache, log=_quiet,
                                                                  open_world_mode=mode, top_k=k)
            t_row = open_world[ow_key]["chosen"]["object_mask_threshold"]
        opts = None
        if spec.get("extension"):
            extensions[key] = tuning.tune_extension(str(work), spec["extension"], mode, TUNE, object_threshold=t_row,
                                                    top_k=k, cache=cache, log=_quiet)
            opts = extensions[key]["chosen"] or None
        closed_pass = passes["closed__val_closed"]
        if t_row != t:  # ΔPQ at the row's own threshold
            closed_pass = passes[f"closed_t{t_row:g}__val_closed"] = owp.evaluate(
                str(work), "closed", CLOSED, cache, object_threshold=t_row)
        passes[f"{key}__val_closed"] = owp.evaluate(str(work), mode, CLOSED, cache, top_k=k, object_threshold=t_row,
                                                     mining_opts=opts)
        passes[f"{key}__val_open"] = owp.evaluate(str(work), mode, OPEN, cache, top_k=k, diagnostics=True,
                                                   object_threshold=t_row, mining_opts=opts)
        rows[key] = {**owp.row(closed_pass, passes[f"{key}__val_closed"], passes[f"{key}__val_open"]),
                     "object_threshold": t_row, "top_k": k, "mining_opts": opts or {},
                     "intervals": owp.row_intervals(closed_pass, passes[f"{key}__val_closed"],
                                                    passes[f"{key}__val_open"])}
    out = {"run": run.name, "recipe": run.recipe, "seed": run.seed, "config": run.config,
           "passes": {k: {"metrics": v["metrics"], "s_per_image": v["s_per_image"],
                          "forward_reused": v.get("forward_reused", False)} for k, v in passes.items()},
           "rows": rows}
    out["object_threshold_tuning"] = threshold
    if k_tuning is not None:
        out["tuning"] = k_tuning
    if open_world:
        out["open_world_threshold_tuning"] = open_world
    if extensions:
        out["extension_tuning"] = extensions
    dst = docs / "runs" / run.name
    dst.mkdir(parents=True, exist_ok=True)

    (dst / "metrics.json").write_text(jsonio.dumps(out, indent=2, sort_keys=True))
    with gzip.open(dst / "per_image.json.gz", "wt") as f:  # the evaluation's per-image record
        f.write(jsonio.dumps({k: v.get("per_image") for k, v in passes.items()}))
    return out


def evaluate_and_tabulate(runs: list[Run], tables: dict, work_root: Path, docs: Path, plan: Path,
                          eval_records: bool = False) -> dict:
    """Evaluate the finished runs and write ``tables.md`` / ``tables.json`` in ``docs``.
    ``eval_records``: a recorded run whose record keeps its weights (``model_final_fp16.pth``)
    but whose weights are not in ``work_root`` is evaluated again from the record's weights
    (the per-image sums and intervals come with it)."""

    per_run = {}
    for run in runs:
        work = work_root / run.name
        record = docs / "runs" / run.name
        if run_state(work) == "done":
            publish_run(run, work, docs)
            print(f"[paper-tables] evaluate {run.name}", flush=True)
            per_run[run.name] = evaluate_run(run, tables, work, docs)
        elif eval_records and (record / "model_final_fp16.pth").is_file() and recorded(run, docs) is not None:
            print(f"[paper-tables] evaluate {run.name} from its record's fp16 weights", flush=True)
            per_run[run.name] = evaluate_run(run, tables, record, docs, cache=work / "eval_record")
        elif (rec := recorded(run, docs)) is not None:
            print(f"[paper-tables] {run.name}: weights not here, metrics from its record", flush=True)
            missing = [m for m in _variants(tables, run.recipe) if m not in rec["rows"]]
            if missing:
                print(f"[paper-tables] {run.name}: its record has no {missing} rows (evaluated by older "
                      "code); those rows leave it out", flush=True)
            per_run[run.name] = rec
        else:
            print(f"[paper-tables] {run.name}: not finished, left out of the tables", flush=True)
    planned = {}
    for r in runs:
        planned.setdefault(r.recipe, []).append(r.seed)
    per_run_threshold = {(m["recipe"], m["seed"]): m["object_threshold_tuning"]["chosen_object_mask_threshold"]
                         for m in per_run.values() if "object_threshold_tuning" in m}
    result = {"plan": str(plan.relative_to(REPO)) if plan.is_relative_to(REPO) else str(plan), "tables": {}}
    for tname, t in tables.items():
        rows = []
        for spec in t["rows"]:
            seeds = planned.get(spec["recipe"], [])
            key = row_key(spec)
            got = {m["seed"]: m["rows"][key] for m in per_run.values()
                   if m["recipe"] == spec["recipe"] and key in m["rows"]}
            row = {**spec, "planned_seeds": len(seeds), "summary": owp.seed_summary(got),
                   "intervals": {seed: r["intervals"] for seed, r in got.items() if r.get("intervals")},
                   "object_threshold": {seed: r.get("object_threshold", per_run_threshold[spec["recipe"], seed])
                                        for seed, r in got.items()
                                        if "object_threshold" in r or (spec["recipe"], seed) in per_run_threshold}}
            if spec.get("extension"):
                row["extension_setting"] = {seed: r.get("mining_opts", {}) for seed, r in got.items()}
            if spec["mining"] == TUNED:
                row["chosen_top_k"] = {m["seed"]: m["tuning"]["chosen_top_k"] for m in per_run.values()
                                       if m["recipe"] == spec["recipe"] and "tuning" in m}
            rows.append(row)
        result["tables"][tname] = {"title": t["title"], "rows": rows, **({"note": t["note"]} if t.get("note") else {})}
    docs.mkdir(parents=True, exist_ok=True)

    (docs / "tables.json").write_text(jsonio.dumps(result, indent=2, sort_keys=True, default=str))

    command = "python tools/paper_tables.py"
    if result["plan"] != "docs/paper_tables/plan.yaml":  # another plan: the flags that make it
        command += f" --plan {result['plan']} --work {work_root} --docs {docs}"
    if eval_records:
        command += " --eval-only --eval-records"
    (docs / "tables.md").write_text(table_text.markdown_tables(result, command))
    print(f"[paper-tables] wrote {docs / 'tables.md'} and {docs / 'tables.json'}", flush=True)
    return result


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python tools/paper_tables.py", __doc__)
    ap.add_argument("--plan", default=str(REPO / "docs" / "paper_tables" / "plan.yaml"))
    ap.add_argument("--work", default=str(REPO / "output" / "paper_tables"), help="training output folders")
    ap.add_argument("--docs", default=str(REPO / "docs" / "paper_tables"), help="committed tables and run records")
    ap.add_argument("--jobs", type=int, default=2, help="training runs at once")
    ap.add_argument("--threads", type=int, default=1, help="torch threads per training run")
    ap.add_argument("--runs", default="", help="comma-separated run names (default: all, in plan order)")
    ap.add_argument("--train-only", action="store_true")
    ap.add_argument("--eval-only", action="store_true", help="evaluate finished runs and write the tables")
    ap.add_argument("--eval-records", action="store_true",
                    help="also evaluate again the recorded runs whose record keeps fp16 weights (the long plan's "
                         "pair): their rows gain the per-image statistics and bootstrap intervals")
    ap.add_argument("--snapshot", action="store_true",
                    help="only copy each interrupted run's last checkpoint, log and command to DOCS/resume/ "
                         "(to commit; the command continues them from there on another machine)")
    return ap


def main(argv: list[str] | None = None) -> int:
    """``python tools/paper_tables.py``: the exit status (bad input: one ``error:`` line, status 2)."""
    return run_command(parser(), _main, argv)


def _main(args: argparse.Namespace) -> int:
    runs, tables = load_plan(Path(args.plan))
    planned = list(runs)
    if args.runs:
        wanted = args.runs.split(",")
        missing = [w for w in wanted if w not in {r.name for r in runs}]
        if missing:
            raise CommandError(f"unknown runs {missing}; the plan has {[r.name for r in runs]}")
        runs = [r for r in runs if r.name in wanted]
    work, docs = Path(args.work), Path(args.docs)
    if args.snapshot:
        for r in runs:
            dst = snapshot_partial(r, work / r.name, docs)
            print(f"[paper-tables] {r.name}: " + (f"snapshot in {dst}" if dst else "nothing to snapshot"), flush=True)
        return 0
    if not args.eval_only:
        train_all(runs, work, docs, args.jobs, args.threads)
    if not args.train_only:
        evaluate_and_tabulate(planned, tables, work, docs, Path(args.plan), eval_records=args.eval_records)
    return 0
