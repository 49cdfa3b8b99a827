"""The one tuning sweep: settings chosen on the tuning split, every trial recorded.

Both ``tools/tune_mining.py`` and ``tools/paper_tables.py`` call these. Each trial is one
:func:`~.protocol.evaluate` pass with the setting in the model's config (so it passes the
config checks like any other run); the network runs once per image for the whole sweep
(``reuse_forward``). A report split is refused: nothing is ever chosen on it.
"""

from __future__ import annotations

import time
from pathlib import Path

from . import protocol
from .defaults import EXTENSIONS, REPORT_SPLITS, THRESHOLD_GRID, TOP_K_GRID, TUNING_SPLIT

__all__ = ["EXTENSIONS", "PROTOCOLS", "REPORT_SPLITS", "check_split", "extension_grid", "leaf_distance_quantiles",
           "THRESHOLD_GRID", "TOP_K_GRID", "tune_extension", "tune_object_threshold",
           "tune_top_k"]


def check_split(dataset: str) -> None:
    """Refuse a report split (``ValueError``): settings are chosen on a tuning split only. A
    registered dataset's ``split_role`` metadata (``report``) refuses it too."""
    from detectron2.data import DatasetCatalog, MetadataCatalog

    role = MetadataCatalog.get(dataset).get("split_role", "") if dataset in DatasetCatalog.list() else ""
    if dataset in REPORT_SPLITS or role == "report":
        raise ValueError(f"{dataset} is a report split: settings are chosen on a tuning split only "
                         f"({TUNING_SPLIT} on shapes_ow; a dataset registered with split_role 'tune' elsewhere)")


PROTOCOLS = {  # protocol -> its rule, in words
    "closed_known": "highest known PQ on the tuning split in closed mode; ties: the higher threshold",
    "open_world": "highest mean of known PQ and unknown PQ of the mining mode on the tuning split; ties: the "
                  "higher threshold",
}


def tune_object_threshold(model: str, dataset: str = TUNING_SPLIT, grid=THRESHOLD_GRID,
                          cache: Path | None = None, log=print, open_world_mode: str | None = None,
                          top_k: int | None = None) -> dict:
    """The object-mask threshold chosen on the tuning split, by one of two protocols:

    * ``closed_known`` (default): the highest known PQ in closed mode (ties: the higher);
    * ``open_world`` (``open_world_mode``: a mining mode that finds unknowns, e.g. ``hierarchy``):
      the highest mean of known PQ and unknown PQ of that mode itself (ties: the higher), at the
      config's K unless ``top_k``.

    Returns the record: model, dataset, images, mode, grid, protocol, rule, trials and ``chosen``
    (``{"object_mask_threshold": t}``); an open-world record also has ``top_k``."""
    check_split(dataset)
    if open_world_mode == "closed":
        raise ValueError("the open-world protocol scores a mining mode that finds unknowns, not 'closed'")
    mode = open_world_mode or "closed"
    trials, images = [], None
    for t in grid:
        start = time.perf_counter()
        r = protocol.evaluate(model, mode, dataset, cache, top_k=top_k, object_threshold=t)
        m, images = r["metrics"], r.get("images", images)
        trial = {"object_mask_threshold": t, "PQ_known": m["PQ"], "PQ_known_th": m["PQ_th"], "PQ_known_st": m["PQ_st"]}
        if open_world_mode:
            unk = m.get("PQ_unk", 0.0)
            trial.update(PQ_unk=unk, mean_PQ=(m["PQ"] + unk) / 2)
            log(f"[tune] object threshold {t:g} ({mode}): known PQ {m['PQ']:.2f}, unknown PQ {unk:.2f} on {dataset}")
        else:
            log(f"[tune] object threshold {t:g}: known PQ {m['PQ']:.2f} (things {m['PQ_th']:.2f}) on {dataset}")
        trials.append({**trial, "seconds": round(time.perf_counter() - start, 1)})
    name = "open_world" if open_world_mode else "closed_known"
    choose = protocol.choose_open_world_threshold if open_world_mode else protocol.choose_object_threshold
    record = {"model": model, "dataset": dataset, "images": images, "mode": mode, "grid": list(grid),
              "protocol": name, "rule": PROTOCOLS[name], "trials": trials,
              "chosen": {"object_mask_threshold": choose(trials)}}
    if open_world_mode:
        record["top_k"] = top_k
    return record


