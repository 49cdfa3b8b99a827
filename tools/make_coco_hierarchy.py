#!/usr/bin/env python
"""Write the packaged COCO H4 hierarchy files from the official panoptic category list.

The options: ``--help``; the code: :mod:`hyp2former.data.tools.coco_hierarchy_cli`.
"""

from __future__ import annotations

import hyp2former_eval.early_help  # noqa: F401  (next: --help answered without loading torch)
import thread_policy  # noqa: F401  (first: the OpenMP wait policy, before torch loads)

import hyp2former.quiet  # noqa: F401  (before detectron2: fvcore's import-time notices)

from hyp2former.data.tools.coco_hierarchy_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
