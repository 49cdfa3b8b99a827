"""Known / unknown trade-off frontiers of Table 5's rows and the opt-in extensions on shapes_ow v2.

    python tools/tradeoff.py [--baseline shapes_ow/mask2former_mnv2] [--hyp2former shapes_ow/hyp2former_mnv2]
        [--out docs/tradeoff] [--cache output/tradeoff/eval] [--resamples 1000] [--seed 0] [--ci 0.95]

Every row's knobs (object-mask threshold; K; the extension's threshold) are swept on
``val_open_tune``, its Pareto points there (and its shipped setting) are evaluated on ``val_closed``
(known PQ) and ``val_open`` (unknown PQ) with bootstrap intervals, and each pair of rows is
compared at matched known PQ with a paired interval (:mod:`hyp2former.experiments.tradeoff`).
Writes ``frontier.png``, ``tradeoff.md``, ``tradeoff.json`` and ``per_image.json.gz`` to
``--out``; every pass is cached in ``--cache``, so an interrupted run continues where it stopped.
``--from-records`` recomputes the intervals and comparisons from those files alone.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hyp2former_eval.command import command_parser, run_command

REPO = Path(__file__).resolve().parents[2]  # the checkout (docs/, output/)


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python tools/tradeoff.py", __doc__)
    ap.add_argument("--baseline", default="shapes_ow/mask2former_mnv2", help="zoo name or run folder")
    ap.add_argument("--hyp2former", default="shapes_ow/hyp2former_mnv2", help="zoo name or run folder")
    ap.add_argument("--out", default=str(REPO / "docs" / "tradeoff"))
    ap.add_argument("--cache", default=str(REPO / "output" / "tradeoff" / "eval"))
    ap.add_argument("--resamples", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ci", type=float, default=0.95)
    ap.add_argument("--from-records", action="store_true",
                    help="recompute the intervals, pairs, figure and tables from --out's tradeoff.json and "
                         "per_image.json.gz (no evaluation; e.g. another --resamples or --ci)")
    return ap


def _main(args: argparse.Namespace) -> int:
    import logging

    from detectron2.utils.logger import setup_logger

    from . import tradeoff

    setup_logger(name="hyp2former", abbrev_name="h2f").setLevel(logging.WARNING)  # the tool prints its own lines
    setup_logger(name="detectron2", abbrev_name="d2").setLevel(logging.WARNING)
    if args.from_records:
        res = tradeoff.rerender(Path(args.out), args.resamples, args.seed, args.ci)
        print(tradeoff.markdown(res))
        return 0
    res = tradeoff.run(Path(args.out), {"baseline": args.baseline, "hyp2former": args.hyp2former},
                       resamples=args.resamples, seed=args.seed, ci=args.ci, cache=Path(args.cache),
                       log=lambda m: print(m, flush=True))
    print(tradeoff.markdown(res))
    out = Path(args.out).resolve()
    shown = out.relative_to(REPO) if out.is_relative_to(REPO) else out
    print(f"[tradeoff] wrote {shown}/frontier.png, tradeoff.md, tradeoff.json ({res['seconds']:.0f} s)")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python tools/tradeoff.py``: the exit status (bad input: one ``error:`` line, status 2)."""
    return run_command(parser(), _main, argv)
