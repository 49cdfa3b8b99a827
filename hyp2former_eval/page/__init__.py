"""The results page, one kind of the evaluation package: a static page comparing one or two runs
image by image (``tools/results_page.py``, ``python -m hyp2former_eval ... --page DIR``).

Modules: :mod:`.build` (building it: :class:`Run`, :func:`build_page`), :mod:`.data` (its
numbers), :mod:`.draw` (its pictures; detectron2's Visualizer where installed), :mod:`.render`
(the static file, with ``assets/``), :mod:`.browser` (the headless browser its test and benchmark
open it in) and :mod:`.cli` (``tools/results_page.py``). It builds on the scoring core
(:mod:`hyp2former_eval.score`, :mod:`~hyp2former_eval.bootstrap`); nothing below it imports it.
"""

from .build import Run, build_page

__all__ = ["Run", "build_page"]
