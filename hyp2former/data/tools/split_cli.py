"""Write an open-world split of a COCO-panoptic-format dataset (``tools/make_openworld_split.py``).

    python tools/make_openworld_split.py --train-json TRAIN.json --val-json VAL.json
        (--unknown NAME [NAME ...] | --unknown-list FILE | --least-frequent FRACTION)
        [--train-rule remove|void] [--val-all] [--tune-fraction F] [--seed S]
        --output DIR [--prefix NAME] [--description TEXT] [--name PART=FILE ...]

Writes into ``--output`` (``PART`` = ``train``, ``val_open``, ``val_closed``, and ``val_all``,
``val_open_tune``, ``val_closed_tune`` when asked): ``<prefix>_<PART>.json`` (``--name`` renames
one), and ``<prefix>_split.json``, the record: the unknown classes and how they were chosen, the
training rule, the image count of every part, the instance count of every thing class in the
training JSON, and every category (known and unknown) — the ``categories`` file a dataset
description names. The rules are :mod:`hyp2former.data.tools.openworld_split`'s.

``--least-frequent 0.2`` holds out the 20 % of thing classes with the fewest instances in the
training JSON (the paper's COCO rule). Bad input (a class that is not in the file, a stuff class,
a missing file) is one ``error:`` line and exit status 2; nothing is written then.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hyp2former_eval.command import command_parser, run_command

from ..core.categories import OpenWorldSpecError, read_class_list, read_coco_json, resolve_unknown
from .openworld_split import TRAIN_RULES, instance_counts, least_frequent, split_train, split_val

__all__ = ["main"]

PARTS = ("train", "val_open", "val_closed", "val_all", "val_open_tune", "val_closed_tune")


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python tools/make_openworld_split.py", __doc__)
    ap.add_argument("--train-json", required=True, help="the training annotations (COCO panoptic JSON)")
    ap.add_argument("--val-json", required=True, help="the validation annotations")
    which = ap.add_mutually_exclusive_group(required=True)
    which.add_argument("--unknown", nargs="+", metavar="NAME", help="unknown (held-out) thing class names")
    which.add_argument("--unknown-list", metavar="FILE", help="one unknown class name per line (# comments)")
    which.add_argument("--least-frequent", type=float, metavar="FRACTION",
                       help="hold out this fraction of thing classes, the fewest instances in --train-json first")
    ap.add_argument("--train-rule", default="remove", choices=sorted(TRAIN_RULES),
                    help="; ".join(f"{k}: {v}" for k, v in TRAIN_RULES.items()))
    ap.add_argument("--val-all", action="store_true", help="also write val_all: every val image, unknowns relabelled")
    ap.add_argument("--tune-fraction", type=float, default=0.0,
                    help="this share of val images forms val_open_tune / val_closed_tune (for choosing settings)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the tuning images' choice")
    ap.add_argument("--output", required=True, help="output folder")
    ap.add_argument("--prefix", default="panoptic", help="file name prefix (default: panoptic)")
    ap.add_argument("--description", default="panoptic", help="start of each JSON's info.description")
    ap.add_argument("--name", action="append", default=[], metavar="PART=FILE", help="file name of one part")
    return ap


def run(args: argparse.Namespace) -> dict:
    """Make the split; returns the record (nothing is written before every check passed)."""
    names = {}
    for item in args.name:
        part, _, file = item.partition("=")
        if part not in PARTS or not file:
            raise OpenWorldSpecError(f"--name {item!r}: expected PART=FILE with PART one of {list(PARTS)}")
        names[part] = file
    train, val = read_coco_json(args.train_json, "--train-json"), read_coco_json(args.val_json, "--val-json")
    if args.least_frequent is not None:
        unknown = least_frequent(train, args.least_frequent)
        how = f"least frequent {args.least_frequent:g} of thing classes"
    elif args.unknown_list:
        if not Path(args.unknown_list).is_file():
            raise OpenWorldSpecError(f"--unknown-list {args.unknown_list} does not exist")
        unknown, how = read_class_list(Path(args.unknown_list)), f"listed in {args.unknown_list}"
    else:
        unknown, how = list(args.unknown), "named on the command line"
    ids = resolve_unknown(train["categories"], unknown, args.train_json)
    if resolve_unknown(val["categories"], unknown, args.val_json) != ids:
        raise OpenWorldSpecError(f"the unknown classes have other ids in {args.val_json} than in {args.train_json}")
    parts = {"train": split_train(train, ids, args.train_rule, args.description)}
    parts.update(split_val(val, ids, args.description, with_all=args.val_all, tune_fraction=args.tune_fraction,
                           seed=args.seed))
    counts = instance_counts(train)
    record = {
        "unknown_classes": unknown, "chosen_by": how, "train_rule": args.train_rule,
        "train_rule_means": TRAIN_RULES[args.train_rule], "tune_fraction": args.tune_fraction, "seed": args.seed,
        "sources": {"train": str(args.train_json), "val": str(args.val_json)},
        "images": {part: len(js["images"]) for part, js in parts.items()},
        "thing_instances": {c["name"]: counts.get(c["id"], 0) for c in train["categories"] if c.get("isthing")},
        "files": {part: names.get(part, f"{args.prefix}_{part}.json") for part in parts},
        "categories": train["categories"],
    }
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    for part, js in parts.items():
        (out / record["files"][part]).write_text(json.dumps(js, sort_keys=True))
    (out / f"{args.prefix}_split.json").write_text(json.dumps(record, indent=1) + "\n")
    return record


def main(argv: list[str] | None = None) -> int:
    """``python tools/make_openworld_split.py``: the exit status (bad input: one ``error:`` line, status 2)."""
    return run_command(parser(), _main, argv)


def _main(args: argparse.Namespace) -> int:
    record = run(args)  # bad input: an OpenWorldSpecError (a UserInputError), nothing written
    print(f"unknown classes ({record['chosen_by']}): {', '.join(record['unknown_classes'])}")
    print(f"training rule: {record['train_rule']}: {record['train_rule_means']}")
    for part, n in record["images"].items():
        print(f"{part}: {n} images -> {Path(args.output) / record['files'][part]}")
    print(f"record -> {Path(args.output) / (args.prefix + '_split.json')}")
    return 0
