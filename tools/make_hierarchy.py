#!/usr/bin/env python
"""Draft, check and draw a class hierarchy file for a COCO-panoptic-format dataset.

The options: ``--help``; the code: :mod:`hyp2former.data.tools.hierarchy_cli`.
"""

from __future__ import annotations

import hyp2former_eval.early_help  # noqa: F401  (next: --help answered without loading torch)

import hyp2former.quiet  # noqa: F401  (before detectron2: fvcore's import-time notices)

from hyp2former.data.tools.hierarchy_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
