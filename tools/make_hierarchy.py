#!/usr/bin/env python
"""Draft, check and draw a class hierarchy file for a COCO-panoptic dataset.

The options: ``--help``; the code: :mod:`hyp2former_data.hierarchy_cli` (neither torch nor
detectron2 is loaded).
"""

from __future__ import annotations

from hyp2former_data.hierarchy_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
