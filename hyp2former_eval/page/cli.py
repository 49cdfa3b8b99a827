"""Write a static results page comparing two runs image by image (or showing one).

    python tools/results_page.py --gt-json GT.json --gt-folder GT_PNGS [--images IMAGES] \\
        --run NAME PRED.json PRED_PNGS [--run NAME PRED.json PRED_PNGS] --output DIR \\
        [--unknown unknown|ID] [--bootstrap 1000 --seed 0 --ci 0.95] [--size 256] \\
        [--page-size 25] [--drawer opencv|detectron2|auto] [--workers N] [--title TEXT] [--subset]

Each run is a prediction set in the COCO panoptic format (dataset category ids), as the runtime
(``python -m hyp2former_runtime``) and the evaluators write them; the second run is compared
with the first (differences are second − first, e.g. ``--run baseline ... --run hyp2former ...``).
Writes ``DIR/index.html`` (open it from disk: no server, no network), ``DIR/pictures/`` and
``DIR/page.json`` (the page's data). At the top the run-level table (PQ / SQ / RQ of every total
with percentile bootstrap intervals, the paired interval of each difference, unknown recall per
held-out class, false and claimed unknowns); then a row per image: its input, ground truth and
each run's overlay (unknowns red, false unknowns yellow, claimed unknowns magenta), the image's
known and unknown PQ in each run and their difference. Sort by any column (the paired ΔPQ_unk
first), filter by held-out class, false unknowns, claimed unknowns, differing runs or image
name; the view is kept in the address (``index.html#sort=d_unk&dir=asc``). Rows render a page at
a time and pictures load as they scroll into view, so a split of thousands of images opens at
once. Pictures are drawn with the runtime's OpenCV drawing at the size the page shows them (256 px
on the longer side), or with detectron2's Visualizer (``--drawer detectron2``, about 12 times
slower: docs/BENCHMARKS.md, "The results page"). Needs NumPy and OpenCV only.

``python -m hyp2former_eval ... --page DIR [--page-against NAME PRED.json PRED_PNGS]`` writes the
same page for the run it evaluates (against another run).
"""

from __future__ import annotations

import argparse

from ..command import command_parser, run_command
from .build import Run, build_page
from .draw import DRAWERS, PICTURE_SIZE

__all__ = ["add_page_options", "main", "parser", "run", "summary_line"]


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python tools/results_page.py", __doc__)
    ap.add_argument("--gt-json", required=True)
    ap.add_argument("--gt-folder", required=True)
    ap.add_argument("--run", nargs=3, action="append", required=True, metavar=("NAME", "PRED_JSON", "PRED_FOLDER"),
                    help="a prediction set (once or twice; the second is compared with the first)")
    ap.add_argument("--output", required=True, help="the page's folder")
    ap.add_argument("--unknown", default="unknown", help="the unknown category, name or id (default 'unknown')")
    ap.add_argument("--bootstrap", type=int, default=1000, metavar="N",
                    help="resamples of the run-level intervals (default 1000; 0: none)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ci", type=float, default=0.95)
    ap.add_argument("--subset", action="store_true",
                    help="only the GT images that have a prediction (both runs must predict the same images)")
    add_page_options(ap, prefix="")
    return ap


def add_page_options(ap: argparse.ArgumentParser, prefix: str = "page-") -> None:
    """The picture and layout options (the evaluator takes them as ``--page-size`` ...)."""
    ap.add_argument(f"--{prefix}images", dest="page_images", metavar="FOLDER",
                    help="the input images, named as the GT JSON's 'images' (any depth; default: overlays on grey)")
    ap.add_argument(f"--{prefix}picture-size" if prefix else "--size", dest="page_picture_size", type=int,
                    default=PICTURE_SIZE, help=f"each picture's longer side in pixels (default {PICTURE_SIZE}, the "
                                               "size the page shows)")
    ap.add_argument(f"--{prefix}rows" if prefix else "--page-size", dest="page_rows", type=int, default=25,
                    help="rows per page of the table (default 25)")
    ap.add_argument(f"--{prefix}drawer" if prefix else "--drawer", dest="page_drawer", default="opencv",
                    choices=DRAWERS, help="OpenCV (default), detectron2's Visualizer, or auto: detectron2 where "
                                          "installed")
    ap.add_argument(f"--{prefix}title" if prefix else "--title", dest="page_title", help="the page's title")
    if not prefix:
        ap.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")


def summary_line(info: dict) -> str:
    return (f"[page] wrote {info['page']}: {info['images']} images, {len(info['runs'])} run(s), drawn with "
            f"{info['drawer']} in {info['draw_s']:.1f} s ({info['seconds']:.1f} s in all), "
            f"{info['bytes'] / 1e6:.1f} MB")


def run(args: argparse.Namespace) -> int:
    if len(args.run) > 2:
        parser().error("--run: one or two prediction sets")
    if args.bootstrap < 0 or not 0 < args.ci < 1:
        parser().error("--bootstrap wants N >= 0 and --ci a coverage in (0, 1), e.g. 0.95")
    unknown: int | str | None = args.unknown
    if unknown.lower() == "none":
        unknown = None
    elif unknown.lstrip("-").isdigit():
        unknown = int(unknown)
    info = build_page(args.gt_json, args.gt_folder, [Run(*r) for r in args.run], args.output, images=args.page_images,
                      unknown=unknown, bootstrap=args.bootstrap, seed=args.seed, ci=args.ci,
                      size=args.page_picture_size, page_size=args.page_rows, drawer=args.page_drawer,
                      workers=args.workers, title=args.page_title, subset=args.subset)
    print(summary_line(info))
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python tools/results_page.py``: the exit status (bad input: one ``error:`` line, status 2)."""
    return run_command(parser(), run, argv)
