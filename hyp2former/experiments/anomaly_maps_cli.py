"""Compare the dense anomaly maps on one network (RbA's as the reference), or choose the default.

    python tools/compare_anomaly_maps.py --model shapes_ow/hyp2former_mnv2 [--mode hierarchy]
        [--model shapes_ow/mask2former_mnv2 --mode all_remaining] [--dataset shapes_ow_val_open]
        [--maps rba,dense,hierarchy,max_softmax,max_logit] [--resamples 1000] [--output DIR]

Runs each model once per image and every map of ``MODEL.HYP2FORMER.MINING.ANOMALY_MAP`` from the
same outputs; writes ``DIR/anomaly_maps.json`` and ``DIR/anomaly_maps.md``: per map the pixel
AUPRC / FPR95 / AUROC and the thresholded map's component sIoU / PPV / mean F1 with 95 % intervals,
and each map minus RbA's with the paired interval (the same resamples of the same images).

    python tools/compare_anomaly_maps.py --choose [--dataset shapes_ow_val_open_tune]

chooses the map of the first model on a tuning split (a report split is refused) by the rule of
:data:`hyp2former.experiments.defaults.ANOMALY_MAP_RULE` and writes every map tried, the rule and
the choice to ``--record`` (default ``docs/anomaly_maps/choice.json``).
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
    ap = command_parser("python tools/compare_anomaly_maps.py", __doc__)
    ap.add_argument("--model", action="append", default=[],
                    help=f"zoo name or training output folder (repeatable; default {defaults.HYP2FORMER})")
    ap.add_argument("--mode", action="append", default=[],
                    help="each --model's mining mode, in order (default: hierarchy for a model with the hyperbolic "
                         "branch, else all_remaining)")
    ap.add_argument("--dataset", default="", help=f"default {defaults.OPEN} ({defaults.TUNING_SPLIT} with --choose)")
    ap.add_argument("--maps", default="", help="comma-separated maps (default: every dense map the mode gives)")
    ap.add_argument("--resamples", type=int, default=1000, help="bootstrap resamples of the images (default 1000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--output", default="output/anomaly_maps", help="folder of anomaly_maps.json / .md")
    ap.add_argument("--choose", action="store_true", help="choose the default map on the tuning split and record it")
    ap.add_argument("--record", default=defaults.ANOMALY_MAP_RECORD, help="with --choose: the record's path")
    return ap


def main(argv: list[str] | None = None) -> int:
    """``python tools/compare_anomaly_maps.py``: the exit status (bad input: one ``error:`` line, status 2)."""
    return run_command(parser(), _main, argv)


def _main(args: argparse.Namespace) -> int:
    from ..evaluation.progress import show_inference_progress
    from ..modeling.postprocess.anomaly import DENSE_MAPS
    from . import anomaly_maps, protocol, tuning

    models = args.model or [defaults.HYP2FORMER]
    if len(args.mode) > len(models):
        raise CommandError(f"{len(args.mode)} --mode values for {len(models)} --model values")
    dataset = args.dataset or (defaults.TUNING_SPLIT if args.choose else defaults.OPEN)
    maps = [m for m in args.maps.split(",") if m]
    bad = sorted(set(maps) - set(DENSE_MAPS))
    if bad:
        raise CommandError(f"--maps {','.join(bad)}: not a dense anomaly map; one of {', '.join(DENSE_MAPS)}")
    modes = []
    try:
        for i, model in enumerate(models):
            cfg = protocol.model_config(model)  # (registers the datasets its config describes)
            modes.append(args.mode[i] if i < len(args.mode) else
                         "hierarchy" if cfg.MODEL.HYP2FORMER.HYPERBOLIC_ON else "all_remaining")
        if args.choose:
            tuning.check_split(dataset)
    except ValueError as e:
        raise CommandError(str(e)) from None
    show_inference_progress()
    results = []
    for model, mode in zip(models, modes):
        chosen = [m for m in maps if m in anomaly_maps.maps_for(model, mode)] if maps else None
        results.append(anomaly_maps.compare(model, mode, dataset, chosen, args.resamples, args.seed))
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    (out / "anomaly_maps.json").write_text(jsonio.dumps(results, indent=2))
    table = anomaly_maps.markdown(results)
    (out / "anomaly_maps.md").write_text(table)
    print(table)
    print(f"[anomaly maps] wrote {out / 'anomaly_maps.json'} and {out / 'anomaly_maps.md'}")
    if args.choose:
        choice = anomaly_maps.choose(results[0])
        record = Path(args.record)
        record.parent.mkdir(parents=True, exist_ok=True)
        record.write_text(jsonio.dumps({"chosen": choice, "rule": defaults.ANOMALY_MAP_RULE,
                                        "rule_key": defaults.ANOMALY_MAP_RULE_KEY, "tried": results[0]}, indent=2))
        print(f"[anomaly maps] chose {choice} ({defaults.ANOMALY_MAP_RULE}); wrote {record}")
    return 0
