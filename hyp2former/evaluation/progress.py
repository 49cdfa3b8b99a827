"""Progress inside every evaluation: detectron2's own ``inference_on_dataset`` lines.

``inference_on_dataset`` logs "Inference done i/N ... Total: s/iter. ETA=..." every 5 s on the
logger ``detectron2.evaluation.evaluator``; :func:`show_inference_progress` makes those lines
(and its start / total-time lines) reach the terminal while the rest of detectron2's logging
stays at ``WARNING``. Every tool that evaluates calls it (``tools/zoo_eval.py``,
``tools/tune_mining.py``, ``tools/paper_tables.py``); ``tools/train_net.py`` has detectron2's
default logging, which shows the same lines.
"""

from __future__ import annotations

import logging

__all__ = ["INFERENCE_LOGGER", "show_inference_progress"]

INFERENCE_LOGGER = "detectron2.evaluation.evaluator"


def show_inference_progress() -> None:
    """Print detectron2's inference progress lines; other detectron2 records only from WARNING."""
    from detectron2.utils.logger import setup_logger

    root = logging.getLogger("detectron2")
    if not root.handlers:
        setup_logger(name="detectron2", abbrev_name="d2")
    root.setLevel(logging.WARNING)
    logging.getLogger(INFERENCE_LOGGER).setLevel(logging.INFO)
