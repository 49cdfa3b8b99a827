"""The open-world protocol of the paper's tables, for any trained model (zoo name or run folder).

One *row* of a table = a model evaluated with one mining mode:

* unknown PQ/SQ/RQ (all, within-taxonomy, out-of-taxonomy), unknown recall per held-out class,
  false unknowns by place, GT unknowns claimed by known segments, the known PQ on the open split
  and AUROC of ``s`` (mining diagnostics), all from one pass over the open split (``val_open``);
* known PQ/SQ/RQ on ``val_closed`` with the same mode (the open-world setting) and
  ``ΔPQ = PQ(val_closed, closed) − PQ(val_closed, mode)``.

:func:`evaluate` runs one pass and caches its result as JSON; :func:`row` assembles a row;
:func:`mean_sd` and :func:`seed_summary` aggregate rows over seeds; :func:`format_mean_sd`
writes one summary cell for the tables.
"""

from __future__ import annotations

import json
import math
import statistics
import time
from pathlib import Path

from .. import jsonio, model_zoo
from ..data import build_mapper
from ..evaluation import build_evaluator

__all__ = ["INTERVAL_KEYS", "ROW_KEYS", "choose_mining", "choose_object_threshold", "clear_memo", "evaluate",
           "format_difference", "format_interval", "format_mean_sd", "mean_sd", "memo_for", "model_config", "row",
           "row_intervals", "run_weights", "seed_summary"]

# Row fields that are averaged over seeds (percent, or counts for false unknowns).
ROW_KEYS = (
    "PQ_unk", "SQ_unk", "RQ_unk", "PQ_unk_within", "PQ_unk_outside", "PQ_known", "SQ_known", "RQ_known",
    "PQ_known_th", "PQ_known_st", "PQ_known_open", "delta_PQ", "AUROC_s", "AUROC_s_within", "AUROC_s_outside",
    "false_unknown_stuff", "false_unknown_clutter", "false_unknown_known_thing", "false_unknown_total",
    "claimed_unknowns",
)


# The network's outputs per image, memoised in this process for the last MEMO_MODELS models
# (key: model, weights file state, split): the passes of a table row or a tuning sweep differ
# only after the network, so each split runs the network once per image.
MEMO_MODELS = 2
_MEMO: dict[tuple, dict] = {}


def memo_for(model: str, weights: str, dataset: str, precision: str = "float32") -> dict:
    """The memo of network outputs of ``model`` (its weights file as it is now) on ``dataset``
    in ``precision`` (``MODEL.PRECISION``)."""
    w = Path(weights)
    state = (w.stat().st_mtime_ns, w.stat().st_size, precision) if w.is_file() else (None, precision)
    key = (model, weights, state, dataset)
    if key not in _MEMO:
        models = list(dict.fromkeys(k[:3] for k in _MEMO))
        if key[:3] not in models and len(models) >= MEMO_MODELS:
            for k in [k for k in _MEMO if k[:3] == models[0]]:
                del _MEMO[k]
        _MEMO[key] = {}
    return _MEMO[key]


def clear_memo() -> None:
    """Forget every memoised network output (:func:`evaluate`'s ``reuse_forward``)."""
    _MEMO.clear()


def run_weights(run: str | Path) -> Path:
    """The final weights of a training output folder (``model_final.pth``) or of a published
    run record, which keeps them as fp16 (``model_final_fp16.pth``)."""
    run = Path(run)
    full, fp16 = run / "model_final.pth", run / "model_final_fp16.pth"
    return fp16 if fp16.is_file() and not full.is_file() else full


def model_config(name: str):
    """Config of a zoo model or of a training output folder or run record (its ``config.yaml``
    and :func:`run_weights`), weights set."""
    run = Path(name)
    if run.is_dir():
        cfg = model_zoo.load_config(str(run / "config.yaml"))
        cfg.defrost()
        cfg.MODEL.WEIGHTS = str(run_weights(run))
        return cfg
    return model_zoo.get_config(name)


def _configure(cfg, mode: str, dataset: str, top_k: int | None, scope: str | None, beta: float | None,
               diagnostics: bool, object_threshold: float | None = None, mining_opts: dict | None = None):
    cfg = cfg.clone()
    cfg.defrost()
    cfg.MODEL.DEVICE = "cpu"
    mi = cfg.MODEL.HYP2FORMER.MINING
    mi.MODE = mode
    mi.DIAGNOSTICS = diagnostics and mode != "closed"
    if top_k is not None:
        mi.TOP_K = top_k
    if scope is not None:
        mi.TOP_K_SCOPE = scope
    if beta is not None:
        mi.BETA = beta
    if object_threshold is not None:
        cfg.MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD = object_threshold
    for key, value in (mining_opts or {}).items():  # e.g. {"MASK_QUALITY.POWER": 1.0}
        node = mi
        *parents, leaf = key.split(".")
        for part in parents:
            node = node[part]
        if leaf not in node:
            raise KeyError(f"MODEL.HYP2FORMER.MINING.{key} is not a config key")
        node[leaf] = value
    cfg.DATASETS.TEST = (dataset,)
    cfg.freeze()
    return cfg


