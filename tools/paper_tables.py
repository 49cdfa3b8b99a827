#!/usr/bin/env python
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
"""

from __future__ import annotations

import argparse
from pathlib import Path

import thread_policy  # noqa: F401  (first: the OpenMP wait policy, before torch loads)

import hyp2former.quiet  # noqa: F401  (before detectron2: fvcore's import-time notices)

from hyp2former.experiments.paper_plan import REPO, evaluate_and_tabulate, load_plan, snapshot_partial, train_all


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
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
    args = ap.parse_args()
    runs, tables = load_plan(Path(args.plan))
    planned = list(runs)
    if args.runs:
        wanted = args.runs.split(",")
        missing = [w for w in wanted if w not in {r.name for r in runs}]
        if missing:
            raise SystemExit(f"unknown runs {missing}; the plan has {[r.name for r in runs]}")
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


if __name__ == "__main__":
    raise SystemExit(main())
