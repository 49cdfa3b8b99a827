"""Convert Lost&Found ``gtCoarse`` annotations to COCO panoptic format in the Cityscapes label space.

    python datasets/prepare_lostandfound.py [--root $DETECTRON2_DATASETS/lostandfound] [--split test]
        [--protocol all_obstacles [no_known smiyc_no_known ...]]

Input layout (the official release; one folder per recording location, ``NN_<street>``)::

    lostandfound/leftImg8bit/<split>/<NN_location>/<frame>_leftImg8bit.png
    lostandfound/gtCoarse/<split>/<NN_location>/<frame>_gtCoarse_labelIds.png
    lostandfound/gtCoarse/<split>/<NN_location>/<frame>_gtCoarse_instanceIds.png   (16-bit)

Output, per protocol P: ``lostandfound/panoptic_<split>_<P>/<frame>_panoptic.png`` and
``lostandfound/annotations/panoptic_lostandfound_<split>_<P>.json`` (``info.protocol`` = P),
registered as ``lostandfound_<split>_panoptic_<P>``.

Rules shared by every protocol:

* ``labelIds`` 1 (free space) -> one segment of Cityscapes ``road`` (stuff, dataset id 7);
* ``labelIds`` >= 2 (obstacles) -> ``unknown`` thing segments (id 201, ``original_category_id`` =
  the labelId). Instances follow cityscapesscripts' encoding of ``instanceIds``: a value
  ``labelId * 1000 + k`` (or any value other than the pixel's labelId) is one instance; a value
  equal to the plain labelId (a class stored without instances), 0, or a missing ``instanceIds``
  file gives one instance per 8-connected component of that labelId, so two crates of one class
  never merge;
* ``labelIds`` 0 (unlabelled) and everything else -> VOID (id 0);
* frames whose ``labelIds`` is entirely 0 carry no annotation and are left out.

Protocols (``hyp2former/data/splits/lostandfound_protocols.yaml``): ``all_obstacles`` (every obstacle
unknown; 1,186 of the test split's 1,203 frames), ``no_known`` (obstacles of known Cityscapes
classes, ids 23, 26, 40-43, and the non-hazards 31, 33, 34, 36-39 are VOID; 1,186 frames) and
``smiyc_no_known`` (SegmentMeIfYouCan's ``LostAndFound-testNoKnown``: the frames whose names start
with ``15_Rechbergstr_Deckenpfronn``, ``01_Hanns_Klemm_Str_45_000006``, ``..._000007`` or
``10_Schlossberg_9_000004`` left out; 1,043 frames). On a complete split the frame counts are
asserted (exit 1 with the numbers otherwise); every count is printed.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from hyp2former_eval.command import command_parser, run_command

from .protocols import LOSTANDFOUND_DEFAULT_PROTOCOL, lostandfound_protocols


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python datasets/prepare_lostandfound.py", __doc__)
    ap.add_argument("--root", default=str(Path(os.environ.get("DETECTRON2_DATASETS", "datasets")) / "lostandfound"))
    ap.add_argument("--split", default="test")
    ap.add_argument("--protocol", nargs="+", default=[LOSTANDFOUND_DEFAULT_PROTOCOL],
                    choices=sorted(lostandfound_protocols()),
                    help="one or more protocols (hyp2former/data/splits/lostandfound_protocols.yaml)")
    return ap


def run(args: argparse.Namespace) -> int:
    from .prepare_lostandfound import FULL_FRAMES, ProtocolWriter, iter_label_files, read_frame

    root = Path(args.root)
    for p in (root / "gtCoarse" / args.split, root / "leftImg8bit" / args.split):
        if not p.is_dir():
            print(f"error: {p} not found. Expected the Lost&Found release under $DETECTRON2_DATASETS/lostandfound "
                  "(extract leftImg8bit.zip and gtCoarse.zip there: "
                  "leftImg8bit/<split>/<NN_location>/*_leftImg8bit.png, "
                  "gtCoarse/<split>/<NN_location>/*_gtCoarse_{labelIds,instanceIds}.png)", file=sys.stderr)
            return 2
    writers = [ProtocolWriter(root, args.split, p) for p in dict.fromkeys(args.protocol)]
    n_files, unlabelled, missing_img = 0, 0, []
    for loc, frame, lab_path, has_image in iter_label_files(root, args.split):
        n_files += 1
        if not has_image:
            missing_img.append(f"{loc}/{frame}_leftImg8bit.png")
            continue
        labels, inst = read_frame(lab_path)
        if not labels.any():
            unlabelled += 1
            continue
        for w in writers:
            w.add(loc, frame, labels, inst)
    print(f"{args.split}: {n_files} label files (full release {FULL_FRAMES.get(args.split, '?')}), "
          f"{n_files - unlabelled - len(missing_img)} labelled, {unlabelled} without labels skipped, "
          f"{len(missing_img)} without an image", flush=True)
    if missing_img:
        print(f"warning: frames without a leftImg8bit image (left out): {missing_img[:5]}...", file=sys.stderr)
    problems = [p for p in (w.finish(n_files) for w in writers) if p]
    if n_files != FULL_FRAMES.get(args.split):
        print("note: not the complete split: frame counts are not checked against the protocols'")
    if problems:
        print("error: counts differ from the protocol: " + "; ".join(problems), file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python datasets/prepare_lostandfound.py``; returns the exit status."""
    return run_command(parser(), run, argv)