def evaluate(model: str, mode: str, dataset: str, cache_dir: Path | None = None, top_k: int | None = None,
             scope: str | None = None, beta: float | None = None, diagnostics: bool = False,
             object_threshold: float | None = None, reuse_forward: bool = True,
             mining_opts: dict | None = None, loader_workers: int | None = None,
             predictions_dir: str | Path | None = None, precision: str | None = None) -> dict:
    """Metrics (percent; counts for ``false_unknown/*`` and ``candidates/*``) of ``model``
    with mining ``mode`` on ``dataset``, seconds per image, and ``per_image``: the report's
    per-image PQ sums (:mod:`hyp2former_eval.bootstrap` resamples them).

    ``reuse_forward``: the network's outputs of an earlier pass in this process over the same
    model and split are reused (only what follows the network runs again; the metrics are the
    same); ``forward_reused`` in the result says whether every image's were, and then
    ``s_per_image`` is the post-processing time alone.

    ``cache_dir``: a JSON per (mode, settings, dataset) there is reused when present;
    ``top_k`` / ``scope`` / ``beta``: override the config's mining settings;
    ``object_threshold``: overrides ``MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD``; ``mining_opts``:
    more ``MODEL.HYP2FORMER.MINING`` keys (``{"KNOWN_REJECTION.MEASURE": "entropy", ...}``); ``diagnostics``:
    also the AUROC of ``s`` and the candidate counts (for a split with unknowns);
    ``loader_workers``: data-loader worker processes (default: the config's
    ``DATALOADER.NUM_WORKERS``; 0 loads in this process, which the metrics do not depend on);
    ``predictions_dir``: also write the predictions there (COCO panoptic PNGs + ``predictions.json``,
    the input of ``tools/results_page.py``; a cached result is not reused then); ``precision``:
    overrides ``MODEL.PRECISION`` (``bfloat16``: the network under autocast; its outputs are
    memoised apart from float32's).
    """
    tag = f"{mode}{'' if top_k is None else f'_k{top_k}'}{'' if scope is None else '_' + scope}" \
          f"{'' if beta is None else f'_b{beta:g}'}{'' if object_threshold is None else f'_t{object_threshold:g}'}" \
          f"{''.join(f'_{k.lower()}-{v}' for k, v in sorted((mining_opts or {}).items()))}" \
          f"{'' if precision is None else '_' + precision}" \
          f"{'_diag' if diagnostics else ''}__{dataset}"
    cache = cache_dir / f"{tag}.json" if cache_dir is not None else None
    if cache is not None and cache.is_file() and predictions_dir is None:
        out = json.loads(cache.read_text())
        out["metrics"] = jsonio.nan_for_null(out["metrics"])
        return out
    import torch
    from detectron2.data import DatasetCatalog, build_detection_test_loader
    from detectron2.evaluation import inference_on_dataset
    from detectron2.modeling import build_model

    from .forward_memo import MemoizedModel

    cfg = _configure(model_config(model), mode, dataset, top_k, scope, beta, diagnostics, object_threshold,
                     mining_opts)
    if predictions_dir is not None or precision is not None:
        cfg.defrost()
        if predictions_dir is not None:
            cfg.TEST.PREDICTIONS_DIR = str(predictions_dir)
        if precision is not None:
            cfg.MODEL.PRECISION = precision
        cfg.freeze()
    net = build_model(cfg)
    model_zoo.load_checkpoint(net, cfg.MODEL.WEIGHTS)
    net.eval()
    memo = memo_for(model, cfg.MODEL.WEIGHTS, dataset, cfg.MODEL.PRECISION) if reuse_forward else None
    before = 0 if memo is None else len(memo)
    runner = MemoizedModel(net, memo)
    loader = build_detection_test_loader(cfg, dataset, mapper=build_mapper(cfg, False),
                                         **({} if loader_workers is None else {"num_workers": loader_workers}))
    evaluator = build_evaluator(cfg, dataset, None if cache_dir is None else str(cache_dir / tag))
    start = time.perf_counter()
    with torch.inference_mode():
        res = dict(inference_on_dataset(runner, loader, evaluator)["panoptic_seg"])
    seconds = (time.perf_counter() - start) / len(DatasetCatalog.get(dataset))
    reused = memo is not None and before > 0 and len(memo) == before  # no image needed the network
    out = {"model": model, "mode": mode, "dataset": dataset, "images": len(DatasetCatalog.get(dataset)),
           "top_k": top_k, "scope": scope, "beta": beta, "mining_opts": dict(mining_opts or {}),
           "metrics": {k: round(float(v), 4) for k, v in res.items()}, "s_per_image": round(seconds, 4),
           "forward_reused": reused,
           # every image's PQ sums, from which hyp2former_eval.bootstrap resamples intervals
           "per_image": (evaluator.last_report or {}).get("per_image")}
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        cache.write_text(jsonio.dumps(out, indent=2))
    anomaly = getattr(evaluator, "last_anomaly", None)
    if anomaly is not None:  # SegmentMeIfYouCan's per-frame statistics (NumPy; not cached), for paired intervals
        out["anomaly_frames"] = anomaly.frames()
        out["anomaly"] = (evaluator.last_report or {}).get("anomaly")
    return out


