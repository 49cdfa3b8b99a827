"""Write an open-world split of a COCO-panoptic-format dataset (``tools/make_openworld_split.py``).

    python tools/make_openworld_split.py --train-json TRAIN.json --val-json VAL.json
        (--unknown NAME [NAME ...] | --unknown-list FILE | --least-frequent FRACTION)
        [--train-rule remove|void] [--val-all] [--tune-fraction F] [--seed S]
        --output DIR [--prefix NAME] [--description TEXT] [--name PART=FILE ...]
    python tools/make_openworld_split.py --open-val VAL_OPEN.json [--closed-val VAL_CLOSED.json]
        --tune-fraction F [--seed S] --output DIR [--prefix NAME]

Writes into ``--output`` (``PART`` = ``train``, ``val_open``, ``val_closed``, and ``val_all``,
``val_open_tune``, ``val_closed_tune`` when asked): ``<prefix>_<PART>.json`` (``--name`` renames
one), and ``<prefix>_split.json``, the record: the unknown classes and how they were chosen, the
training rule, the image count of every part, the instance count of every thing class in the
training JSON, and every category (known and unknown) — the ``categories`` file a dataset
description names. The rules are :mod:`hyp2former_data.openworld_split`'s.

Data that comes already split (a training JSON without the held-out classes, an open validation
JSON with them relabelled ``unknown`` and named in its ``held_out_categories``): ``--open-val``
(and ``--closed-val``) takes the tuning splits out of those JSONs instead, chosen by the same seeded
hash of the image id. It writes ``<prefix>_val_open.json`` / ``<prefix>_val_open_tune.json`` (and
the closed pair), each keeping the source's categories and ``held_out_categories``, and
``<prefix>_tune_split.json``, the record (the sources and their sha256, the fraction, the seed, the
images of every part, the held-out classes). It never writes over its input.

``--least-frequent 0.2`` holds out the 20 % of thing classes with the fewest instances in the
training JSON (the paper's COCO rule). Bad input (a class that is not in the file, a stuff class,
a missing file) is one ``error:`` line and exit status 2; nothing is written then.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

from hyp2former_eval.command import command_parser, run_command

from .categories import OpenWorldSpecError, read_class_list, read_coco_json, read_held_out, resolve_unknown
from .openworld_split import TRAIN_RULES, instance_counts, least_frequent, split_train, split_tune, split_val

__all__ = ["main"]

PARTS = ("train", "val_open", "val_closed", "val_all", "val_open_tune", "val_closed_tune")


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python tools/make_openworld_split.py", __doc__)
    ap.add_argument("--train-json", help="the training annotations (COCO panoptic JSON)")
    ap.add_argument("--val-json", help="the validation annotations")
    ap.add_argument("--open-val", metavar="JSON", help="data already split: its open validation JSON, from which "
                                                       "--tune-fraction of the images become a tuning split")
    ap.add_argument("--closed-val", metavar="JSON", help="with --open-val: its closed validation JSON, split alike")
    which = ap.add_mutually_exclusive_group()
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


def _sha256(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def run_tune(args: argparse.Namespace) -> dict:
    """Tuning splits of data that is already split (``--open-val``); returns the record (nothing
    is written before every check passed)."""
    given = [f for f in ("train_json", "val_json", "unknown", "unknown_list", "least_frequent") if getattr(args, f)]
    if given or args.val_all or args.name:
        extra = given + [f for f in ("val_all", "name") if getattr(args, f)]
        raise OpenWorldSpecError(f"--open-val makes tuning splits of data already split; "
                                 f"{', '.join('--' + f.replace('_', '-') for f in extra)} belong to the other route "
                                 "(--train-json / --val-json with the unknown classes)")
    out = Path(args.output)
    sources = {"val_open": args.open_val, **({"val_closed": args.closed_val} if args.closed_val else {})}
    parts, record_parts, held = {}, {}, []
    for part, path in sources.items():
        data = read_coco_json(path, {"val_open": "--open-val", "val_closed": "--closed-val"}[part])
        if part == "val_open":
            held = read_held_out(data, f"--open-val {path}")
        report, tune = split_tune(data, args.tune_fraction, args.seed, path)
        parts[part], parts[f"{part}_tune"] = report, tune
        record_parts[part] = {"source": str(path), "sha256": _sha256(path), "images": len(data["images"])}
    files = {part: f"{args.prefix}_{part}.json" for part in parts}
    inputs = {Path(p).resolve() for p in sources.values()}
    clash = sorted(str(out / f) for f in files.values() if (out / f).resolve() in inputs)
    if clash:
        raise OpenWorldSpecError(f"{clash[0]} is an input: writing the split there would replace it; choose "
                                 "another --output or --prefix")
    record = {
        "route": "tuning splits of data already split", "tune_fraction": args.tune_fraction, "seed": args.seed,
        "sources": record_parts, "images": {part: len(js["images"]) for part, js in parts.items()},
        "files": files, "held_out_categories": held, "categories": parts["val_open"]["categories"],
    }
    out.mkdir(parents=True, exist_ok=True)
    for part, js in parts.items():
        (out / files[part]).write_text(json.dumps(js, sort_keys=True))
    (out / f"{args.prefix}_tune_split.json").write_text(json.dumps(record, indent=1) + "\n")
    return record


def run(args: argparse.Namespace) -> dict:
    """Make the split; returns the record (nothing is written before every check passed)."""
    if args.open_val:
        return run_tune(args)
    if args.closed_val:
        raise OpenWorldSpecError("--closed-val goes with --open-val (data already split)")
    if not (args.train_json and args.val_json):
        raise OpenWorldSpecError("give --train-json and --val-json (unsplit data), or --open-val (data already "
                                 "split: tuning splits of its open validation JSON)")
    if not (args.unknown or args.unknown_list or args.least_frequent is not None):
        raise OpenWorldSpecError("name the unknown classes: --unknown NAME ..., --unknown-list FILE or "
                                 "--least-frequent FRACTION")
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
    if any(c["name"] in unknown for c in read_held_out(val, args.val_json)) and not any(
            c["name"] in unknown for c in train["categories"]):
        raise OpenWorldSpecError(f"{args.val_json} names {', '.join(unknown)} in its held_out_categories: the data is "
                                 "already split; make its tuning splits with --open-val VAL_OPEN.json "
                                 "[--closed-val VAL_CLOSED.json] --tune-fraction F (docs/CUSTOM_DATASET.md)")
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
    if args.open_val:
        held = ", ".join(c["name"] for c in record["held_out_categories"]) or "none listed"
        print(f"held-out classes (held_out_categories of {args.open_val}): {held}")
        for part, n in record["images"].items():
            print(f"{part}: {n} images -> {Path(args.output) / record['files'][part]}")
        print(f"record -> {Path(args.output) / (args.prefix + '_tune_split.json')}")
        return 0
    print(f"unknown classes ({record['chosen_by']}): {', '.join(record['unknown_classes'])}")
    print(f"training rule: {record['train_rule']}: {record['train_rule_means']}")
    for part, n in record["images"].items():
        print(f"{part}: {n} images -> {Path(args.output) / record['files'][part]}")
    print(f"record -> {Path(args.output) / (args.prefix + '_split.json')}")
    return 0