def tune_top_k(model: str, dataset: str = TUNING_SPLIT, grid=TOP_K_GRID, betas=(None,),
               object_threshold: float | None = None, cache: Path | None = None, log=print) -> dict:
    """K (and β) of hierarchy mining with the highest unknown PQ (ties: the smaller K, then the
    β nearest the paper's small-class-set rule, 1), at ``object_threshold`` (the config's if
    ``None``); ``betas``: β values to try (``None``: the config's, left out of the trials).
    Returns the record, ``chosen`` = ``{"top_k", "beta"}`` (``beta`` ``None``: the config's)."""
    check_split(dataset)
    trials, images = [], None
    for beta in betas:
        for k in grid:
            start = time.perf_counter()
            r = protocol.evaluate(model, "hierarchy", dataset, cache, top_k=k, beta=beta,
                                  object_threshold=object_threshold)
            m, images = r["metrics"], r.get("images", images)
            trial = {"top_k": k, "PQ_unk": m.get("PQ_unk", 0.0), "PQ_known_open": m["PQ"],
                     "PQ_unk_within": m.get("PQ_unk_within"), "PQ_unk_outside": m.get("PQ_unk_outside"),
                     "seconds": round(time.perf_counter() - start, 1)}
            if beta is not None:
                trial["beta"] = float(beta)
            trials.append(trial)
            log(f"[tune] K = {k}{'' if beta is None else f', β = {beta:g}'}: PQ_unk {trial['PQ_unk']:.2f} "
                f"on {dataset}")
    best = protocol.choose_mining(trials)
    return {"model": model, "dataset": dataset, "images": images, "mode": "hierarchy",
            "grid": list(grid), "betas": list(betas), "object_mask_threshold": object_threshold,
            "rule": "highest PQ_unk on the tuning split; ties: smaller K, then β closest to 1",
            "trials": trials, "chosen": {"top_k": best["top_k"], "beta": best.get("beta")}}


# The opt-in mining extensions (not the paper's; hyp2former.modeling.postprocess.extensions). Each
# sweep starts with the extension off, so that its record shows what the extension adds.
MASK_QUALITY_GRID = tuple({"MASK_QUALITY.POWER": p, "MASK_QUALITY.MIN_SCORE": t}
                          for p in (1.0, 2.0) for t in (0.0, 0.1, 0.2, 0.3, 0.4, 0.5))
ENTROPY_GRID = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8)  # normalised entropy, in [0, 1]
LEAF_QUANTILES = (0.5, 0.75, 0.9, 0.95)  # of the kept known things' leaf distances on the tuning split