def choose_object_threshold(trials: list[dict]) -> float:
    """The object-mask threshold of a tuning sweep: the trial (``object_mask_threshold``,
    ``PQ_known``) with the highest known PQ; ties (to 1e-6): the higher threshold."""
    best = max(trials, key=lambda t: (round(t["PQ_known"], 6), t["object_mask_threshold"]))
    return best["object_mask_threshold"]


def choose_open_world_threshold(trials: list[dict]) -> float:
    """The object-mask threshold of the open-world protocol: the trial (``object_mask_threshold``,
    ``PQ_known``, ``PQ_unk``, of the row's own mining mode) with the highest mean of known and
    unknown PQ; ties (to 1e-6): the higher threshold."""
    best = max(trials, key=lambda t: (round((t["PQ_known"] + t["PQ_unk"]) / 2, 6), t["object_mask_threshold"]))
    return best["object_mask_threshold"]


def choose_mining(trials: list[dict]) -> dict:
    """The mining setting of a tuning sweep: the trial (``top_k``, optional ``beta``, ``PQ_unk``)
    with the highest unknown PQ; ties (to 1e-6): the smaller K, then the β nearest the paper's
    small-class-set rule β = 1. Returns that trial."""
    return max(trials, key=lambda t: (round(t["PQ_unk"], 6), -t["top_k"], -abs(t.get("beta", 1.0) - 1.0)))


def row(closed_known: dict, mode_known: dict, mode_open: dict) -> dict:
    """A table row from three :func:`evaluate` results: closed mode on the closed split, the
    row's mode on the closed split and on the open split."""
    o, k = mode_open["metrics"], mode_known["metrics"]
    fu = {p.split("/", 1)[1]: v for p, v in o.items() if p.startswith("false_unknown/")}
    r = {
        "PQ_unk": o.get("PQ_unk", 0.0), "SQ_unk": o.get("SQ_unk", 0.0), "RQ_unk": o.get("RQ_unk", 0.0),
        "PQ_unk_within": o.get("PQ_unk_within", 0.0), "PQ_unk_outside": o.get("PQ_unk_outside", 0.0),
        "PQ_known": k["PQ"], "SQ_known": k["SQ"], "RQ_known": k["RQ"], "PQ_known_th": k["PQ_th"],
        "PQ_known_st": k["PQ_st"], "PQ_known_open": o["PQ"],
        "delta_PQ": closed_known["metrics"]["PQ"] - k["PQ"],
        "AUROC_s": o.get("AUROC_s", math.nan), "AUROC_s_within": o.get("AUROC_s_within", math.nan),
        "AUROC_s_outside": o.get("AUROC_s_outside", math.nan),
        "false_unknown_stuff": fu.get("stuff", 0), "false_unknown_clutter": fu.get("clutter", 0),
        "false_unknown_known_thing": fu.get("known_thing", 0), "false_unknown_total": sum(fu.values()),
        # GT unknowns of the open split matched by a predicted known segment (NaN: not measured).
        "claimed_unknowns": o.get("claimed_unknowns", math.nan),
        "unknowns_total": o.get("claimed_unknowns/total", math.nan),
        "unknown_recall": {p.split("/", 1)[1]: v for p, v in o.items() if p.startswith("unknown_recall/")},
        "candidates": {p.split("/", 1)[1]: v for p, v in o.items() if p.startswith("candidates/")},
    }
    return {key: (round(v, 4) if isinstance(v, float) else v) for key, v in r.items()}


