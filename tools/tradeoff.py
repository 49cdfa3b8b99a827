#!/usr/bin/env python
"""Known / unknown trade-off frontiers of Table 5's rows and the opt-in extensions on shapes_ow v2.

The options: ``--help``; the code: :mod:`hyp2former.experiments.tradeoff_cli`.
"""

from __future__ import annotations

import hyp2former_eval.early_help  # noqa: F401  (next: --help answered without loading torch)
import thread_policy  # noqa: F401  (first: the OpenMP wait policy, before torch loads)

import hyp2former.quiet  # noqa: F401  (before detectron2: fvcore's import-time notices)

from hyp2former.experiments.tradeoff_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
