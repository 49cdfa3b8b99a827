#!/usr/bin/env python
"""Build the open-world COCO panoptic split (Hyp2Former paper, Table 3) from the official data.

The options: ``--help``; the code: :mod:`hyp2former_data.prepare_coco_cli` (no torch).
"""

from __future__ import annotations

from hyp2former_data.prepare_coco_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
