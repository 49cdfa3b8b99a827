"""Choose mining settings on ``val_open_tune`` (never on ``val_open``), writing what was tried.

    python tools/tune_mining.py --model RUN_DIR_OR_ZOO_NAME [--top-k 1,2,3,4,6] [--beta 1]
        [--object-threshold T] [--dataset shapes_ow_val_open_tune] [--output docs/paper_tables/tuning/NAME.json]

Evaluates hierarchy mining for every (K, β) of the grid on the tuning split and picks the
setting with the highest unknown PQ there (ties: the smaller K, then the β closest to the
paper's rule, 1 on small class sets).

    python tools/tune_mining.py --model RUN --object-thresholds 0.8,0.6,0.4,0.25 [--output ...]

instead sweeps ``MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD`` (the known queries' score
threshold) in closed mode and picks the highest known PQ there (ties: the higher threshold);
with ``--open-world MODE`` (the second protocol) it sweeps it in mining mode ``MODE`` and picks
the highest mean of known and unknown PQ there.

    python tools/tune_mining.py --model RUN --extension mask_quality|known_rejection [--mode hierarchy]
        [--object-threshold T] [--top-k K]

tunes one of the two opt-in extensions (not the paper's method;
:mod:`hyp2former.modeling.postprocess.extensions`) for mining ``--mode`` and picks the highest mean
of known and unknown PQ (ties: the earlier trial; the first is the extension off).
Every trial, the choice and the rule go to the output JSON
(:mod:`hyp2former.experiments.tuning`, which ``tools/paper_tables.py`` uses too); a report split
is refused.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hyp2former_eval.command import command_parser, run_command
from hyp2former_eval.user_errors import CommandError

from .. import jsonio
from . import defaults

__all__ = ["main"]


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python tools/tune_mining.py", __doc__)
    ap.add_argument("--model", required=True, help="training output folder or zoo name")
    ap.add_argument("--dataset", default=defaults.TUNING_SPLIT)
    ap.add_argument("--top-k", default=",".join(map(str, defaults.TOP_K_GRID)), help="comma-separated K values")
    ap.add_argument("--beta", default="", help="comma-separated β values (default: the config's)")
    ap.add_argument("--object-threshold", type=float, default=None,
                    help="the object-mask threshold of the K / β sweep (default: the config's)")
    ap.add_argument("--object-thresholds", default="",
                    help="comma-separated object-mask thresholds: sweep those in closed mode instead")
    ap.add_argument("--open-world", default="", metavar="MODE",
                    help="with --object-thresholds: the second protocol, the threshold with the highest mean of "
                         "known and unknown PQ of mining MODE (e.g. hierarchy) instead of closed-mode known PQ")
    ap.add_argument("--extension", default="", choices=("", *defaults.EXTENSIONS),
                    help="tune an opt-in extension (not the paper's) instead")
    ap.add_argument("--mode", default="hierarchy", help="with --extension: the mining mode it extends")
    ap.add_argument("--output", default="")
    return ap


def main(argv: list[str] | None = None) -> int:
    """``python tools/tune_mining.py``: the exit status (bad input: one ``error:`` line, status 2)."""
    return run_command(parser(), _main, argv)


def _main(args: argparse.Namespace) -> int:
    from ..evaluation.progress import show_inference_progress
    from . import protocol, tuning

    try:
        protocol.model_config(args.model)  # registers the datasets its config describes (DATASETS.REGISTER)
        tuning.check_split(args.dataset)
    except ValueError as e:
        raise CommandError(str(e)) from None
    show_inference_progress()
    out, path, what = _sweep(args, Path(args.model).name.replace("/", "__"))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(jsonio.dumps(out, indent=2))
    print(f"[tune] chose {what}; wrote {path}")
    return 0


def _sweep(args: argparse.Namespace, stem: str) -> tuple[dict, Path, str]:
    """The record, its path and the choice in words, of the sweep ``args`` ask for."""
    from . import tuning

    if args.extension:
        k = int(args.top_k) if args.top_k.isdigit() else None
        out = tuning.tune_extension(args.model, args.extension, args.mode, args.dataset, args.object_threshold, k)
        path = Path(args.output or f"output/tuning/{stem}_{args.extension}.json")
        what = f"{args.extension} {out['chosen'] or 'off'}"
    elif args.object_thresholds:
        out = tuning.tune_object_threshold(args.model, args.dataset,
                                           tuple(float(t) for t in args.object_thresholds.split(",")),
                                           open_world_mode=args.open_world or None)
        suffix = "_open_world" if args.open_world else ""
        path = Path(args.output or f"output/tuning/{stem}_threshold{suffix}.json")
        what = f"object threshold {out['chosen']['object_mask_threshold']:g}" + (
            " (open-world protocol)" if args.open_world else "")
    else:
        betas = tuple(float(b) for b in args.beta.split(",")) if args.beta else (None,)
        out = tuning.tune_top_k(args.model, args.dataset, tuple(int(k) for k in args.top_k.split(",")), betas,
                                args.object_threshold)
        path = Path(args.output or f"output/tuning/{stem}.json")
        beta = out["chosen"]["beta"]
        what = f"K = {out['chosen']['top_k']}" + ("" if beta is None else f", β = {beta:g}")
    return out, path, what
