"""Open-set panoptic evaluation of prediction files, for CI: ``python -m hyp2former_eval``.

    python -m hyp2former_eval --gt-json GT.json --gt-folder GT_PNGS \\
        --pred-json PRED.json --pred-folder PRED_PNGS [--unknown unknown|ID] \\
        [--output report.json] [--closed-report CLOSED.json] [--subset] [--workers N] \\
        [--min PQ_unk=25 --min PQ_known=55 ...] [--compare STORED.json --tolerance 1.0] \\
        [--bootstrap 1000 [--seed 0] [--ci 0.95] [--gate-by-interval]]
        [--anomaly [--anomaly-maps MAPS] [--anomaly-rules SegEval-ObstacleTrack]]
        [--page DIR [--page-name NAME] [--page-against NAME PRED.json PRED_PNGS] [--page-images IMAGES]]

Scores COCO-panoptic-format predictions (dataset category ids) against GT of the same format,
with no model and no dataset catalog, writes one JSON report (``percent`` and ``fraction``
blocks; totals, per-class, per-held-out-class recall, false unknowns; ``delta_PQ_known`` when
``--closed-report`` gives the closed-world report of the same model) and prints a table.

Intervals: ``--bootstrap N`` resamples the images ``N`` times (a re-weighting of the per-image
PQ sums the report keeps in its ``per_image`` block: seconds for thousands of images) and adds
the percentile interval of every PQ / SQ / RQ total (``intervals``); with ``--compare`` (a stored
report of another model on the same images) the paired interval of each difference and the
fraction of resamples where its sign changes (``paired``), and with ``--closed-report`` (of the
same images) the paired interval of ``delta_PQ_known``. The table prints the intervals.

Road-anomaly metrics: ``--anomaly`` adds SegmentMeIfYouCan's component metrics (sIoU, PPV, mean
F1 over sIoU thresholds 0.25 ... 0.75) of the predicted ``unknown`` segments on a split with
ground-truth unknowns, and ``--anomaly-maps MAPS`` (a folder of grayscale PNGs named as the
prediction PNGs, 16 bits holding each score's float16 bit pattern) the pixel metrics (AUPRC, FPR
at 95 % TPR, AUROC) and the components of the map at its best pixel-F1 threshold; intervals with ``--bootstrap`` (the PQ
intervals' resamples); ``anomaly`` in the report, a second table printed, and ``--min`` takes
their keys (``anomaly/segments/mean_F1``, ``anomaly/pixel/AUPRC``, ...).

Results page: ``--page DIR`` writes the static page of ``tools/results_page.py`` for this run
(``--page-name``, default ``predictions``), against another with ``--page-against NAME PRED.json
PRED_PNGS`` (differences: this run − that one), pictures drawn on ``--page-images`` (the input
images); its intervals use ``--bootstrap N`` (1000 when not given) and ``--seed`` / ``--ci``.

Gates: every ``--min KEY=VALUE`` (a percent metric of the report, e.g. ``PQ_unk``) must hold;
``--compare`` fails when a PQ total of the stored report's ``percent`` block dropped by more than
``--tolerance`` points; with ``--gate-by-interval`` (needs ``--bootstrap``) only a drop whose
whole paired interval lies below ``-tolerance`` fails. Exit status: 0 all gates hold, 1 a gate
failed (each named on stderr), 2 bad arguments or inputs (a malformed or missing file, an
``--unknown`` name or id that the GT categories lack, a ``--min`` key the report does not have, a
GT area that disagrees with its PNG, a report to pair without per-image statistics): one line on
stderr naming the file, the image and the field (``--debug``: the traceback too).

NumPy and OpenCV are all it imports: ``pip install hyp2former --no-deps`` and ``pip install numpy
opencv-python-headless`` are a CI job's whole environment; in the training environment it is
the same command.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import jsonio
from .anomaly import RULES, format_anomaly_table
from .bootstrap import Bootstrap, ImageStats, anomaly_block
from .command import command_parser, run_command
from .files import PanopticFilesError
from .gates import check_gates, compare_reports, significant_drops
from .page.build import Run, build_page
from .page.cli import add_page_options, summary_line
from .score import AnomalyFiles, score_files
from .table import format_table

__all__ = ["main", "table"]


def _gate(text: str) -> tuple[str, float]:
    key, sep, value = text.partition("=")
    try:
        if not sep or not key:
            raise ValueError
        return key.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--min wants KEY=NUMBER (e.g. PQ_unk=25), got {text!r}") from None


def _read(path: str, flag: str) -> object:
    try:
        return json.loads(Path(path).read_text())
    except json.JSONDecodeError as e:
        raise PanopticFilesError(f"{flag} {path} is not valid JSON: {e}") from e
    except OSError as e:
        raise PanopticFilesError(f"{flag} {path} cannot be read ({e.strerror or e})") from e


def _percent(data: object, path: str, flag: str) -> dict[str, float]:
    """The ``percent`` block of a stored report ``data`` read from ``path`` (or a flat
    ``{metric: value}`` object)."""
    if isinstance(data, dict) and isinstance(data.get("percent"), dict):
        data = data["percent"]
    if not isinstance(data, dict) or not all(isinstance(v, (int, float)) for v in data.values()):
        raise PanopticFilesError(f"{flag} {path}: expected a report with a 'percent' object of numbers")
    return data


def table(report: dict) -> str:
    pct = report["percent"]
    iv = report.get("intervals")
    protocol = report.get("inputs", {}).get("gt_protocol")
    lines = [f"ground-truth protocol: {protocol}"] if protocol else []
    if iv:
        lines.append(f"intervals: {100 * iv['ci']:g} % percentile bootstrap over {iv['images']} images, "
                     f"{iv['resamples']} resamples, seed {iv['seed']}")
    lines.append(format_table(pct, intervals=iv))
    if "delta_PQ_known" in pct:
        d = (iv or {}).get("percent", {}).get("delta_PQ_known")
        lines.append(f"{'ΔPQ known (closed - open)':30s} {pct['delta_PQ_known']:7.2f}"
                     + (f" [{d['low']:.2f}, {d['high']:.2f}]" if d else ""))
    pair = report.get("paired")
    if pair:
        lines.append(f"paired against {pair['against']} ({100 * pair['ci']:g} % interval of this - stored, "
                     "share of resamples where the sign changes):")
        for k, v in pair["percent"].items():
            if k.startswith("PQ_"):
                lines.append(f"  {k:28s} {v['difference']:+7.2f} [{v['low']:+6.2f}, {v['high']:+6.2f}]  "
                             f"{v['sign_changes']:.3f}")
    for name, r in report.get("unknown_recall", {}).items():
        lines.append(f"unknown recall {name:15s} {r['recall_percent']:7.2f} ({r['matched']}/{r['total']})")
    if report.get("false_unknowns"):
        lines.append("false unknowns on: " + ", ".join(f"{k} {v}" for k, v in report["false_unknowns"].items()))
    anomaly = report.get("anomaly")
    if anomaly:
        r = anomaly["rules"]
        lines.append(f"SegmentMeIfYouCan's metrics ({r['name']}: predicted components under {r['min_pred']}, "
                     f"ground-truth ones under {r['min_gt']} pixels left out):")
        lines.append(format_anomaly_table(anomaly["values"], anomaly.get("intervals")))
    return "\n".join(lines)


def _add_intervals(report: dict, acc: object, args: argparse.Namespace, closed: object, stored: object,
                   boot: Bootstrap) -> None:
    """``intervals`` (and ``paired`` with the ``--compare`` report ``stored``, the interval of
    ``delta_PQ_known`` with a ``--closed-report`` ``closed`` that keeps per-image statistics) of
    ``boot``'s resamples, drawn from the accumulator ``acc``'s per-image sums."""
    stats = ImageStats.of(acc)
    report["intervals"] = boot.intervals(stats)
    if args.closed_report and isinstance(closed, dict) and "per_image" in closed:
        d = boot.paired(ImageStats.of(closed, f"--closed-report {args.closed_report}"), stats,
                        names=("the --closed-report", "this report"))
        v = d["percent"]["PQ_known"]
        report["intervals"]["percent"]["delta_PQ_known"] = {"value": v["difference"], "low": v["low"],
                                                            "high": v["high"]}
    if args.compare:
        other = ImageStats.of(stored, f"--compare {args.compare}")
        report["paired"] = {"against": args.compare, **boot.paired(
            stats, other, names=("this report", f"--compare {args.compare}"))}


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python -m hyp2former_eval", __doc__)
    ap.add_argument("--gt-json", required=True)
    ap.add_argument("--gt-folder", required=True)
    ap.add_argument("--pred-json", required=True)
    ap.add_argument("--pred-folder", required=True)
    ap.add_argument("--unknown", default=None,
                    help="the unknown category: name or id ('none': closed world; default: the category named "
                         "'unknown' if the GT has one, else closed world)")
    ap.add_argument("--output", help="write the JSON report here")
    ap.add_argument("--closed-report", help="report of the same model in the closed world: adds delta_PQ_known")
    ap.add_argument("--subset", action="store_true", help="score only the GT images that have a prediction")
    ap.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    ap.add_argument("--min", dest="gates", type=_gate, action="append", default=[], metavar="KEY=VALUE",
                    help="fail unless the report's percent metric KEY >= VALUE (repeatable)")
    ap.add_argument("--compare", help="a stored report: fail when a PQ total dropped by more than --tolerance")
    ap.add_argument("--tolerance", type=float, default=0.0, help="points of PQ a --compare may drop (default 0)")
    ap.add_argument("--bootstrap", type=int, default=0, metavar="N",
                    help="resample the images N times: percentile intervals of every total (and paired ones "
                         "with --compare / --closed-report); 0: none (default)")
    ap.add_argument("--seed", type=int, default=0, help="the bootstrap's random seed (default 0)")
    ap.add_argument("--ci", type=float, default=0.95, help="the intervals' coverage (default 0.95)")
    ap.add_argument("--gate-by-interval", action="store_true",
                    help="--compare fails only on a drop whose whole paired interval lies below -tolerance")
    ap.add_argument("--anomaly", action="store_true",
                    help="also SegmentMeIfYouCan's component metrics of the predicted unknown segments")
    ap.add_argument("--anomaly-maps", metavar="FOLDER",
                    help="anomaly-map PNGs named as the prediction PNGs: adds the pixel metrics (implies --anomaly)")
    ap.add_argument("--anomaly-rules", default="SegEval-ObstacleTrack", choices=sorted(RULES),
                    help="the benchmark's component size filters (default: the obstacle track's, 50 / 10 pixels)")
    ap.add_argument("--page", metavar="DIR", help="also write the results page of this run (tools/results_page.py)")
    ap.add_argument("--page-name", default="predictions", help="this run's name on the page (default predictions)")
    ap.add_argument("--page-against", nargs=3, metavar=("NAME", "PRED_JSON", "PRED_FOLDER"),
                    help="the run the page compares this one with")
    add_page_options(ap)
    return ap


def _write_page(args: argparse.Namespace, acc: object, unknown: int | str | None) -> None:
    runs = [Run(args.page_name, args.pred_json, args.pred_folder)]
    if args.page_against:
        runs.insert(0, Run(*args.page_against))
    info = build_page(args.gt_json, args.gt_folder, runs, args.page, images=args.page_images, unknown=unknown,
                      bootstrap=args.bootstrap or 1000, seed=args.seed, ci=args.ci, size=args.page_picture_size,
                      page_size=args.page_rows, drawer=args.page_drawer, workers=args.workers,
                      title=args.page_title, scored={args.page_name: acc}, subset=args.subset)
    print(summary_line(info))


def run(args: argparse.Namespace) -> int:
    if args.gate_by_interval and not (args.compare and args.bootstrap):
        parser().error("--gate-by-interval needs --compare and --bootstrap N")  # argparse's usage line, exit 2
    if args.bootstrap < 0 or not 0 < args.ci < 1:
        parser().error("--bootstrap wants N >= 0 and --ci a coverage in (0, 1), e.g. 0.95")
    if (args.page_against or args.page_images) and not args.page:
        parser().error("--page-against / --page-images need --page DIR")
    unknown: int | str | None = "unknown" if args.unknown is None else args.unknown
    if unknown.lower() == "none":
        unknown = None
    elif unknown.lstrip("-").isdigit():
        unknown = int(unknown)
    try:
        anomaly = (AnomalyFiles(args.anomaly_maps, RULES[args.anomaly_rules])
                   if args.anomaly or args.anomaly_maps else None)
        acc, inputs = score_files(args.gt_json, args.gt_folder, args.pred_json, args.pred_folder, unknown=unknown,
                                  workers=args.workers, subset=args.subset, require_unknown=args.unknown is not None,
                                  anomaly=anomaly)
    except FileNotFoundError as e:  # a folder or PNG that is not there: the convention's one line
        raise PanopticFilesError(str(e)) from e
    report = acc.report(anomaly=False) | {"inputs": inputs}  # the anomaly block below, with its intervals
    closed_data = _read(args.closed_report, "--closed-report") if args.closed_report else None
    stored_data = _read(args.compare, "--compare") if args.compare else None
    if args.closed_report:
        closed = _percent(closed_data, args.closed_report, "--closed-report")
        if "PQ_known" not in closed:
            raise PanopticFilesError(f"--closed-report {args.closed_report}: its 'percent' block has no 'PQ_known'")
        delta = closed["PQ_known"] - report["percent"]["PQ_known"]
        report["percent"]["delta_PQ_known"] = delta
        report["fraction"]["delta_PQ_known"] = delta / 100
    stored = _percent(stored_data, args.compare, "--compare") if args.compare else None
    boot = Bootstrap(args.bootstrap, args.seed, args.ci) if args.bootstrap else None
    if boot is not None:
        _add_intervals(report, acc, args, closed_data, stored_data, boot)
    report.update(anomaly_block(acc, boot))
    for k, v in report.get("anomaly", {}).get("values", {}).items():
        report["percent"][f"anomaly/{k}"] = v
    absent = sorted(k for k, _ in args.gates if k not in report["percent"])
    if absent:
        raise PanopticFilesError(f"--min {', '.join(absent)}: no such metric in this report (it has: "
                                 f"{', '.join(sorted(report['percent']))})")
    if args.output:
        Path(args.output).parent.mkdir(parents=True, exist_ok=True)
        Path(args.output).write_text(jsonio.dumps(report, indent=2))
    print(table(report))
    if args.page:
        _write_page(args, acc, unknown)
    failed = check_gates(report["percent"], dict(args.gates))
    if stored is not None and args.gate_by_interval:
        failed += significant_drops(report["paired"], args.tolerance)
    elif stored is not None:
        failed += compare_reports(report["percent"], stored, args.tolerance)
    for f in failed:
        print(f"gate failed: {f}", file=sys.stderr)
    return 1 if failed else 0


def main(argv: list[str] | None = None) -> int:
    """``python -m hyp2former_eval``; returns the exit status."""
    return run_command(parser(), run, argv)
