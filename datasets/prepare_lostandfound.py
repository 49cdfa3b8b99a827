#!/usr/bin/env python
"""Convert Lost&Found ``gtCoarse`` annotations to COCO panoptic format in the Cityscapes label space.

The options: ``--help``; the code: :mod:`hyp2former_data.prepare_lostandfound_cli` (no torch).
"""

from __future__ import annotations

from hyp2former_data.prepare_lostandfound_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
