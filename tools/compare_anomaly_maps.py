#!/usr/bin/env python
"""Compare the dense anomaly maps on one network, or choose the default on the tuning split.

The options: ``--help``; the code: :mod:`hyp2former.experiments.anomaly_maps_cli`.
"""

from __future__ import annotations

import hyp2former_eval.early_help  # noqa: F401  (next: --help answered without loading torch)
import thread_policy  # noqa: F401  (first: the OpenMP wait policy, before torch loads)

import hyp2former.quiet  # noqa: F401  (before detectron2: fvcore's import-time notices)

from hyp2former.experiments.anomaly_maps_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
