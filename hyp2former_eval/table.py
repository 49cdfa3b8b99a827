"""The one table of an open-set report: its rows, their names and how every printer lays them out.

A row is a report total (its flat suffix, e.g. ``known_th`` for ``PQ_known_th``) and its label.
:data:`OPEN_SET_ROWS` is the table; :data:`EOPSN_ROWS` is the same totals under the names of
EOPSN's three-way table (known things / unknown things / stuff, and its "All" over the known
classes). :func:`format_table` lays out any rows of a report's ``percent`` block, with the
percentile intervals of an ``intervals`` block beside the values where it is given, as aligned
text (the command line) or a Markdown pipe table (the detectron2 evaluator's log).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

__all__ = ["ALL_TOTALS", "EOPSN_ROWS", "METRICS", "MODEL_ROWS", "OPEN_SET_ROWS", "Row", "Total", "format_table",
           "select_rows"]

METRICS = ("PQ", "SQ", "RQ")


class Row(NamedTuple):
    """One total of the table: ``suffix`` of its flat keys (``PQ_<suffix>``) and its ``label``."""

    suffix: str
    label: str


class Total(NamedTuple):
    """One total of an open-set report, as every printer names it."""

    name: str  # the report's (``report["totals"]``)
    suffix: str  # its flat keys' (``PQ_<suffix>``)
    label: str  # the printed table's
    short: str  # after the metric on the results page (``PQ known things``)


# The one list of the totals: the report's mapping (report.TOTALS), the printed table's rows and the
# results page's keys are taken from it.
ALL_TOTALS = (
    Total("known", "known", "known", "known"),
    Total("known_things", "known_th", "known things", "known things"),
    Total("known_stuff", "known_st", "known stuff", "known stuff"),
    Total("unknown", "unk", "unknown", "unknown"),
    Total("unknown_within", "unk_within", "unknown (within)", "unknown within"),
    Total("unknown_outside", "unk_outside", "unknown (outside)", "unknown outside"),
    Total("all", "all", "all (panopticapi All)", "all"),
    Total("things", "things", "things (panopticapi Things)", "things"),
    Total("stuff", "stuff", "stuff (panopticapi Stuff)", "stuff"),
)
OPEN_SET_ROWS = tuple(Row(t.suffix, t.label) for t in ALL_TOTALS)
MODEL_ROWS = OPEN_SET_ROWS[:6]  # what a training run logs: the known and unknown totals
EOPSN_ROWS = (Row("known", "All"), Row("known_th", "Known Things"), Row("unk", "Unknown Things"),
              Row("known_st", "Stuff"))


def select_rows(rows: Sequence[Row], percent: Mapping[str, float], unknown: bool = True,
                kinds: bool = True) -> list[Row]:
    """The rows of ``rows`` that ``percent`` has, less the unknown ones (``unknown=False``: a
    closed-mode model predicts none) or the per-kind ones (``kinds=False``: the dataset has none)."""
    out = []
    for r in rows:
        if f"PQ_{r.suffix}" not in percent:
            continue
        if r.suffix.startswith("unk") and (not unknown or (r.suffix != "unk" and not kinds)):
            continue
        out.append(r)
    return out


def _interval(intervals: Mapping | None, key: str, digits: int) -> str:
    if not intervals or key not in intervals.get("percent", {}):
        return ""
    v = intervals["percent"][key]
    return f"[{v['low']:.{digits}f}, {v['high']:.{digits}f}]"


def format_table(percent: Mapping[str, float], rows: Sequence[Row] = OPEN_SET_ROWS, intervals: Mapping | None = None,
                 style: str = "text", digits: int = 2, interval_metrics: Sequence[str] = METRICS) -> str:
    """The rows of ``rows`` that ``percent`` holds (percent values), PQ / SQ / RQ each.

    Args:
        intervals: a report's ``intervals`` block: ``[low, high]`` beside each metric of
            ``interval_metrics`` (text) or in one column per metric (pipe).
        style: ``"text"`` (aligned columns) or ``"pipe"`` (a Markdown table, labels capitalised).
    """
    rows = [r for r in rows if f"PQ_{r.suffix}" in percent]
    with_iv = [m for m in interval_metrics if intervals]
    if style == "pipe":
        head = ["", *METRICS, *(f"{m} {100 * intervals['ci']:g} % interval" for m in with_iv)]
        body = [[r.label[:1].upper() + r.label[1:], *(f"{percent[f'{m}_{r.suffix}']:.{digits}f}" for m in METRICS),
                 *(_interval(intervals, f"{m}_{r.suffix}", digits) for m in with_iv)] for r in rows]
        widths = [max(len(str(c)) for c in col) for col in zip(head, *body)]

        def line(cells: Sequence[str], left: int = 1) -> str:
            return "| " + " | ".join(c.ljust(w) if i < left else c.rjust(w)
                                     for i, (c, w) in enumerate(zip(cells, widths))) + " |"

        rule = "|" + "|".join(":" + "-" * (w + 1) if i == 0 else "-" * (w + 1) + ":"
                              for i, w in enumerate(widths)) + "|"
        return "\n".join([line(head), rule, *(line(b) for b in body)])
    if style != "text":
        raise ValueError(f"style is 'text' or 'pipe', got {style!r}")
    width = 17 if with_iv else 0
    lines = [f"{'total':30s} " + " ".join(f"{m:>7s}{'':{width}s}" for m in METRICS).rstrip()]
    for r in rows:
        cells = []
        for m in METRICS:
            iv = _interval(intervals, f"{m}_{r.suffix}", digits) if m in with_iv else ""
            cells.append(f"{percent[f'{m}_{r.suffix}']:7.{digits}f}" + (f" {iv}" if iv else "").ljust(width))
        lines.append(f"{r.label:30s} " + " ".join(cells).rstrip())
    return "\n".join(lines)
