#!/usr/bin/env python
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

Writes ``summary.json`` and ``summary.md`` (with the pictures) in the output folder. A line per
stage says what is being evaluated, on how many images, and how long it took; inside a stage,
detectron2's inference lines give the images done, the rate and the ETA every 5 s.
"""

from __future__ import annotations

import thread_policy  # noqa: F401  (first: the OpenMP wait policy, before torch loads)

import hyp2former.quiet  # noqa: F401  (before detectron2: fvcore's import-time notices)

from hyp2former.experiments.zoo_report import main
from hyp2former.user_errors import run_tool

if __name__ == "__main__":
    raise SystemExit(run_tool(main))  # bad input: one error line (--debug: the traceback)
