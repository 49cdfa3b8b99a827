"""Export a model for deployment: ONNX or TorchScript, either taking any padded size.

    python tools/export_model.py --config-file zoo://shapes_ow/hyp2former_mnv2 --format onnx \
        --output output/export/hyp2former_mnv2 [--sizes 128x128 256x320] [--opts KEY VALUE ...]

As detectron2's ``tools/deploy/export_model.py``: ``--config-file`` is a YAML path (with
``MODEL.WEIGHTS`` in ``--opts``: a path or a zoo name) or ``zoo://NAME``. Writes two graphs
(``network``: normalised padded image -> per-query class logits, mask logits, and for
Hyp2Former the query embeddings and proxies; ``postprocess``: those -> panoptic map and
segments, with the model's unknown mining) and ``runtime.json`` (classes, colours, hierarchy,
thresholds, mining settings, normalisation, what each graph takes). ``--sizes``: padded input
sizes, multiples of the size divisibility: the first is traced, all are checked against the
eager model. ``--opts MODEL.PRECISION bfloat16`` exports the network in bfloat16 (TorchScript
only). ``--network-from DIR``: reuse the network graph of an earlier export of the same weights
(checked against the eager network, refused if it differs) and export only the post-processing,
for new inference settings in ``--opts`` (mining, thresholds, anomaly map): seconds instead of the
minutes of an ONNX network. Run the result with ``python -m hyp2former_runtime OUTPUT IMAGE...
--output DIR``.
"""

from __future__ import annotations

import argparse
import logging
import sys

from hyp2former_eval.command import command_parser, run_command

from .formats import FORMATS


def parse_size(text: str) -> tuple[int, int]:
    try:
        h, w = text.lower().split("x")
        return int(h), int(w)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"size {text!r}: expected HxW, e.g. 128x160") from e


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python tools/export_model.py", __doc__)
    ap.add_argument("--config-file", required=True, help="YAML config or zoo://NAME")
    ap.add_argument("--format", choices=FORMATS, default="onnx")
    ap.add_argument("--output", required=True, help="output folder")
    ap.add_argument("--sizes", nargs="+", type=parse_size, default=None,
                    help="padded input sizes HxW (default: the test size, padded)")
    ap.add_argument("--network-from", default=None, metavar="DIR",
                    help="an export of the same weights and format: its network graph is reused (checked first), "
                         "only the post-processing graph is exported")
    ap.add_argument("--verify-dataset", nargs="*", default=[], metavar="DATASET",
                    help="registered datasets to score the export on beside the eager model (same evaluator): "
                         "OUTPUT/verify.json")
    ap.add_argument("--verify-only", action="store_true",
                    help="score the export already in OUTPUT (with --verify-dataset) instead of exporting again")
    ap.add_argument("--opts", nargs=argparse.REMAINDER, default=[], help="KEY VALUE config overrides")
    return ap


def _main(args: argparse.Namespace) -> int:
    from detectron2.data import MetadataCatalog

    from ..model_zoo import load_checkpoint, load_config
    from .exporter import export_model

    handler = logging.StreamHandler()
    handler.setFormatter(logging.Formatter("[export] %(message)s"))
    log = logging.getLogger("hyp2former.export")
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    cfg = load_config(args.config_file, list(args.opts))
    if not cfg.MODEL.WEIGHTS:
        print("error: MODEL.WEIGHTS is empty: give a checkpoint path or a zoo name (--opts MODEL.WEIGHTS ...)",
              file=sys.stderr)
        return 2
    from detectron2.modeling import build_model

    model = build_model(cfg).eval()
    load_checkpoint(model, cfg.MODEL.WEIGHTS)
    meta = MetadataCatalog.get(cfg.DATASETS.TEST[0] if cfg.DATASETS.TEST else cfg.DATASETS.TRAIN[0])
    if not args.verify_only:
        try:
            spec = export_model(model, cfg, meta, args.output, args.format, args.sizes, network_from=args.network_from)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        for row in spec["checked"]:
            worst = max(row["network_max_abs_diff"].values())
            print(f"[export] {row['size'][0]}x{row['size'][1]}: largest |exported - eager| of the network outputs "
                  f"{worst:.2e}")
        precision = "" if spec["precision"] == "float32" else f" (the network in {spec['precision']})"
        print(f"[export] wrote {args.output}: {', '.join(spec['files'].values())}, runtime.json{precision}")
    if args.verify_dataset:
        import tempfile
        from pathlib import Path

        from ..jsonio import dumps
        from .verify import compare_pq

        rows = []
        for ds in args.verify_dataset:
            with tempfile.TemporaryDirectory() as work:
                row = compare_pq(model, cfg, args.output, ds, work)
            rows.append(row)
            print(f"[export] {ds} ({row['images']} images): eager {row['eager']} | exported {row['exported']} | "
                  f"largest difference {row['max_abs_diff']:.2e}")
        (Path(args.output) / "verify.json").write_text(dumps({"config": args.config_file, "rows": rows}, indent=1))
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python tools/export_model.py``: the exit status (bad input: one ``error:`` line, status 2)."""
    return run_command(parser(), _main, argv)