def leaf_distance_quantiles(model: str, dataset: str = TUNING_SPLIT, quantiles=LEAF_QUANTILES,
                            object_threshold: float | None = None) -> list[float]:
    """Quantiles of the distance of each kept known *thing* query to its class's leaf proxy on
    the tuning split: the grid of ``KNOWN_REJECTION.THRESHOLD`` for ``leaf_distance`` (distances
    have no fixed scale). Empty for a model without the hyperbolic branch."""
    import torch
    from detectron2.data import build_detection_test_loader
    from detectron2.modeling import build_model

    from .. import model_zoo
    from ..data import build_mapper
    from ..modeling import KnownRejection
    from .forward_memo import MemoizedModel

    check_split(dataset)
    cfg = protocol._configure(protocol.model_config(model), "closed", dataset, None, None, None, False,
                              object_threshold)
    net = build_model(cfg)
    if net.hyperbolic is None:
        return []
    model_zoo.load_checkpoint(net, cfg.MODEL.WEIGHTS)
    net.eval()
    # the measure of known-side rejection by leaf distance, on the kept known things
    pp = net.postprocess
    leaf = KnownRejection("leaf_distance", 0.0, pp.is_thing[: pp.num_classes])
    values = []
    # the sweep's passes reuse the network's outputs
    runner = MemoizedModel(net, protocol.memo_for(model, cfg.MODEL.WEIGHTS, dataset, cfg.MODEL.PRECISION))
    with torch.inference_mode():
        for batch in build_detection_test_loader(cfg, dataset, mapper=build_mapper(cfg, False)):
            _, out = runner.network_outputs(batch)
            distances = net.query_distances(out)
            known = pp.select_known(out["pred_logits"])
            labels = known.labels.clamp_max(leaf.is_thing.numel() - 1)
            values.append(leaf.uncertainty(out["pred_logits"], labels, distances)[known.keep & leaf.is_thing[labels]])
    flat = torch.cat(values).double()
    return [round(float(flat.quantile(q)), 4) for q in quantiles] if flat.numel() else []


def extension_grid(model: str, extension: str, dataset: str = TUNING_SPLIT,
                   object_threshold: float | None = None) -> list[dict]:
    """The settings a sweep of ``extension`` tries after ``{}`` (off)."""
    if extension == "mask_quality":
        return [dict(g) for g in MASK_QUALITY_GRID]
    if extension == "known_rejection":
        grid = [{"KNOWN_REJECTION.MEASURE": "entropy", "KNOWN_REJECTION.THRESHOLD": t} for t in ENTROPY_GRID]
        return grid + [{"KNOWN_REJECTION.MEASURE": "leaf_distance", "KNOWN_REJECTION.THRESHOLD": t}
                       for t in leaf_distance_quantiles(model, dataset, object_threshold=object_threshold)]
    raise ValueError(f"extension must be one of {EXTENSIONS}, got {extension!r}")


def tune_extension(model: str, extension: str, mode: str, dataset: str = TUNING_SPLIT,
                   object_threshold: float | None = None, top_k: int | None = None,
                   cache: Path | None = None, log=print) -> dict:
    """The setting of one opt-in extension chosen on the tuning split for mining ``mode``: the
    highest mean of known PQ and unknown PQ of that mode (ties: the earlier trial, the first
    being the extension off). Returns the record; ``chosen`` holds the MINING keys (``{}``: off
    was best)."""
    check_split(dataset)
    if mode == "closed":
        raise ValueError("the extensions act on unknown candidates: tune them with a mining mode, not 'closed'")
    trials, images = [], None
    for opts in [{}] + extension_grid(model, extension, dataset, object_threshold):
        start = time.perf_counter()
        r = protocol.evaluate(model, mode, dataset, cache, top_k=top_k, object_threshold=object_threshold,
                              mining_opts=opts or None)
        m, images = r["metrics"], r.get("images", images)
        unk = m.get("PQ_unk", 0.0)
        trials.append({"setting": opts, "PQ_known": m["PQ"], "PQ_unk": unk, "mean_PQ": (m["PQ"] + unk) / 2,
                       "claimed_unknowns": m.get("claimed_unknowns"),
                       "seconds": round(time.perf_counter() - start, 1)})
        log(f"[tune] {extension} {opts or 'off'}: known PQ {m['PQ']:.2f}, unknown PQ {unk:.2f} on {dataset}")
    best = max(enumerate(trials), key=lambda it: (round(it[1]["mean_PQ"], 6), -it[0]))[1]
    return {"model": model, "dataset": dataset, "images": images, "mode": mode, "extension": extension,
            "object_mask_threshold": object_threshold, "top_k": top_k,
            "rule": "highest mean of known PQ and unknown PQ of the mode on the tuning split; ties: the earlier "
                    "trial (the first is the extension off)", "trials": trials, "chosen": best["setting"]}
