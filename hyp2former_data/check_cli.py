"""Inspect an installed real dataset before a long run.

    python tools/check_data.py coco cityscapes lostandfound [--partial]
    python tools/check_data.py cityscapes_fine_panoptic_val_ow lostandfound_test_panoptic_no_known
    python tools/check_data.py --register my_data/datasets.yaml my_data_train my_data_val_open
    python tools/check_data.py --register my_data/datasets.yaml        # every name the file describes

A family (``coco``, ``cityscapes``, ``lostandfound``) stands for its registered names (Lost&Found:
the protocols prepared so far). For each name: the folders and the JSON are present and parse,
every image and panoptic PNG the JSON names exists, every segment's category is one of the
dataset's, and every record is read: each image's size (from its header) and each PNG's (decoded)
against the JSON's images entry, each PNG's ids against its ``segments_info`` (every listed
segment has pixels, every ``area`` is its pixel count; unlisted ids are VOID), with a
progress line every 10 s on a large split; and the image count equals the
complete release's (COCO 98,112 / 827 / 4,173, Cityscapes 2,975 / 500, Lost&Found per protocol,
e.g. 1,186; ``--partial`` reports a different count without failing). detectron2's own
``cityscapes_fine_panoptic_*`` names are checked for what their loader needs (``labelTrainIds``
PNGs, no ``.`` in the path).

Each problem is one line with the command that fixes it; exit 0 when every check passes, 2 otherwise.
Neither torch nor detectron2 is loaded, but for a name that only ``import hyp2former`` registers
(the generated ``shapes_ow`` splits).
"""

from __future__ import annotations

import argparse
import sys

from hyp2former_eval.command import command_parser, run_command


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python tools/check_data.py", __doc__)
    ap.add_argument("names", nargs="*", help="families (coco, cityscapes, lostandfound) or registered names "
                                             "(default with --register: every name the files describe)")
    ap.add_argument("--partial", action="store_true", help="a subset of a release: counts are reported, not checked")
    ap.add_argument("--register", action="append", default=[], metavar="FILE",
                    help="a dataset description file (docs/CUSTOM_DATASET.md) to register first; its names "
                         "may then be checked")
    return ap


def run(args: argparse.Namespace) -> int:
    from .categories import OpenWorldSpecError
    from .check import check_dataset, family_names, record_builtins
    from .description import read_description
    from .registration import record

    record_builtins()  # a description may not take a built-in name
    described: list[str] = []
    for path in args.register:
        try:
            regs = read_description(path)
        except (OpenWorldSpecError, ValueError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        for reg in regs:
            record(reg)
        described += [reg.name for reg in regs]
    if not args.names and not described:
        parser().error("name the datasets (or families) to check, or give --register FILE to check all of its names")
    failed = False
    for family in args.names or described:
        for name in family_names(family):
            problems, notes = check_dataset(name, args.partial, progress=True)
            for line in notes:
                print(f"ok: {line}" if not problems else f"note: {line}")
            for line in problems:
                print(f"error: {line}", file=sys.stderr)
            failed |= bool(problems)
    return 2 if failed else 0


def main(argv: list[str] | None = None) -> int:
    """``python tools/check_data.py``; returns the exit status (bad input: one ``error:`` line, status 2)."""
    return run_command(parser(), run, argv)

