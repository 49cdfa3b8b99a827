"""The zoo report of ``make demo`` (``tools/zoo_eval.py``): the zoo models (or training output
folders) evaluated on ``shapes_ow`` v2 with the settings of their configs, Table 5's rows, the
stored seed tables and the pictures, as ``summary.json`` / ``summary.md``. Runs in a checkout
(it calls ``tools/plot_hierarchy_distances.py`` and reads ``docs/paper_tables/tables.json``)."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from detectron2.data import DatasetCatalog, MetadataCatalog

from ..evaluation.progress import INFERENCE_LOGGER, show_inference_progress
from ..predictor import Predictor, draw_anomaly, draw_panoptic
from . import protocol as owp
from .defaults import ANOMALY_MAP, BASELINE, CLOSED, HYP2FORMER, OPEN
from .hierarchy_plot_cli import draw_segment_distances

__all__ = ["BASELINE", "CLOSED", "HYP2FORMER", "KEYS", "OPEN", "PAPER_K", "Stages", "fmt", "markdown", "pictures",
           "results_page", "shipped_row", "split_task", "stored_seed_rows", "table5_rows", "worker_plan", "zoo_cfg"]

REPO = Path(__file__).resolve().parents[2]  # the checkout (docs/)
KEYS = ("PQ", "SQ", "RQ", "PQ_th", "SQ_th", "RQ_th", "PQ_st", "SQ_st", "RQ_st")
PAPER_K = 0  # MODEL.HYP2FORMER.MINING.TOP_K 0 = ceil(Q / 10), the paper's rule
TABLE5 = (
    {"row": "no hierarchy, all remaining", "model": "baseline", "hierarchy": False, "mining": "all_remaining"},
    {"row": "hierarchy, all remaining", "model": "hyp2former", "hierarchy": True, "mining": "all_remaining"},
    {"row": "hierarchy, hierarchy mining", "model": "hyp2former", "hierarchy": True, "mining": "hierarchy",
     "top_k": PAPER_K},
)
STORED_TABLES = REPO / "docs" / "paper_tables" / "tables.json"


SCOPE_RECORD = REPO / "docs" / "tradeoff" / "scope_choice.json"


def table5_rows(hyp_model: str, scope_record: Path = SCOPE_RECORD) -> list[dict]:
    """Table 5's rows: the paper's three (hierarchy mining with the config's K scope), the other
    K scope at its own K chosen on val_open_tune (``scope_record``, ``tools/tradeoff.py``'s, when
    it was made for this model), and last hierarchy mining with the K of the model's config when
    it is not the paper's (a zoo config's K was chosen on val_open_tune)."""
    mining = owp.model_config(hyp_model).MODEL.HYP2FORMER.MINING
    k, scope = int(mining.TOP_K), str(mining.TOP_K_SCOPE)
    rows = [dict(r, scope=scope) if r["mining"] == "hierarchy" else dict(r) for r in TABLE5]
    record = json.loads(Path(scope_record).read_text()) if Path(scope_record).is_file() else {}
    if record.get("model") == hyp_model:  # the record's K per scope was chosen for this model
        for other, chosen in record["per_scope"].items():
            if other != scope:
                rows.append({"row": f"hierarchy, hierarchy mining, K counts {other}, K = {chosen['top_k']} (chosen "
                                    "for it on val_open_tune)", "model": "hyp2former", "hierarchy": True,
                             "mining": "hierarchy", "top_k": int(chosen["top_k"]), "scope": other})
    if k != PAPER_K:
        rows.append({"row": f"hierarchy, hierarchy mining, K = {k} (the config's)", "model": "hyp2former",
                     "hierarchy": True, "mining": "hierarchy", "top_k": k, "scope": scope})
    return rows


def shipped_row(rows: list[dict], hyp_model: str) -> int:
    """The index of the Table 5 row that runs Hyp2Former as its config ships it (hierarchy mining
    with the config's K and K scope): the row the results page compares with the baseline."""
    mining = owp.model_config(hyp_model).MODEL.HYP2FORMER.MINING
    k, scope = int(mining.TOP_K), str(mining.TOP_K_SCOPE)
    for i, r in enumerate(rows):
        if r["mining"] == "hierarchy" and int(r.get("top_k", PAPER_K)) == k and r.get("scope") == scope:
            return i
    raise ValueError(f"no Table 5 row runs {hyp_model} with its config's K = {k} ({scope})")


def results_page(out_dir: Path, passes: dict[str, Path], split: str = OPEN, **options) -> dict:
    """The results page of ``tools/results_page.py`` for ``passes`` (run name -> the folder its
    evaluator wrote its predictions to, first the baseline) on ``split``: ``out_dir/results_page/``;
    ``options``: more arguments of :func:`hyp2former_eval.page.build_page` (``drawer``, ...)."""
    from hyp2former_eval.page import Run, build_page

    meta = MetadataCatalog.get(split)
    runs = [Run(name, str(Path(d) / split / "predictions.json"), str(Path(d) / split / "panoptic"))
            for name, d in passes.items()]
    return build_page(meta.panoptic_json, meta.panoptic_root, runs, str(out_dir / "results_page"),
                      images=meta.image_root, title=f"{' against '.join(reversed(passes))} on {split}", **options)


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
    """Prints ``[demo] i/n what (images)`` before a stage and its time after (``[demo ROLE]``
    in a worker)."""

    def __init__(self, total: int, role: str = "") -> None:
        self.total, self.done = total, 0
        self.tag = f"[demo {role}]" if role else "[demo]"

    def run(self, what: str, images: int, fn):
        self.done += 1
        print(f"{self.tag} {self.done}/{self.total} {what} ({images} images) ...", flush=True)
        start = time.perf_counter()
        out = fn()
        print(f"{self.tag} {self.done}/{self.total} done in {time.perf_counter() - start:.1f} s", flush=True)
        return out


class _Tag(logging.Filter):
    """Prefixes a logger's messages with a worker's tag."""

    def __init__(self, tag: str) -> None:
        super().__init__()
        self.tag = tag

    def filter(self, record: logging.LogRecord) -> bool:
        record.msg = f"{self.tag} {record.msg}"
        return True


# Thread-count variables of the BLAS libraries numpy may be built with.
BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def split_task(role: str, name: str, split: str, specs: list[dict], threads: int, pictures_dir: str | None = None,
               num_vis: int = 0, tagged: bool = False) -> dict:
    """The demo's passes of one model on one split, in one process (the network runs once per
    image): on ``val_closed`` closed mode and then each Table 5 row of this model (``specs``);
    on ``val_open`` each row, then the pictures when ``pictures_dir``. ``threads``: torch threads
    of this process (0: leave them as they are). Returns ``{"closed": pass or None, "passes":
    [one per spec], "pictures": dict or None}``."""
    if threads:
        torch.set_num_threads(threads)
    # Images load in this process (128 px images: about 2 ms each). A data-loader worker would be
    # a new process per pass, and in a spawned demo process it is spawned too: it imports torch,
    # detectron2 and hyp2former again, seconds per pass, most of a pass whose network outputs
    # are reused.
    workers = 0
    show_inference_progress()
    n = len(DatasetCatalog.get(split))
    short = "val_closed" if split == CLOSED else "val_open"
    if tagged:  # detectron2's progress lines say which task they come from (a worker runs several)
        log = logging.getLogger(INFERENCE_LOGGER)
        for old in [f for f in log.filters if isinstance(f, _Tag)]:
            log.removeFilter(old)
        log.addFilter(_Tag(f"[{role} {short}]"))
    stages = Stages(len(specs) + (split == CLOSED) + (1 if pictures_dir else 0),
                    f"{role} {short}" if tagged else "")
    out: dict = {"closed": None, "passes": [], "pictures": None}
    if split == CLOSED:
        closed = out["closed"] = stages.run(f"{role} ({name}), closed mode, {short}", n,
                                            lambda: owp.evaluate(name, "closed", CLOSED, loader_workers=workers))
        print(f"[demo] {name}: val_closed PQ {closed['metrics']['PQ']:.1f}, PQ_th {closed['metrics']['PQ_th']:.1f}, "
              f"PQ_st {closed['metrics']['PQ_st']:.1f}", flush=True)
    for spec in specs:
        k, scope = spec.get("top_k"), spec.get("scope")
        what = f"{role}, {spec['mining']}{'' if k is None else f' K={k}'}{'' if scope is None else f' ({scope})'}, " \
               f"{short}"
        # val_open: the dense anomaly map too, for SegmentMeIfYouCan's pixel metrics beside PQ; and
        # the predictions of the rows the results page compares
        opts = {"ANOMALY_MAP": "dense"} if split == OPEN else None
        preds = spec.get("predictions_dir") if split == OPEN else None
        out["passes"].append(stages.run(what, n, lambda m=spec["mining"], k=k, sc=scope, o=opts, pd=preds: owp.evaluate(
            name, m, split, top_k=k, scope=sc, diagnostics=split == OPEN, loader_workers=workers, mining_opts=o,
            predictions_dir=pd)))
    if pictures_dir:
        out["pictures"] = stages.run(f"pictures ({role}, hierarchy mining, val_open)", num_vis,
                                     lambda: pictures(Path(pictures_dir), name, num_vis))
    return out


def worker_plan(threads: int, tasks: int = 4) -> tuple[int, int]:
    """``(processes, threads each)`` that spend a budget of ``threads`` torch threads on
    ``tasks`` (model, split) tasks: one process per thread, at most 2 (a model this small runs
    about as fast on one thread as on two, and single-thread processes do not stall on each
    other's thread barriers when another job shares the machine), the budget split evenly."""
    processes = max(1, min(2, tasks, threads))
    return processes, max(1, threads // processes)


def pictures(out_dir: Path, model: str, num: int) -> dict:
    """Overlays of val_open with the full method (the config's settings, as in the tables), each
    beside the default anomaly map (:data:`~.defaults.ANOMALY_MAP`, chosen on val_open_tune) as a
    heat map, and one hierarchy-distance tree."""
    cfg = zoo_cfg(model, "hierarchy", OPEN)
    cfg.defrost()
    cfg.MODEL.HYP2FORMER.MINING.ANOMALY_MAP = ANOMALY_MAP
    cfg.freeze()
    predictor = Predictor(cfg)
    meta = MetadataCatalog.get(OPEN)
    paths, tree_input = [], None
    for rec in DatasetCatalog.get(OPEN)[:num]:
        image = cv2.imread(rec["file_name"])[..., ::-1].copy()  # RGB, the config's format
        out = predictor(image)
        pan, segs = out["panoptic_seg"]
        if tree_input is None and any(s["category_id"] == meta.unknown_contiguous_id for s in segs):
            tree_input = (Path(rec["file_name"]).name, image, out)
        drawn = draw_panoptic(image, pan, segs, meta, meta.unknown_contiguous_id, scale=3.0)
        raw = cv2.resize(image, (drawn.shape[1], drawn.shape[0]), interpolation=cv2.INTER_NEAREST)
        heat = draw_anomaly(image, out["anomaly_map"].float().cpu().numpy(), drawn.shape[:2])
        path = out_dir / f"{Path(rec['file_name']).stem}.png"
        cv2.imwrite(str(path), np.concatenate([raw, drawn, heat], 1)[..., ::-1])
        paths.append(path.name)
    out = {"overlays": paths, "anomaly_map": ANOMALY_MAP}
    if tree_input is not None:  # tools/plot_hierarchy_distances.py's figure, on the first image with an unknown
        tree = out_dir / "hierarchy_distances.png"
        name, image, prediction = tree_input
        out["hierarchy_distances"] = {"picture": tree.name, **draw_segment_distances(
            prediction, predictor.model.hyperbolic.hierarchy.tree, meta, image, name, tree)}
    return out


def paired_to_first(row_passes: list[tuple[dict, dict]], resamples: int = 1000, seed: int = 0) -> list[dict | None]:
    """Each Table 5 row against the first (the baseline), on the same images: the difference of
    unknown PQ (``val_open``) and of known PQ (``val_closed``, the row's mining) with its paired
    95 % bootstrap interval and the share of resamples where its sign changes. ``None`` for the
    first row, or where a pass has no per-image statistics."""
    from hyp2former_eval.bootstrap import Bootstrap, ImageStats

    out: list[dict | None] = [None]
    base_known, base_open = row_passes[0]
    for known, opened in row_passes[1:]:
        if any(p.get("per_image") is None for p in (known, opened, base_known, base_open)):
            out.append(None)
            continue
        stats = {side: (ImageStats.from_report(a["per_image"]), ImageStats.from_report(b["per_image"]))
                 for side, a, b in (("open", opened, base_open), ("known", known, base_known))}
        # each split's pair drawn from the seed itself (a bootstrap per split)
        out.append({key: Bootstrap(resamples, seed).paired(*stats[side])["percent"][key]
                    for side, key in (("open", "PQ_unk"), ("known", "PQ_known"))})
    return out


ANOMALY_KEYS = ("pixel/AUPRC", "pixel/FPR95", "pixel/AUROC", "map/mean_F1", "segments/sIoU", "segments/PPV",
                "segments/mean_F1")


def anomaly_paired_to_first(opened: list[dict], resamples: int = 1000, seed: int = 0,
                            keys: tuple[str, ...] = ANOMALY_KEYS) -> list[dict | None]:
    """The road-anomaly view of Table 5 (``val_open``): each row's metrics (``keys``,
    percent) with their 95 % interval, and each row minus the first with the paired interval
    (the same resamples of the same images for both) and the share of resamples whose sign
    changes. ``None`` where a pass has no anomaly statistics."""
    from hyp2former_eval.anomaly import AnomalyAccumulator
    from hyp2former_eval.bootstrap import Bootstrap, percentile_interval, sign_changes

    boot = Bootstrap(resamples, seed)
    accs = [None if p.get("anomaly_frames") is None else AnomalyAccumulator.from_frames(p["anomaly_frames"])
            for p in opened]
    draws = [None if a is None else (a.report(), a.totals(boot.weights(a.image_ids))) for a in accs]
    out: list[dict | None] = []
    for d in draws:
        if d is None:
            out.append(None)
            continue
        point, resampled = d
        row: dict = {}
        for k in keys:
            if k not in point:
                continue
            lo, hi = percentile_interval(resampled[k][np.isfinite(resampled[k])], 0.95)
            row[k] = {"value": point[k], "low": lo, "high": hi}
            if draws[0] is not None and d is not draws[0] and k in draws[0][0]:
                diff = resampled[k] - draws[0][1][k]
                keep = np.isfinite(diff)
                dlo, dhi = percentile_interval(diff[keep], 0.95)
                delta = point[k] - draws[0][0][k]
                row[k]["difference"] = {"difference": delta, "low": dlo, "high": dhi,
                                        "sign_changes": sign_changes(delta, diff[keep])}
        out.append(row)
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
              "row's mining, and on `val_open`; FU: false unknowns on stuff / clutter / known things. "
              "[low, high]: 95 % percentile bootstrap interval over the split's images (1,000 resamples; ΔPQ's "
              "paired).", "",
              "| hierarchy | mining | PQ_unk | within | outside | SQ_unk | RQ_unk | PQ_known | PQ_known open | "
              "ΔPQ | AUROC s | FU stuff / clutter / things |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in s["table5"]:
        k = r.get("top_k")
        mining = r["mining"] if k is None else f"{r['mining']}, K = {'ceil(Q/10)' if k == PAPER_K else k}"
        if r.get("scope"):
            mining += f" ({r['scope']})"
        iv = r.get("intervals") or {}
        cell = {k: owp.format_interval(r[k], iv.get(k), 2 if k == "delta_PQ" else 1)
                for k in ("PQ_unk", "PQ_unk_within", "PQ_unk_outside", "SQ_unk", "RQ_unk", "PQ_known",
                          "PQ_known_open", "delta_PQ")}
        lines.append(
            f"| {'yes' if r['hierarchy'] else 'no'} | {mining} | {cell['PQ_unk']} | {cell['PQ_unk_within']} | "
            f"{cell['PQ_unk_outside']} | {cell['SQ_unk']} | {cell['RQ_unk']} | {cell['PQ_known']} | "
            f"{cell['PQ_known_open']} | {cell['delta_PQ']} | {fmt(r['AUROC_s'])} | "
            + " / ".join(f"{r[k]:.0f}" for k in ("false_unknown_stuff", "false_unknown_clutter",
                                                 "false_unknown_known_thing")) + " |")
    pairs = s.get("table5_paired") or []
    if any(pairs):
        lines += ["", "Each row minus the first, on the same images (paired 95 % bootstrap interval; share of "
                  "resamples where the sign changes); **bold**: the interval excludes 0.", "",
                  "| row | unknown PQ difference | sign changes | known PQ difference | sign changes |",
                  "|---|---|---|---|---|"]
        for r, p in zip(s["table5"], pairs):
            if p is None:
                continue
            cells = []
            for k in ("PQ_unk", "PQ_known"):
                d = p[k]
                cells += [owp.format_difference(d["difference"], d["low"], d["high"]), f"{d['sign_changes']:.3f}"]
            lines.append(f"| {r['row']} | " + " | ".join(cells) + " |")
    views = s.get("table5_anomaly") or []
    if any(views):
        lines += ["", "## Table 5, the road-anomaly view (`val_open`)", "",
                  "SegmentMeIfYouCan's metrics (`hyp2former_eval/anomaly.py`; obstacle-track size filters): "
                  "pixel AUPRC / FPR at 95 % TPR / AUROC of the dense anomaly map (`MINING.ANOMALY_MAP dense`, "
                  "defined for every row's mining; every map on one network, the default `hierarchy` and RbA's "
                  "among them: `python tools/compare_anomaly_maps.py`), "
                  "mean F1 of its components at the best pixel-F1 threshold, and sIoU / PPV / mean F1 of the "
                  "predicted unknown segments as components. [low, high]: 95 % bootstrap interval; Δ: the row "
                  "minus the first, paired interval, **bold** when it excludes 0.", "",
                  "| row | " + " | ".join(k.replace("segments/", "segments ").replace("pixel/", "").replace(
                      "map/", "map ").replace("_", " ") for k in ANOMALY_KEYS) + " |",
                  "|---" * (len(ANOMALY_KEYS) + 1) + "|"]
        for r, v in zip(s["table5"], views):
            if v is None:
                continue
            cells = []
            for k in ANOMALY_KEYS:
                c = v.get(k)
                if c is None:
                    cells.append("—")
                    continue
                text = owp.format_interval(c["value"], [c["low"], c["high"]])
                d = c.get("difference")
                if d is not None:
                    text += " Δ " + owp.format_difference(d["difference"], d["low"], d["high"])
                cells.append(text)
            lines.append(f"| {r['row']} | " + " | ".join(cells) + " |")
    classes = sorted({c for r in s["table5"] for c in r["unknown_recall"]})
    if classes:
        lines += ["", "Unknown recall per held-out class (%):", "", "| row | " + " | ".join(classes) + " |",
                  "|---" * (len(classes) + 1) + "|"]
        for r in s["table5"]:
            rec = r["unknown_recall"]
            lines.append(f"| {r['row']} | " + " | ".join(fmt(rec.get(c, float("nan"))) for c in classes) + " |")
    seeds = s.get("seeds_table5", {})
    if seeds:
        lines += ["", "## Table 5 over seeds, 5,000-iteration schedule "
                  "(stored metrics, `docs/paper_tables/tables.json`)", "",
                  "| row | seeds | PQ_unk | PQ_known | ΔPQ | AUROC s |", "|---|---|---|---|---|---|"]
        for label, sm in seeds.items():
            if not sm["seeds"]:
                lines.append(f"| {label} | none yet | — | — | — | — |")
                continue
            cells = [owp.format_mean_sd(sm[k], d)
                     for k, d in (("PQ_unk", 1), ("PQ_known", 1), ("delta_PQ", 2), ("AUROC_s", 1))]
            lines.append(f"| {label} | {', '.join(map(str, sm['seeds']))} | " + " | ".join(cells) + " |")
    page = s.get("results_page")
    if page:
        lines += ["", "## Results page", "",
                  f"[{page['title']}]({page['href']}): every `val_open` image's ground truth and both runs' overlays "
                  f"side by side, sorted by the paired ΔPQ_unk ({page['images']} images; `tools/results_page.py`)."]
    pics = s.get("pictures", {})
    if pics:
        lines += ["", f"## Pictures (input | prediction, unknown in red | the `{pics.get('anomaly_map', 'dense')}` "
                      "anomaly map)", ""]
        lines += [f"![{p}]({p})" for p in pics.get("overlays", [])]
        if "hierarchy_distances" in pics:
            lines += ["", f"![hierarchy distances]({pics['hierarchy_distances']['picture']})"]
    return "\n".join(lines) + "\n"
