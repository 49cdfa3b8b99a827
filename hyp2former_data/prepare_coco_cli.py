"""Build the open-world COCO panoptic split (Hyp2Former paper, Table 3) from the official data.

    python datasets/prepare_coco_openworld.py [--coco-root $DETECTRON2_DATASETS/coco]
        [--protocol hyp2former|eopsn_k5|eopsn_k10|eopsn_k20] [--unknown-list FILE] [--output DIR]

Reads ``annotations/panoptic_{train,val}2017.json`` under ``--coco-root`` (only those present:
a root with only val, like the sample in ``shared/data``, gives the val outputs alone) and
writes into ``--output`` (default: ``<coco-root>/annotations``):

* ``panoptic_train2017_openworld.json``: train without every image that holds any segment of
  an unknown class (crowd segments included); the 117 known categories.
* ``panoptic_val2017_openworld_open.json``: val images with >= 1 unknown segment; each unknown
  segment relabelled to the single ``unknown`` thing category (id 201, not VOID: panopticapi
  ignores predictions that overlap VOID by more than half) with its class kept in
  ``original_category_id``.
* ``panoptic_val2017_openworld_closed.json``: the other val images; known categories only.

With ``--protocol eopsn_kK`` (EOPSN's K5 / K10 / K20 lists, ``splits/eopsn_unknown_kK.txt``) it
writes ``panoptic_train2017_eopsn_kK.json`` (every training image; the unknown classes' segments
VOID) and ``panoptic_val2017_eopsn_kK.json`` (every val image; unknown segments relabelled as
above), the files of ``coco_2017_{train,val}_panoptic_eopsn_kK``.

The splitting is :mod:`hyp2former_data.openworld_split`'s (``tools/make_openworld_split.py``).
Segment ids are unchanged, so the official PNG folders serve all three JSONs; the originals
are never written. Output is deterministic (images sorted by id, keys sorted). On the full
official data (118,287 train / 5,000 val images) the counts 98,112 train and 827 open-world
val images are asserted; on other inputs the counts are printed and the check is skipped.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from hyp2former_eval.command import command_parser, run_command

from .protocols import COCO_PROTOCOLS


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python datasets/prepare_coco_openworld.py", __doc__)
    default_root = Path(os.environ.get("DETECTRON2_DATASETS", "datasets")) / "coco"
    ap.add_argument("--coco-root", default=str(default_root))
    ap.add_argument("--protocol", default="hyp2former", choices=list(COCO_PROTOCOLS),
                    help="hyp2former (the paper's split, default) or EOPSN's eopsn_k5 / eopsn_k10 / eopsn_k20")
    ap.add_argument("--unknown-list", default=None, help="one COCO class name per line (default: the protocol's)")
    ap.add_argument("--output", default=None, help="default: <coco-root>/annotations")
    return ap


def run(args: argparse.Namespace) -> int:
    from .coco import coco_openworld_unknown
    from .prepare_coco_openworld import EXPECTED, FULL, OUT_NAMES, eopsn_out_names, split_annotations

    root = Path(args.coco_root)
    out = Path(args.output) if args.output else root / "annotations"
    unknown = coco_openworld_unknown(args.unknown_list, args.protocol)
    eopsn = args.protocol != "hyp2former"
    names = eopsn_out_names(args.protocol) if eopsn else OUT_NAMES
    found = {s: root / "annotations" / f"panoptic_{s}2017.json" for s in ("train", "val")}
    found = {s: p for s, p in found.items() if p.is_file()}
    if not found:
        print(f"error: neither {root}/annotations/panoptic_train2017.json nor panoptic_val2017.json exists. "
              "Expected the official COCO panoptic annotations under $DETECTRON2_DATASETS/coco "
              "(annotations/panoptic_{train,val}2017.json, panoptic_{train,val}2017/).", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    counts, problems = {}, []
    for split, path in found.items():
        data = json.loads(path.read_text())
        by_name = {c["name"]: c["id"] for c in data["categories"]}
        missing = [u for u in unknown if u not in by_name]
        if missing:
            print(f"error: {path}: unknown classes {missing} are not categories of this file", file=sys.stderr)
            return 2
        unknown_ids = {by_name[u] for u in unknown}
        n_in = len(data["images"])
        parts = split_annotations(data, unknown_ids, split, "void" if eopsn else "remove", with_all=eopsn)
        for name, js in parts.items():
            if name not in names:
                continue
            (out / names[name]).write_text(json.dumps(js, sort_keys=True))
            counts[name] = len(js["images"])
            print(f"{name}: {counts[name]} images -> {out / names[name]}")
        if n_in == FULL[split] and args.unknown_list is None and not eopsn:
            for name in (("train",) if split == "train" else ("val_open",)):
                if counts[name] != EXPECTED[name]:
                    problems.append(f"{name}: {counts[name]} images, the protocol says {EXPECTED[name]}")
        else:
            print(f"note: {path.name} has {n_in} images (official {FULL[split]}) or a custom unknown list: "
                  "counts are not checked against the paper's")
    if "train" not in found or "val" not in found:
        print(f"note: partial input: only {sorted(found)} found under {root}/annotations")
    if problems:
        print("error: counts differ from the protocol: " + "; ".join(problems), file=sys.stderr)
        return 1
    record = "openworld_counts.json" if not eopsn else f"{args.protocol}_counts.json"
    (out / record).write_text(json.dumps(counts, sort_keys=True, indent=1) + "\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python datasets/prepare_coco_openworld.py``; returns the exit status."""
    return run_command(parser(), run, argv)
