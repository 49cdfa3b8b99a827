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

from .bootstrap import Bootstrap, BootstrapInputError, ImageStats
from .files import evaluate_files, read_id_png, score_files
from .ground_truth import PanopticFilesError, check_ground_truth
from .pq import PQStat, match_image, overlaps, pq_image
from .report import OpenSetAccumulator, OpenSetSpec
from .table import EOPSN_ROWS, OPEN_SET_ROWS, format_table

__all__ = ["Bootstrap", "BootstrapInputError", "EOPSN_ROWS", "ImageStats", "OPEN_SET_ROWS", "OpenSetAccumulator",
           "OpenSetSpec", "PQStat", "PanopticFilesError", "check_ground_truth", "evaluate_files", "format_table",
           "match_image", "overlaps", "pq_image", "read_id_png", "score_files"]
