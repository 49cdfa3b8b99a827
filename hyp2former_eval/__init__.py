"""Hyp2Former's evaluation core: open-set panoptic quality of COCO-panoptic files, its intervals
and its table, with NumPy and OpenCV alone (no torch, no detectron2).

``import hyp2former`` registers the model and the datasets with detectron2, so nothing under
``hyp2former`` can be imported without the training environment; the core therefore is a
package of its own, which ``hyp2former.evaluation`` (the detectron2 evaluator) adapts and a CI
job runs alone::

    python -m hyp2former_eval --gt-json GT.json --gt-folder GT_PNGS --pred-json PRED.json \\
        --pred-folder PRED_PNGS --min PQ_unk=25

Three kinds of module, each importing only the ones listed before it (``tests/test_structure.py``
checks the order, function-level imports included):

- the shared base: :mod:`.user_errors` and :mod:`.command` (the error convention and the shape of
  every Hyp2Former command; :mod:`.early_help`), :mod:`.jsonio` (strict JSON), :mod:`.intervals`,
  :mod:`.table` (the one list of the PQ totals and the one table), :mod:`.drawing` (the
  runtime's OpenCV overlays);
- the scoring core, in the order an evaluation runs: :mod:`.files` (reading the files),
  :mod:`.pq` (panopticapi's matching of one image), :mod:`.ground_truth` (the one check of a GT
  map), :mod:`.anomaly` (the road-anomaly metrics: SegmentMeIfYouCan's pixel and component
  sums), :mod:`.open_set` (each image's open-set PQ sums and the point report), :mod:`.bootstrap`
  (totals and intervals of resampled images), :mod:`.gates` (``--min``, ``--compare``),
  :mod:`.score` (prediction files against GT files, in worker processes) and :mod:`.cli` (the
  command);
- the results page, :mod:`.page` (its own package: numbers, pictures, the static file).

The deployment runtime imports the base and :mod:`.files` only.
"""

from __future__ import annotations

import importlib

# The public names and the module that holds each, imported on first use (PEP 562): importing a
# light module of the package (``hyp2former_eval.command``, which every tool's thread policy and
# ``--help`` take) loads neither NumPy nor OpenCV.
_HOME = {
    "Bootstrap": "bootstrap", "BootstrapInputError": "bootstrap", "ImageStats": "bootstrap",
    "evaluate_files": "score", "read_id_png": "files", "score_files": "score",
    "PanopticFilesError": "ground_truth", "check_ground_truth": "ground_truth",
    "PQStat": "pq", "match_image": "pq", "overlaps": "pq", "pq_image": "pq",
    "OpenSetAccumulator": "open_set", "OpenSetSpec": "open_set", "interval_report": "bootstrap",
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
