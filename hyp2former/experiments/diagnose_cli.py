"""Mining diagnostics of a model on a split with GT unknowns: the candidate pool by kind, GT
unknowns claimed by kept known segments, AUROC of every candidate score, and unknown PQ per K
for the ``s``, a random and the perfect ranking.

    python tools/diagnose_mining.py --config-file zoo://shapes_ow/hyp2former_mnv2 \
        --split shapes_ow_val_open_tune --output output/diagnostics [--limit N] [--opts KEY VALUE ...]

Writes ``OUTPUT/<split>.json``, ``<split>.md`` and ``<split>.png``
(:mod:`hyp2former.experiments.mining_diagnostics` says what each number means). The model's
config gives every setting (object threshold, mining); use a tuning split to choose anything.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from hyp2former_eval.command import command_parser, run_command
from hyp2former_eval.user_errors import CommandError

from .. import jsonio


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python tools/diagnose_mining.py", __doc__)
    ap.add_argument("--config-file", required=True, help="YAML config (with MODEL.WEIGHTS in --opts) or zoo://NAME")
    ap.add_argument("--split", default="shapes_ow_val_open_tune", help="a registered dataset with GT unknowns")
    ap.add_argument("--output", default="output/diagnostics")
    ap.add_argument("--limit", type=int, default=None, help="the first N images only")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random ranking")
    ap.add_argument("--opts", nargs=argparse.REMAINDER, default=[], help="KEY VALUE config overrides")
    return ap


def _main(args: argparse.Namespace) -> int:
    from detectron2.modeling import build_model

    from ..model_zoo import load_checkpoint, load_config
    from . import mining_diagnostics as md

    cfg = load_config(args.config_file, list(args.opts))
    model = build_model(cfg).eval()
    load_checkpoint(model, cfg.MODEL.WEIGHTS)
    start, last = time.perf_counter(), [0.0]

    def progress(i: int, n: int) -> None:
        now = time.perf_counter() - start
        if now - last[0] >= 5.0 or i == n:
            print(f"[diagnose] {i}/{n} images, {i / now:.2f} img/s, ETA {(n - i) * now / i:.0f} s", flush=True)
            last[0] = now

    try:
        report = md.diagnose(model, cfg, args.split, args.limit, args.seed, progress=progress)
    except ValueError as e:
        raise CommandError(str(e)) from None
    report["config"] = args.config_file
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{args.split}.json").write_text(jsonio.dumps(report, indent=1))
    (out / f"{args.split}.md").write_text(md.markdown(report))
    md.plot(report, out / f"{args.split}.png")
    print(md.markdown(report))
    print(f"[diagnose] wrote {out / args.split}.json, .md, .png")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python tools/diagnose_mining.py``: the exit status (bad input: one ``error:`` line, status 2)."""
    return run_command(parser(), _main, argv)
