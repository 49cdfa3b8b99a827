#!/usr/bin/env python
"""The results page for 300 images: its build time (scoring, drawing) with each drawer, its size
on disk and, where Debian's Chromium is installed, the time until it is rendered in the browser.

    python benchmarks/bench_results_page.py [--reps 1] [--workers N] [--json PATH]

The two prediction sets are the zoo pair's on ``shapes_ow`` ``val_open`` (300 images of 128 px,
pictures at the default 384 px): the baseline with ``all_remaining`` and Hyp2Former with its
shipped mining, written once by the detectron2 evaluator (``TEST.PREDICTIONS_DIR``), as
``make demo`` writes them. Each drawer then builds the page ``--reps`` times (median); the
browser opens the last page built ``--reps`` times from disk. OpenMP threads sleep while they wait
(``OMP_WAIT_POLICY=PASSIVE`` unless set), as in ``make demo``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from benchmarks_common import help_first


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=1)
    ap.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    ap.add_argument("--json", default="")
    return ap


help_first(parser)  # --help answers here, before the heavy imports below

from hyp2former_eval.command import thread_policy

thread_policy()  # as make demo and the tools: OpenMP threads sleep while they wait (before torch loads)

from detectron2.data import DatasetCatalog

from benchmarks_common import write_json
from hyp2former.experiments import protocol as owp
from hyp2former.experiments.zoo_report import BASELINE, HYP2FORMER, OPEN, results_page


def open_in_browser(page: Path, reps: int) -> list[float] | None:
    """Seconds from navigation until the page says it is rendered (Selenium + Debian's Chromium)."""
    from hyp2former_eval.page.browser import BrowserMissing, headless_chromium

    try:
        driver = headless_chromium()
    except BrowserMissing:
        return None
    try:
        times = []
        for _ in range(reps):
            driver.get("about:blank")
            start = time.perf_counter()
            driver.get(page.as_uri())
            while driver.execute_script("return document.body && document.body.dataset.ready") != "1":
                time.sleep(0.005)
            times.append(time.perf_counter() - start)
        return times
    finally:
        driver.quit()


def main() -> int:
    args = parser().parse_args()
    import torch

    work = Path(tempfile.mkdtemp(prefix="bench_page_"))
    n = len(DatasetCatalog.get(OPEN))
    print(f"[bench] writing the zoo pair's predictions on {OPEN} ({n} images) ...", flush=True)
    owp.evaluate(BASELINE, "all_remaining", OPEN, predictions_dir=work / "baseline", loader_workers=0)
    owp.evaluate(HYP2FORMER, "hierarchy", OPEN, predictions_dir=work / "hyp2former", loader_workers=0)
    passes = {"baseline": work / "baseline", "hyp2former": work / "hyp2former"}
    rows, last = {}, None
    for drawer in ("opencv", "detectron2"):
        builds = []
        for rep in range(args.reps):
            info = results_page(work / f"page_{drawer}", passes, drawer=drawer, workers=args.workers)
            builds.append(info)
            print(f"[bench] {drawer} {rep + 1}/{args.reps}: {info['seconds']:.1f} s", flush=True)
        page_dir = work / f"page_{drawer}" / "results_page"
        html = (page_dir / "index.html").stat().st_size
        rows[drawer] = {"build_s": statistics.median(b["seconds"] for b in builds),
                        "score_s": statistics.median(b["score_s"] for b in builds),
                        "draw_s": statistics.median(b["draw_s"] for b in builds),
                        "mb": builds[-1]["bytes"] / 1e6, "html_kb": html / 1e3,
                        "pictures": len(list((page_dir / "pictures").iterdir()))}
        last = page_dir / "index.html"
    opened = open_in_browser(last, max(3, args.reps))
    workers = args.workers or os.cpu_count()
    print(f"\nresults page, {n} images x 2 runs, 384 px pictures; {workers} worker processes; median of "
          f"{args.reps}; torch {torch.__version__}")
    print(f"{'drawer':12s} {'build s':>8s} {'score s':>8s} {'draw s':>8s} {'ms/image':>9s} {'MB':>6s} "
          f"{'html kB':>8s} {'files':>6s}")
    for name, r in rows.items():
        print(f"{name:12s} {r['build_s']:8.1f} {r['score_s']:8.2f} {r['draw_s']:8.1f} "
              f"{1000 * r['build_s'] / n:9.0f} {r['mb']:6.1f} {r['html_kb']:8.0f} {r['pictures']:6d}")
    if opened is not None:
        print(f"Chromium (headless) renders the page from disk in {statistics.median(opened):.3f} s "
              f"(median of {len(opened)} loads: {', '.join(f'{t:.3f}' for t in opened)})")
    else:
        print("Chromium and ChromeDriver are not installed here: no browser timing")
    write_json(args.json, {"images": n, "reps": args.reps, "workers": workers, "drawers": rows,
                           "browser_render_s": opened})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
