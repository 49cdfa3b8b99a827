#!/usr/bin/env python
"""Mining diagnostics of a model on a split with GT unknowns: the candidate pool by kind, GT

The options: ``--help``; the code: :mod:`hyp2former.experiments.diagnose_cli`.
"""

from __future__ import annotations

import hyp2former_eval.early_help  # noqa: F401  (next: --help answered without loading torch)
import thread_policy  # noqa: F401  (first: the OpenMP wait policy, before torch loads)

import hyp2former.quiet  # noqa: F401  (before detectron2: fvcore's import-time notices)

from hyp2former.experiments.diagnose_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
