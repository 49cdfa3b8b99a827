#!/usr/bin/env python
"""Train and evaluate Hyp2Former (detectron2-style, thin).

The options: ``--help``; the code: :mod:`hyp2former.engine.train_cli`.
"""

from __future__ import annotations

import hyp2former_eval.early_help  # noqa: F401  (next: --help answered without loading torch)
import thread_policy  # noqa: F401  (first: the OpenMP wait policy, before torch loads)

import hyp2former.quiet  # noqa: F401  (before detectron2: fvcore's import-time notices)

from hyp2former.engine.train_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
