"""The zoo report of ``make demo`` (``tools/zoo_eval.py``): the zoo models (or training output
folders) evaluated on ``shapes_ow`` v2 with the settings of their configs, Table 5's rows, the
stored seed tables and the pictures, as ``summary.json`` / ``summary.md``. Runs in a checkout
(it calls ``tools/plot_hierarchy_distances.py`` and reads ``docs/paper_tables/tables.json``)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from detectron2.data import DatasetCatalog, MetadataCatalog

from ..predictor import Predictor, draw_panoptic
from . import protocol as owp

__all__ = ["BASELINE", "CLOSED", "HYP2FORMER", "KEYS", "OPEN", "PAPER_K", "Stages", "fmt", "markdown", "pictures",
           "stored_seed_rows", "table5_rows", "zoo_cfg"]

REPO = Path(__file__).resolve().parents[2]  # the checkout (tools/, docs/)
BASELINE = "shapes_ow/mask2former_mnv2"
HYP2FORMER = "shapes_ow/hyp2former_mnv2"
CLOSED, OPEN = "shapes_ow_val_closed", "shapes_ow_val_open"
KEYS = ("PQ", "SQ", "RQ", "PQ_th", "SQ_th", "RQ_th", "PQ_st", "SQ_st", "RQ_st")
PAPER_K = 0  # MODEL.HYP2FORMER.MINING.TOP_K 0 = ceil(Q / 10), the paper's rule
TABLE5 = (
    {"row": "no hierarchy, all remaining", "model": "baseline", "hierarchy": False, "mining": "all_remaining"},
    {"row": "hierarchy, all remaining", "model": "hyp2former", "hierarchy": True, "mining": "all_remaining"},
    {"row": "hierarchy, hierarchy mining", "model": "hyp2former", "hierarchy": True, "mining": "hierarchy",
     "top_k": PAPER_K},
)
STORED_TABLES = REPO / "docs" / "paper_tables" / "tables.json"


def table5_rows(hyp_model: str) -> list[dict]:
    """Table 5's rows: the paper's three, and hierarchy mining with the K of the model's config
    when it is not the paper's (a zoo config's K was chosen on val_open_tune)."""
    rows = [dict(r) for r in TABLE5]
    k = int(owp.model_config(hyp_model).MODEL.HYP2FORMER.MINING.TOP_K)
    if k != PAPER_K:
        rows.append({"row": f"hierarchy, hierarchy mining, K = {k} (the config's)", "model": "hyp2former",
                     "hierarchy": True, "mining": "hierarchy", "top_k": k})
    return rows


def zoo_cfg(name: str, mining: str, dataset: str):
    """Config of zoo model / run folder ``name`` with ``mining`` on ``dataset`` (every other
    setting the config's)."""
    cfg = owp.model_config(name)
    cfg.defrost()
    cfg.MODEL.DEVICE = "cpu"
    cfg.MODEL.HYP2FORMER.MINING.MODE = mining
    cfg.DATASETS.TEST = (dataset,)
    cfg.freeze()
    return cfg


class Stages:
    """Prints ``[demo] i/n what (images)`` before a stage and its time after."""

    def __init__(self, total: int) -> None:
        self.total, self.done = total, 0

    def run(self, what: str, images: int, fn):
        self.done += 1
        print(f"[demo] {self.done}/{self.total} {what} ({images} images) ...", flush=True)
        start = time.perf_counter()
        out = fn()
        print(f"[demo] {self.done}/{self.total} done in {time.perf_counter() - start:.1f} s", flush=True)
        return out


def pictures(out_dir: Path, model: str, num: int) -> dict:
    """Overlays of val_open with the full method (the config's settings, as in the tables), and
    one hierarchy-distance tree."""
    cfg = zoo_cfg(model, "hierarchy", OPEN)
    predictor = Predictor(cfg)
    meta = MetadataCatalog.get(OPEN)
    paths, tree_input = [], None
    for rec in DatasetCatalog.get(OPEN)[:num]:
        image = cv2.imread(rec["file_name"])[..., ::-1].copy()  # RGB, the config's format
        pan, segs = predictor(image)["panoptic_seg"]
        if tree_input is None and any(s["category_id"] == meta.unknown_contiguous_id for s in segs):
            tree_input = rec["file_name"]
        drawn = draw_panoptic(image, pan, segs, meta, meta.unknown_contiguous_id, scale=3.0)
        raw = cv2.resize(image, (drawn.shape[1], drawn.shape[0]), interpolation=cv2.INTER_NEAREST)
        path = out_dir / f"{Path(rec['file_name']).stem}.png"
        cv2.imwrite(str(path), np.concatenate([raw, drawn], 1)[..., ::-1])
        paths.append(path.name)
    out = {"overlays": paths}
    if tree_input is not None:
        tree = out_dir / "hierarchy_distances.png"
        run = Path(model)
        config = str(run / "config.yaml") if run.is_dir() else f"zoo://{model}"
        cmd = [sys.executable, str(REPO / "tools" / "plot_hierarchy_distances.py"), "--config-file",
               config, "--input", tree_input, "--output", str(tree),
               "--opts", "MODEL.HYP2FORMER.MINING.MODE", "hierarchy", "MODEL.DEVICE", "cpu"]
        if run.is_dir():
            cmd += ["MODEL.WEIGHTS", str(run / "model_final.pth")]
        res = subprocess.run(cmd, check=True, capture_output=True, text=True)
        out["hierarchy_distances"] = {"picture": tree.name, **json.loads(res.stdout.strip().splitlines()[-1])}
    return out


def fmt(v: float, digits: int = 1) -> str:
    return "—" if v != v else f"{v:.{digits}f}"


def stored_seed_rows() -> dict[str, dict]:
    """Table 5's mean ± sd over seeds from ``docs/paper_tables/tables.json`` (empty if absent)."""
    if not STORED_TABLES.is_file():
        return {}
    data = json.loads(STORED_TABLES.read_text())
    return {r["label"]: r["summary"] for r in data["tables"]["table5"]["rows"]}


def markdown(s: dict) -> str:
    lines = ["# Hyp2Former demo: the model zoo on shapes_ow v2", "",
             "## Closed world (`val_closed`, mining off)", "",
             "Object-mask threshold: the model config's (a zoo config's was chosen on `val_open_tune`).", "",
             "| model | object threshold | PQ | SQ | RQ | PQ_th | PQ_st | s / image |",
             "|---|---|---|---|---|---|---|---|"]
    for name, m in s["models"].items():
        v = m["val_closed"]
        lines.append(f"| {name} | {m['object_mask_threshold']:g} | {fmt(v['PQ'])} | "
                     f"{fmt(v['SQ'])} | {fmt(v['RQ'])} | {fmt(v['PQ_th'])} | "
                     f"{fmt(v['PQ_st'])} | {m['infer_s_per_image']:.3f} |")
    lines += ["", "## Table 5 on shapes_ow v2, zoo weights (seed 42)", "",
              "Unknown: `val_open` (all / within-taxonomy / out-of-taxonomy); known: `val_closed` with the "
              "row's mining, and on `val_open`; FU: false unknowns on stuff / clutter / known things.", "",
              "| hierarchy | mining | PQ_unk | within | outside | SQ_unk | RQ_unk | PQ_known | PQ_known open | "
              "ΔPQ | AUROC s | FU stuff / clutter / things |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in s["table5"]:
        k = r.get("top_k")
        mining = r["mining"] if k is None else f"{r['mining']}, K = {'ceil(Q/10)' if k == PAPER_K else k}"
        lines.append(
            f"| {'yes' if r['hierarchy'] else 'no'} | {mining} | {fmt(r['PQ_unk'])} | {fmt(r['PQ_unk_within'])} | "
            f"{fmt(r['PQ_unk_outside'])} | {fmt(r['SQ_unk'])} | {fmt(r['RQ_unk'])} | {fmt(r['PQ_known'])} | "
            f"{fmt(r['PQ_known_open'])} | {fmt(r['delta_PQ'], 2)} | {fmt(r['AUROC_s'])} | "
            + " / ".join(f"{r[k]:.0f}" for k in ("false_unknown_stuff", "false_unknown_clutter",
                                                 "false_unknown_known_thing")) + " |")
    classes = sorted({c for r in s["table5"] for c in r["unknown_recall"]})
    if classes:
        lines += ["", "Unknown recall per held-out class (%):", "", "| row | " + " | ".join(classes) + " |",
                  "|---" * (len(classes) + 1) + "|"]
        for r in s["table5"]:
            rec = r["unknown_recall"]
            lines.append(f"| {r['row']} | " + " | ".join(fmt(rec.get(c, float("nan"))) for c in classes) + " |")
    seeds = s.get("seeds_table5", {})
    if seeds:
        lines += ["", "## Table 5 over seeds (stored metrics, `docs/paper_tables/tables.json`)", "",
                  "| row | seeds | PQ_unk | PQ_known | ΔPQ | AUROC s |", "|---|---|---|---|---|---|"]
        for label, sm in seeds.items():
            if not sm["seeds"]:
                lines.append(f"| {label} | none yet | — | — | — | — |")
                continue
            cells = [owp.format_mean_sd(sm[k], d)
                     for k, d in (("PQ_unk", 1), ("PQ_known", 1), ("delta_PQ", 2), ("AUROC_s", 1))]
            lines.append(f"| {label} | {', '.join(map(str, sm['seeds']))} | " + " | ".join(cells) + " |")
    pics = s.get("pictures", {})
    if pics:
        lines += ["", "## Pictures (input | prediction, unknown in red)", ""]
        lines += [f"![{p}]({p})" for p in pics.get("overlays", [])]
        if "hierarchy_distances" in pics:
            lines += ["", f"![hierarchy distances]({pics['hierarchy_distances']['picture']})"]
    return "\n".join(lines) + "\n"


