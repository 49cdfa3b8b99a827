#!/usr/bin/env python
"""Write an open-world split (training, closed / open validation, tuning) of a COCO-panoptic dataset.

The options: ``--help``; the code: :mod:`hyp2former.data.tools.split_cli`.
"""

from __future__ import annotations

import hyp2former_eval.early_help  # noqa: F401  (next: --help answered without loading torch)

import hyp2former.quiet  # noqa: F401  (before detectron2: fvcore's import-time notices)

from hyp2former.data.tools.split_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
