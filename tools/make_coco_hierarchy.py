#!/usr/bin/env python
"""Write the packaged COCO H4 hierarchy files from the official panoptic category list.

The options: ``--help``; the code: :mod:`hyp2former_data.coco_hierarchy_cli` (no torch).
"""

from __future__ import annotations

from hyp2former_data.coco_hierarchy_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
