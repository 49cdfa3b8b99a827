#!/usr/bin/env python
"""Write an open-world split (training, closed / open validation, tuning) of a COCO-panoptic dataset.

The options: ``--help``; the code: :mod:`hyp2former_data.split_cli` (JSON work: neither torch nor
detectron2 is loaded).
"""

from __future__ import annotations

from hyp2former_data.split_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
