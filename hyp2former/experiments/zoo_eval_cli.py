"""The main job (``make demo``): evaluate the shipped model zoo on ``shapes_ow`` v2 and draw it.

    python tools/zoo_eval.py [--output output/demo] [--num-vis 4] [--threads N]
        [--baseline NAME_OR_RUN_DIR] [--hyp2former NAME_OR_RUN_DIR]

``--baseline`` / ``--hyp2former`` default to the two zoo models; either may instead be a
training output folder of ``tools/train_net.py`` (its ``config.yaml`` and ``model_final.pth``),
e.g. to build the same tables for your own runs. Every setting comes from the model's config:
a zoo config holds the object threshold, mining mode and K chosen for it on ``val_open_tune``
(:mod:`hyp2former.model_zoo.settings`); the tool sets only each row's mining mode, and the
paper's K (``ceil(Q / 10)``) in the row that names it.

Threads: the demo spends a budget of torch threads, torch's default (which honours
``OMP_NUM_THREADS``) unless ``--threads N``. With two or more, the four (model, split) tasks
run in two processes with half of them each (``zoo_report.worker_plan``): a model this small
gains little from a second thread, and single-thread processes do not stall on each other's
thread barriers when another job shares the machine. With one, everything runs in this process.

1. Generates ``shapes_ow`` under ``$DETECTRON2_DATASETS`` on first use (a line per 10 % of
   each split).
2. Closed world: both models on ``val_closed`` (PQ/SQ/RQ of things, stuff, all; s/image).
3. The paper's Table 5 for ``shapes_ow`` from these weights (``hyp2former.experiments.
   protocol``): (no hierarchy, all_remaining) from the baseline, (hierarchy,
   all_remaining) and (hierarchy, hierarchy mining) from Hyp2Former; unknown PQ/SQ/RQ (all,
   within-taxonomy, out-of-taxonomy), known PQ on ``val_closed`` with mining on and on
   ``val_open``, ΔPQ, AUROC of ``s``, false unknowns on stuff / clutter / known things, and
   unknown recall per held-out class. Beside it, the mean ± sd over the seeds of
   ``docs/paper_tables/tables.json`` (stored metrics of ``make paper-tables``).
4. Pictures: overlays of ``val_open`` images (unknown in red) and one hierarchy-distance tree.
5. The results page (``results_page/index.html``, :mod:`hyp2former_eval.page`): every ``val_open``
   image's ground truth beside the baseline's (no hierarchy, all remaining) and Hyp2Former's (as
   its config ships it) overlays, sorted by the paired ΔPQ_unk; their predictions are kept in
   ``predictions/``.

Writes ``summary.json`` and ``summary.md`` (with the pictures) in the output folder. A line per
stage says what is being evaluated, on how many images, and how long it took; inside a stage,
detectron2's inference lines give the images done, the rate and the ETA every 5 s.
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from hyp2former_eval.command import command_parser, run_command

from .defaults import BASELINE, HYP2FORMER


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python tools/zoo_eval.py", __doc__)
    ap.add_argument("--output", default="output/demo")
    ap.add_argument("--num-vis", type=int, default=4)
    ap.add_argument("--baseline", default=BASELINE, help="zoo name or training output folder")
    ap.add_argument("--hyp2former", default=HYP2FORMER, help="zoo name or training output folder")
    ap.add_argument("--threads", type=int, default=0,
                    help="torch threads in all (default: torch's own, which honours OMP_NUM_THREADS)")
    return ap


def main(argv: list[str] | None = None) -> int:
    """``python tools/zoo_eval.py``: the exit status (bad input: one ``error:`` line, status 2)."""
    return run_command(parser(), _main, argv)


def _main(args: argparse.Namespace) -> int:
    import torch
    from detectron2.data import DatasetCatalog
    from detectron2.utils.logger import setup_logger

    from hyp2former_eval.page.cli import summary_line
    from hyp2former_eval.user_errors import CommandError

    from .. import jsonio, model_zoo
    from ..evaluation.progress import show_inference_progress
    from . import protocol as owp
    from .zoo_report import (
        BLAS_THREAD_VARS,
        CLOSED,
        KEYS,
        OPEN,
        anomaly_paired_to_first,
        fmt,
        markdown,
        paired_to_first,
        results_page,
        shipped_row,
        split_task,
        stored_seed_rows,
        table5_rows,
        worker_plan,
    )

    roles = {"baseline": args.baseline, "hyp2former": args.hyp2former}
    setup_logger(name="hyp2former")
    logging.getLogger("hyp2former").setLevel(logging.WARNING)
    show_inference_progress()
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    missing = [n for n in roles.values() if not Path(n).is_dir() and n not in model_zoo.list_models()]
    if missing:
        raise CommandError(f"{missing}: neither packaged zoo models ({model_zoo.list_models()}) nor training "
                           "output folders")
    os.environ.setdefault("HYP2FORMER_PROGRESS", "1")
    print("[demo] shapes_ow v2 under $DETECTRON2_DATASETS (generated on first use, ~1 min)", flush=True)
    for split in (CLOSED, OPEN):
        DatasetCatalog.get(split)  # generated here, before any worker reads it
    table5 = table5_rows(args.hyp2former)
    # the results page compares the baseline's row with Hyp2Former as shipped, on val_open
    page_rows = {"baseline": 0, "hyp2former": shipped_row(table5, args.hyp2former)}
    pred_root = out / "predictions"
    for role, i in page_rows.items():
        table5[i] = dict(table5[i], predictions_dir=str(pred_root / role))
    thresholds = {role: float(owp.model_config(name).MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD)
                  for role, name in roles.items()}
    budget = args.threads or torch.get_num_threads()
    processes, threads = worker_plan(budget)
    print(f"[demo] {budget} torch thread(s): {processes} processes of {threads} thread(s), one (model, split) each"
          if processes > 1 else f"[demo] {budget} torch thread(s), one process", flush=True)
    # Longest first, so that two processes finish together; the network runs once per (model, split).
    tasks = {(role, split): dict(role=role, name=name, split=split, specs=[s for s in table5 if s["model"] == role],
                                 threads=threads if (processes > 1 or args.threads) else 0,
                                 pictures_dir=str(out) if (role, split) == ("hyp2former", OPEN) and args.num_vis > 0
                                 else None, num_vis=args.num_vis, tagged=processes > 1)
             for role, split in (("hyp2former", OPEN), ("baseline", OPEN), ("hyp2former", CLOSED),
                                 ("baseline", CLOSED))
             for name in [roles[role]]}

    def make_page(workers: int | None) -> dict:
        print("[demo] results page: the baseline against Hyp2Former on val_open, image by image", flush=True)
        made = results_page(out, {"baseline": pred_root / "baseline", "hyp2former": pred_root / "hyp2former"},
                            workers=workers)
        print(summary_line(made), flush=True)
        return made

    def road_anomaly_view(opened: dict) -> list[dict | None]:
        """Table 5's road-anomaly view from the val_open results ``{role: task result}``: each
        row's pass, in table5's order."""
        rows = {role: iter(r["passes"]) for role, r in opened.items()}
        return anomaly_paired_to_first([next(rows[spec["model"]]) for spec in table5])

    if processes > 1:
        ctx = multiprocessing.get_context("spawn")
        # numpy's BLAS (the evaluator's overlap products) would start its own pool of one thread
        # per core in each worker; a worker's share of the budget is `threads`. Variables the
        # user set are kept; the workers read them when they start.
        saved = {k: os.environ.get(k) for k in BLAS_THREAD_VARS}
        for k in BLAS_THREAD_VARS:
            os.environ.setdefault(k, str(threads))
        try:
            with ProcessPoolExecutor(max_workers=processes, mp_context=ctx) as pool:
                futures = {key: pool.submit(split_task, **t) for key, t in tasks.items()}
                # the page and the road-anomaly view need only the val_open results: they are made
                # here while the last val_closed task still runs (the core of the first worker to
                # finish is free then)
                opened = {role: futures[role, OPEN].result() for role in ("hyp2former", "baseline")}
                page = make_page(workers=None)
                anomaly = road_anomaly_view(opened)
                done = {key: f.result() for key, f in futures.items()}
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
    else:
        done = {key: split_task(**t) for key, t in tasks.items()}
        page = make_page(workers=None)
        anomaly = road_anomaly_view({role: done[role, OPEN] for role in ("hyp2former", "baseline")})
    summary: dict = {"models": {}, "table5": []}
    for role, name in roles.items():
        r = done[role, CLOSED]["closed"]
        summary["models"][name] = {"val_closed": {k: r["metrics"][k] for k in KEYS},
                                   "object_mask_threshold": thresholds[role],
                                   "infer_s_per_image": r["s_per_image"],
                                   "train_info": None if Path(name).is_dir() else model_zoo.zoo.train_info(name)}
    passes = {key: iter(v["passes"]) for key, v in done.items()}  # each task's passes, in table5's order
    row_passes = []
    for spec in table5:
        role = spec["model"]
        known, opened = next(passes[role, CLOSED]), next(passes[role, OPEN])
        row_passes.append((known, opened))
        entry = {**spec, "model": roles[role], **owp.row(done[role, CLOSED]["closed"], known, opened),
                 "intervals": owp.row_intervals(done[role, CLOSED]["closed"], known, opened)}
        summary["table5"].append(entry)
        print(f"[demo] Table 5 row ({spec['row']}): PQ_unk {entry['PQ_unk']:.1f}, PQ_known {entry['PQ_known']:.1f}, "
              f"AUROC s {fmt(entry['AUROC_s'])}", flush=True)
    summary["table5_paired"] = paired_to_first(row_passes)
    summary["table5_anomaly"] = anomaly
    summary["seeds_table5"] = stored_seed_rows()
    first = summary["models"][args.baseline]
    summary["val_closed"] = first["val_closed"]
    summary["infer_s_per_image"] = first["infer_s_per_image"]
    if done["hyp2former", OPEN]["pictures"] is not None:
        summary["pictures"] = done["hyp2former", OPEN]["pictures"]
    summary["results_page"] = {"href": "results_page/index.html", "images": page["images"],
                               "title": "Hyp2Former against the baseline on val_open",
                               "draw_s": round(page["draw_s"], 1), "bytes": page["bytes"]}
    (out / "summary.json").write_text(jsonio.dumps(summary, indent=2, default=str))
    md = markdown(summary)
    (out / "summary.md").write_text(md)
    print(md.split("## Pictures")[0])
    print(f"[demo] wrote {out / 'summary.json'} and {out / 'summary.md'}")
    return 0
