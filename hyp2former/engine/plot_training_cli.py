"""Loss and PQ curves of a training run, from its ``metrics.json``.

    python tools/plot_training.py OUTPUT_DIR [OUTPUT_DIR ...] [--out OUTPUT_DIR/training_curve.png]

Prints the evaluations (iteration, PQ, PQ_th, PQ_st) as a table and writes a two-panel PNG
(several runs: side by side, PQ and PQ_th of each).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hyp2former_eval.command import command_parser, run_command
from hyp2former_eval.user_errors import CommandError


def read(run: Path) -> tuple[list[tuple[int, float]], list[dict]]:
    path = run / "metrics.json"
    if not path.is_file():
        raise CommandError(f"{path} not found: is {run} a training OUTPUT_DIR?")
    losses, evals = [], []
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        m = json.loads(line)
        if "total_loss" in m:
            losses.append((m["iteration"], m["total_loss"]))
        pq = {k.split("/", 1)[1]: v for k, v in m.items() if k.startswith("panoptic_seg/")}
        if pq:
            evals.append({"iteration": m["iteration"], **pq})
    return losses, evals


def eval_split(run: Path) -> str:
    """The split the run evaluated on during training (its config's ``DATASETS.TEST``)."""
    cfg = run / "config.yaml"
    if cfg.is_file():
        import yaml

        test = (yaml.safe_load(cfg.read_text()).get("DATASETS") or {}).get("TEST") or []
        if test:
            return ", ".join(test)
    return "the config's test split"


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python tools/plot_training.py", __doc__)
    ap.add_argument("run", nargs="+", help="one or more training OUTPUT_DIRs (drawn side by side)")
    ap.add_argument("--out", default=None, help="PNG (default: the first run's training_curve.png)")
    return ap


def _main(args: argparse.Namespace) -> int:
    runs = [Path(r) for r in args.run]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # (here: --help answers without loading matplotlib)

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    keys = ("PQ", "PQ_th", "PQ_st") if len(runs) == 1 else ("PQ", "PQ_th")
    for i, run in enumerate(runs):
        losses, evals = read(run)
        color = f"C{i}"
        name = run.name if len(runs) > 1 else ""
        if losses:
            a.plot(*zip(*losses), lw=1, color=color if len(runs) > 1 else None, label=name or None)
        for j, key in enumerate(keys):
            pts = [(e["iteration"], e[key]) for e in evals if key in e]
            if pts:
                style = {"color": color, "ls": ("-", "--", ":")[j]} if len(runs) > 1 else {}
                b.plot(*zip(*pts), marker="o", label=f"{name} {key}".strip(), **style)
        print(f"{run}: evaluations on {eval_split(run)}")
        print(f"{'iteration':>9} {'PQ':>7} {'PQ_th':>7} {'PQ_st':>7}")
        for e in evals:
            print(f"{e['iteration']:>9} {e.get('PQ', 0):>7.2f} {e.get('PQ_th', 0):>7.2f} {e.get('PQ_st', 0):>7.2f}")
    a.set_xlabel("iteration")
    a.set_ylabel("total loss")
    a.set_title("training loss")
    if len(runs) > 1:
        a.legend()
    b.set_xlabel("iteration")
    b.set_ylabel(f"PQ ({eval_split(runs[0])})")
    b.set_title("evaluation")
    b.legend()
    out = Path(args.out) if args.out else runs[0] / "training_curve.png"
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    print(f"wrote {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python tools/plot_training.py``: the exit status (bad input: one ``error:`` line, status 2)."""
    return run_command(parser(), _main, argv)