# Row fields with a bootstrap interval: (field, pass, report key); pass "open" / "known" is the
# row's mode on val_open / val_closed, "delta" the closed-mode pass minus the "known" one.
INTERVAL_KEYS = (("PQ_unk", "open", "PQ_unk"), ("PQ_unk_within", "open", "PQ_unk_within"),
                 ("PQ_unk_outside", "open", "PQ_unk_outside"), ("SQ_unk", "open", "SQ_unk"),
                 ("RQ_unk", "open", "RQ_unk"), ("PQ_known", "known", "PQ_known"),
                 ("PQ_known_open", "open", "PQ_known"), ("delta_PQ", "delta", "PQ_known"))


def row_intervals(closed_known: dict, mode_known: dict, mode_open: dict, resamples: int = 1000, seed: int = 0,
                  ci: float = 0.95) -> dict | None:
    """Percentile bootstrap intervals (images resampled) of a :func:`row`'s fields, from the
    three passes' per-image sums: ``{"resamples", "seed", "ci", field: [low, high], ...}``;
    ΔPQ's is paired (the same images drawn for the closed-mode and the row's pass). ``None``
    when a pass has no per-image statistics (a result cached by an older version)."""
    from hyp2former_eval.bootstrap import Bootstrap, ImageStats

    blocks = [p.get("per_image") for p in (closed_known, mode_known, mode_open)]
    if any(b is None for b in blocks):
        return None
    closed, known, opened = (ImageStats.from_report(b) for b in blocks)
    boot = Bootstrap(resamples, seed, ci)  # split 0: val_closed (both known passes), 1: val_open
    draws = {"known": boot.draw(known, 0), "open": boot.draw(opened, 1)}
    # ΔPQ = closed − the row's known PQ, both on the same resamples of val_closed
    draws["delta"] = {"PQ_known": boot.draw(closed, 0, ("the row's val_closed pass", "the closed-mode pass"))[
        "PQ_known"] - draws["known"]["PQ_known"]}
    out: dict = {"resamples": resamples, "seed": seed, "ci": ci}
    for field, side, key in INTERVAL_KEYS:
        if key in draws[side]:
            out[field] = list(boot.interval(draws[side][key]))
    return out


def format_interval(value: float, interval: list[float] | None, digits: int = 1) -> str:
    """``"34.4 [30.1, 38.6]"`` (the value alone without an interval; ``"—"`` for NaN)."""
    if value is None or value != value:
        return "—"
    if not interval:
        return f"{value:.{digits}f}"
    return f"{value:.{digits}f} [{interval[0]:.{digits}f}, {interval[1]:.{digits}f}]"


def format_difference(difference: float, low: float, high: float) -> str:
    """``"+1.9 [+0.9, +2.7]"``, in bold where the interval excludes 0."""
    text = f"{difference:+.1f} [{low:+.1f}, {high:+.1f}]"
    return f"**{text}**" if low > 0 or high < 0 else text


def mean_sd(values: list[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (0 for one value); NaNs are skipped (NaN if all are)."""
    vals = [v for v in values if not (isinstance(v, float) and math.isnan(v))]
    if not vals:
        return math.nan, math.nan
    return statistics.fmean(vals), statistics.stdev(vals) if len(vals) > 1 else 0.0


def format_mean_sd(stat: dict, digits: int = 1) -> str:
    """One table cell from a :func:`seed_summary` entry ``{"mean", "sd", "per_seed"}``:
    ``"m ± sd"``; a value from one seed alone has no spread to show, so it has no ``±``;
    ``"—"`` where no seed has a value."""
    m, sd = stat["mean"], stat["sd"]
    if m is None or m != m:  # NaN (null in strict JSON)
        return "—"
    if sum(v is not None and v == v for v in stat["per_seed"].values()) < 2:
        return f"{m:.{digits}f}"
    return f"{m:.{digits}f} ± {sd:.{digits}f}"


def seed_summary(rows: dict[int, dict]) -> dict:
    """``{seed: row}`` -> per key ``{"mean", "sd", "per_seed": {seed: value}}``, plus the
    per-held-out-class recall the same way."""
    out: dict = {"seeds": sorted(rows)}
    for key in ROW_KEYS:
        per = {s: rows[s][key] for s in sorted(rows) if key in rows[s]}
        m, sd = mean_sd(list(per.values()))
        out[key] = {"mean": m, "sd": sd, "per_seed": per}
    classes = sorted({c for r in rows.values() for c in r.get("unknown_recall", {})})
    out["unknown_recall"] = {}
    for c in classes:
        per = {s: rows[s]["unknown_recall"].get(c, math.nan) for s in sorted(rows)}
        m, sd = mean_sd(list(per.values()))
        out["unknown_recall"][c] = {"mean": m, "sd": sd, "per_seed": per}
    return out
