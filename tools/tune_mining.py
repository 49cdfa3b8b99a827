#!/usr/bin/env python
"""Tune the unknown mining (K, β) or the object threshold on a tuning split, every trial recorded
(the options: ``--help``; the library: :mod:`hyp2former.experiments.tuning_cli`)."""

from __future__ import annotations

import thread_policy  # noqa: F401  (first: the OpenMP wait policy, before torch loads)

import hyp2former.quiet  # noqa: F401  (before detectron2: fvcore's import-time notices)

from hyp2former.experiments.tuning_cli import main
from hyp2former.user_errors import run_tool

if __name__ == "__main__":
    raise SystemExit(run_tool(main))  # bad input: one error line (--debug: the traceback)
