"""Hyp2Former's evaluation core: open-set panoptic quality of COCO-panoptic files, its intervals
and its table, with NumPy and OpenCV alone (no torch, no detectron2).

``import hyp2former`` registers the model and the datasets with detectron2, so nothing under
``hyp2former`` can be imported without the training environment; the core therefore is a
package of its own, which ``hyp2former.evaluation`` (the detectron2 evaluator) adapts and a CI
job runs alone::

    python -m hyp2former_eval --gt-json GT.json --gt-folder GT_PNGS --pred-json PRED.json \\
        --pred-folder PRED_PNGS --min PQ_unk=25

Modules, one responsibility each: :mod:`.pq` (panopticapi's matching of one image),
:mod:`.report` (the open-set accumulator and its report), :mod:`.ground_truth` (the one check of
a GT map), :mod:`.bootstrap` (intervals), :mod:`.table` (the one table), :mod:`.files` (scoring
PNG folders in worker processes), :mod:`.cli` (the command), :mod:`.command` and
:mod:`.user_errors` (the shape and the error convention of every Hyp2Former command),
:mod:`.jsonio` (strict JSON), :mod:`.anomaly` (SegmentMeIfYouCan's metrics), :mod:`.drawing`
(the runtime's OpenCV overlays) and the results page: :mod:`.page` (building it),
:mod:`.page_data` (its numbers), :mod:`.page_draw` (its pictures; detectron2's Visualizer where
installed), :mod:`.page_html` (the static file) and :mod:`.page_cli` (``tools/results_page.py``).
"""

from __future__ import annotations

import importlib

# The public names and the module that holds each, imported on first use (PEP 562): importing a
# light module of the package (``hyp2former_eval.command``, which every tool's thread policy and
# ``--help`` take) loads neither NumPy nor OpenCV.
_HOME = {
    "Bootstrap": "bootstrap", "BootstrapInputError": "bootstrap", "ImageStats": "bootstrap",
    "evaluate_files": "files", "read_id_png": "files", "score_files": "files",
    "PanopticFilesError": "ground_truth", "check_ground_truth": "ground_truth",
    "PQStat": "pq", "match_image": "pq", "overlaps": "pq", "pq_image": "pq",
    "OpenSetAccumulator": "report", "OpenSetSpec": "report",
    "EOPSN_ROWS": "table", "OPEN_SET_ROWS": "table", "format_table": "table",
}

__all__ = sorted(_HOME)


def __getattr__(name: str):
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_HOME[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOME))
