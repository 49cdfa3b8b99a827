"""Known / unknown trade-off frontiers of Table 5's rows, chosen on the tuning split and reported
with paired bootstrap intervals (``tools/tradeoff.py``).

For each row (a model, a mining mode and, for an extension, its knob):

1. **Sweep** the row's operating knobs on ``val_open_tune``: the object-mask threshold; K for
   hierarchy mining; the rejection threshold of the opt-in known-side rejection, or the minimum
   score of the mask-quality term. Each trial is one :func:`~.protocol.evaluate` pass (the
   network runs once per image for the whole sweep) giving known PQ and unknown PQ on the tuning
   split.
2. **Keep the Pareto points** of (known PQ, unknown PQ) on the tuning split, and the row's
   *shipped* setting (the config's; for an extension row, the extension off).
3. **Evaluate exactly those settings** on the report splits: known PQ on ``val_closed`` with
   the row's mining, unknown PQ on ``val_open``. Nothing is chosen there.
4. **Intervals**: every report point gets percentile bootstrap intervals (images resampled,
   :mod:`hyp2former_eval.bootstrap`); the same resamples of ``val_closed`` and ``val_open``
   serve every row, so the difference of two rows' unknown PQ *at matched known PQ* (each
   row's report points interpolated linearly, in every resample) has a paired interval.
"""

from __future__ import annotations

import gzip
import itertools
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hyp2former_eval.bootstrap import Bootstrap, ImageStats, percentile_interval, sign_changes

from .. import jsonio
from . import protocol, tuning
from .defaults import BASELINE, HYP2FORMER

__all__ = ["ROWS", "THRESHOLDS", "frontier_pairs", "interpolate", "markdown", "pareto", "plot", "rerender", "run",
           "sweep_grid"]

TUNE, CLOSED, OPEN = "shapes_ow_val_open_tune", "shapes_ow_val_closed", "shapes_ow_val_open"
THRESHOLDS = (0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3)  # object-mask threshold: every row's first knob
MIN_SCORES = (0.1, 0.2, 0.3, 0.4, 0.5)  # the mask-quality term's minimum score (power 1)
LEVELS = (0.25, 0.5, 0.75)  # where in the overlap of two frontiers' known PQ they are compared
# K of the paper's rule (TOP_K_SCOPE queries): the top K candidates enter the competition whatever
# it then keeps, so it needs a larger K than the segments rule for the same number of segments.
QUERY_K_GRID = (1, 2, 3, 4, 6, 8, 10, 14, 20)
SCOPES = ("segments", "queries")

# Table 5's rows and the opt-in extensions. ``knob``: the row's second knob besides the threshold;
# ``scope``: MINING.TOP_K_SCOPE of a hierarchy-mining row (the extensions run with K counting segments).
ROWS = (
    {"row": "no hierarchy, all remaining", "model": "baseline", "mode": "all_remaining", "knob": None},
    {"row": "hierarchy, all remaining", "model": "hyp2former", "mode": "all_remaining", "knob": None},
    {"row": "hierarchy, hierarchy mining", "model": "hyp2former", "mode": "hierarchy", "knob": "top_k",
     "scope": "segments"},
    {"row": "extension: no hierarchy, all remaining + known-side rejection (entropy)", "model": "baseline",
     "mode": "all_remaining", "knob": "entropy"},
    {"row": "extension: hierarchy mining + known-side rejection (leaf distance)", "model": "hyp2former",
     "mode": "hierarchy", "knob": "leaf_distance", "scope": "segments"},
    {"row": "extension: hierarchy mining + mask-quality term", "model": "hyp2former", "mode": "hierarchy",
     "knob": "mask_quality", "scope": "segments"},
    {"row": "hierarchy, hierarchy mining, K counts queries (the paper's rule)", "model": "hyp2former",
     "mode": "hierarchy", "knob": "top_k", "scope": "queries", "k_grid": QUERY_K_GRID},
)


def sweep_grid(row: dict, model: str, log: Callable = print) -> list[dict]:
    """The settings a row's sweep tries: ``{"object_threshold", "top_k", "mining_opts"}`` each
    (``top_k`` ``None``: the config's)."""
    knob = row["knob"]
    if knob is None:
        second: list[dict] = [{}]
    elif knob == "top_k":
        second = [{"top_k": k} for k in row.get("k_grid", tuning.TOP_K_GRID)]
    elif knob == "entropy":
        second = [{"mining_opts": {"KNOWN_REJECTION.MEASURE": "entropy", "KNOWN_REJECTION.THRESHOLD": t}}
                  for t in tuning.ENTROPY_GRID]
    elif knob == "leaf_distance":
        qs = tuning.leaf_distance_quantiles(model, TUNE)
        log(f"[tradeoff] leaf-distance grid (quantiles {tuning.LEAF_QUANTILES} on {TUNE}): {qs}")
        second = [{"mining_opts": {"KNOWN_REJECTION.MEASURE": "leaf_distance", "KNOWN_REJECTION.THRESHOLD": q}}
                  for q in qs]
    elif knob == "mask_quality":
        second = [{"mining_opts": {"MASK_QUALITY.POWER": 1.0, "MASK_QUALITY.MIN_SCORE": t}} for t in MIN_SCORES]
    else:
        raise ValueError(f"unknown knob {knob!r}")
    return [{"object_threshold": t, "top_k": s.get("top_k"), "mining_opts": s.get("mining_opts", {})}
            for t, s in itertools.product(THRESHOLDS, second)]


def pareto(points: list[dict], x: str = "PQ_known", y: str = "PQ_unk") -> list[dict]:
    """The points no other point dominates (at least as high on both, higher on one), by ``x``."""
    keep = [p for p in points
            if not any(q[x] >= p[x] and q[y] >= p[y] and (q[x] > p[x] or q[y] > p[y]) for q in points)]
    out, seen = [], set()
    for p in sorted(keep, key=lambda p: (p[x], p[y])):
        if (p[x], p[y]) not in seen:  # equal points: the first setting stands for them
            seen.add((p[x], p[y]))
            out.append(p)
    return out


def interpolate(level: float | np.ndarray, known: np.ndarray, unknown: np.ndarray) -> np.ndarray:
    """Unknown PQ at known PQ ``level`` on the frontier through the points (``known [P, B]``,
    ``unknown [P, B]``, one column per resample): linear between neighbours in known PQ, the end
    value beyond the ends. Returns ``[B]``."""
    known, unknown = np.atleast_2d(known), np.atleast_2d(unknown)
    out = np.empty(known.shape[1])
    for b in range(known.shape[1]):
        order = np.argsort(known[:, b], kind="stable")
        out[b] = np.interp(level, known[order, b], unknown[order, b])
    return out


def _setting_label(s: dict) -> str:
    parts = [f"t {s['object_threshold']:g}"]
    if s.get("top_k") is not None:
        parts.append(f"K {s['top_k']}")
    for k, v in sorted((s.get("mining_opts") or {}).items()):
        if k.endswith("THRESHOLD") or k.endswith("MIN_SCORE"):
            parts.append(f"{k.split('.')[0].lower()} {v:g}")
    return ", ".join(parts)


def _shipped(model: str) -> dict:
    cfg = protocol.model_config(model)
    return {"object_threshold": float(cfg.MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD),
            "top_k": int(cfg.MODEL.HYP2FORMER.MINING.TOP_K), "scope": str(cfg.MODEL.HYP2FORMER.MINING.TOP_K_SCOPE),
            "mining_opts": {}}


def run(out_dir: Path, models: dict[str, str] | None = None, rows: tuple[dict, ...] = ROWS, resamples: int = 1000,
        seed: int = 0, ci: float = 0.95, cache: Path | None = None, log: Callable = print) -> dict:
    """Sweep, choose, evaluate and compare every row (module docstring); writes
    ``tradeoff.json``, ``tradeoff.md``, ``frontier.png`` and ``per_image.json.gz`` (the report
    passes' per-image sums) to ``out_dir``. ``models``: ``{"baseline": name, "hyp2former":
    name}`` (zoo names or run folders; default the zoo pair); ``cache``: where each pass's result
    is kept (a rerun reuses it)."""
    models = {"baseline": BASELINE, "hyp2former": HYP2FORMER, **(models or {})}
    tuning.check_split(TUNE)
    out_dir.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    result: dict = {"tuning_split": TUNE, "report_splits": {"known": CLOSED, "unknown": OPEN}, "models": models,
                    "thresholds": list(THRESHOLDS), "bootstrap": {"resamples": resamples, "seed": seed, "ci": ci},
                    "rows": []}
    per_image: dict[str, dict] = {}
    grids = [sweep_grid(row, models[row["model"]], log) for row in rows]
    todo, done = sum(map(len, grids)), 0
    for row, grid in zip(rows, grids):
        model = models[row["model"]]
        # protocol.evaluate's cache names a pass by its settings and split, not its model: one folder per model
        model_cache = cache / str(model).strip("/").replace("/", "__") if cache is not None else None
        trials = []
        for s in grid:
            t0 = time.perf_counter()
            m = protocol.evaluate(model, row["mode"], TUNE, model_cache, top_k=s["top_k"], scope=row.get("scope"),
                                  object_threshold=s["object_threshold"],
                                  mining_opts=s["mining_opts"] or None)["metrics"]
            trials.append({**s, "PQ_known": m["PQ"], "PQ_unk": m.get("PQ_unk", 0.0),
                           "seconds": round(time.perf_counter() - t0, 1)})
            done += 1
            elapsed = time.perf_counter() - started
            log(f"[tradeoff] {done}/{todo} {row['row']}: {_setting_label(s)} -> known {m['PQ']:.2f}, unknown "
                f"{m.get('PQ_unk', 0.0):.2f} on {TUNE} ({elapsed:.0f} s, ETA {elapsed / done * (todo - done):.0f} s)")
        front = pareto(trials)
        shipped = _shipped(model)
        ships = row.get("scope") in (None, shipped.pop("scope"))  # a row of another scope has no shipped point
        if row["mode"] != "hierarchy":
            shipped["top_k"] = None  # K plays no part outside hierarchy mining
        points = [dict(p, shipped=False) for p in front]
        match = next((p for p in points if p["object_threshold"] == shipped["object_threshold"]
                      and (p["top_k"] in (None, shipped["top_k"])) and not p["mining_opts"]), None)
        if match is not None and ships:
            match["shipped"] = True
        elif ships:
            points.append({**shipped, "shipped": True, "pareto": False})
        report_points = []
        for p in points:
            s = {"top_k": p["top_k"], "object_threshold": p["object_threshold"], "scope": row.get("scope"),
                 "mining_opts": p["mining_opts"] or None}
            known = protocol.evaluate(model, row["mode"], CLOSED, model_cache, **s)
            unknown = protocol.evaluate(model, row["mode"], OPEN, model_cache, **s)
            key = f"{row['row']} | {_setting_label(p)}"
            per_image[key] = {"known": known["per_image"], "unknown": unknown["per_image"]}
            report_points.append({"setting": {k: p[k] for k in ("object_threshold", "top_k", "mining_opts")},
                                  "label": _setting_label(p), "shipped": p["shipped"], "pareto": p.get("pareto", True),
                                  "tune": ({"PQ_known": p["PQ_known"], "PQ_unk": p["PQ_unk"]}
                                           if "PQ_known" in p else None),
                                  "PQ_known": known["metrics"]["PQ"], "PQ_unk": unknown["metrics"].get("PQ_unk", 0.0),
                                  "per_image_key": key})
        log(f"[tradeoff] {row['row']}: {len(front)} Pareto points of {len(trials)} trials on {TUNE}, evaluated on "
            f"{CLOSED} / {OPEN}")
        result["rows"].append({**row, "model_name": model, "trials": trials, "points": report_points})
    _intervals(result, per_image, resamples, seed, ci)
    result["scope_choice"] = scope_choice(result, models["hyp2former"], per_image, resamples, seed, ci,
                                          cache / str(models["hyp2former"]).strip("/").replace("/", "__")
                                          if cache is not None else None)
    result["seconds"] = round(time.perf_counter() - started, 1)
    with gzip.open(out_dir / "per_image.json.gz", "wt") as f:
        f.write(jsonio.dumps(per_image))
    _write(out_dir, result)
    return result


def scope_choice(result: dict, model: str, per_image: dict[str, dict], resamples: int, seed: int, ci: float,
                 cache: Path | None) -> dict | None:
    """The K rule (``MINING.TOP_K_SCOPE``), decided on the tuning split: for each scope, K by the
    zoo's rule (:func:`~.protocol.choose_mining`: the highest unknown PQ at the shipped object
    threshold, ties the smaller K) from the scope's row of the sweep; then the paired interval
    (images resampled) of segments − queries on the tuning split for unknown PQ, known PQ and
    their mean. The rule: the paper's ``queries`` unless ``segments`` has the higher mean with
    its whole interval above 0. The report splits get the same paired intervals (nothing is
    chosen there). ``per_image`` receives the tuning passes' per-image sums."""
    t0 = _shipped(model)["object_threshold"]
    rows = {r.get("scope"): r for r in result["rows"] if r["mode"] == "hierarchy" and r["knob"] == "top_k"}
    if any(scope not in rows for scope in SCOPES):
        return None  # the run has not both scopes' rows
    chosen, stats = {}, {}
    for scope in SCOPES:
        trials = [t for t in rows[scope]["trials"] if t["object_threshold"] == t0]
        best = protocol.choose_mining(trials)
        chosen[scope] = {"object_threshold": t0, "top_k": best["top_k"], "tune_PQ_known": best["PQ_known"],
                         "tune_PQ_unk": best["PQ_unk"]}
        for split in (TUNE, CLOSED, OPEN):
            r = protocol.evaluate(model, "hierarchy", split, cache, top_k=best["top_k"], scope=scope,
                                  object_threshold=t0)
            per_image[f"scope {scope} | K {best['top_k']} | {split}"] = r["per_image"]
            stats[scope, split] = ImageStats.from_report(r["per_image"])
    out: dict = {"object_threshold": t0, "chosen": chosen, "tuning": {}, "report": {},
                 "rule": "queries (the paper's) unless segments has the higher mean of known and unknown PQ on the "
                         "tuning split with its whole paired interval above 0"}
    for split, where, keys in ((TUNE, "tuning", ("PQ_known", "PQ_unk", "mean")), (CLOSED, "report", ("PQ_known",)),
                               (OPEN, "report", ("PQ_unk",))):
        a, b = stats["segments", split], stats["queries", split]
        ids = [i for i in a.image_ids if i in set(b.image_ids)]
        a, b = a.subset(ids), b.subset(ids)
        boot = Bootstrap(resamples, seed, ci)  # one split: both scopes drawn alike
        ta, tb, pa, pb = boot.draw(a), boot.draw(b), boot.point(a), boot.point(b)
        for key in keys:
            if key == "mean":
                d = float((pa["PQ_known"][0] + pa["PQ_unk"][0] - pb["PQ_known"][0] - pb["PQ_unk"][0]) / 2)
                diff = (ta["PQ_known"] + ta["PQ_unk"] - tb["PQ_known"] - tb["PQ_unk"]) / 2
            else:
                d, diff = float(pa[key][0] - pb[key][0]), ta[key] - tb[key]
            lo, hi = boot.interval(diff)
            out[where].setdefault(split, {})[key] = {
                "segments": float((pa["PQ_known"][0] + pa["PQ_unk"][0]) / 2) if key == "mean" else float(pa[key][0]),
                "queries": float((pb["PQ_known"][0] + pb["PQ_unk"][0]) / 2) if key == "mean" else float(pb[key][0]),
                "difference": d, "low": lo, "high": hi, "sign_changes": sign_changes(d, diff)}
    mean = out["tuning"][TUNE]["mean"]
    out["decision"] = "segments" if mean["low"] > 0 else "queries"
    return out


def _write(out_dir: Path, result: dict) -> None:
    """``tradeoff.json``, ``frontier.png``, ``tradeoff.md`` and, with both scopes' rows,
    ``scope_choice.json`` (the K rule's record, which ``tools/package_zoo_model.py
    --scope-record`` ships) of ``result``."""
    (out_dir / "tradeoff.json").write_text(jsonio.dumps(result, indent=2))
    sc = result.get("scope_choice")
    if sc:
        chosen = sc["chosen"][sc["decision"]]
        record = {"dataset": result["tuning_split"], "model": result["models"]["hyp2former"],
                  "chosen": {"top_k_scope": sc["decision"], "top_k": chosen["top_k"],
                             "object_mask_threshold": chosen["object_threshold"]},
                  "rule": sc["rule"], "per_scope": sc["chosen"], "tuning": sc["tuning"], "report": sc["report"],
                  "made_by": "python tools/tradeoff.py (docs/tradeoff/tradeoff.md)"}
        (out_dir / "scope_choice.json").write_text(jsonio.dumps(record, indent=2))
    plot(result, out_dir / "frontier.png")
    (out_dir / "tradeoff.md").write_text(markdown(result))


def _intervals(result: dict, per_image: dict[str, dict], resamples: int, seed: int, ci: float) -> None:
    """Each report point's intervals and the pairwise differences at matched known PQ, from one
    set of resamples per split (paired across rows)."""
    first = next(iter(per_image.values()))
    bootstrap = Bootstrap(resamples, seed, ci)  # split 0: val_closed, 1: val_open; every row paired
    for split, side in enumerate(("known", "unknown")):
        bootstrap.draw(ImageStats.from_report(first[side]), split)  # the first record fixes the image order
    boot = {}
    for row in result["rows"]:
        kb, ub = [], []
        for p in row["points"]:
            pi = per_image[p["per_image_key"]]
            known = bootstrap.draw(pi["known"], 0)["PQ_known"]
            unknown = bootstrap.draw(pi["unknown"], 1)["PQ_unk"]
            p["PQ_known_interval"] = list(bootstrap.interval(known))
            p["PQ_unk_interval"] = list(bootstrap.interval(unknown))
            kb.append(known)
            ub.append(unknown)
        boot[row["row"]] = (row, np.array(kb), np.array(ub))
    result["pairs"] = frontier_pairs(boot, ci)


def rerender(out_dir: Path, resamples: int = 1000, seed: int = 0, ci: float = 0.95) -> dict:
    """The intervals, pairs, figure and markdown again from a finished run's records in
    ``out_dir`` (``tradeoff.json`` and ``per_image.json.gz``), e.g. with other ``resamples`` or
    ``ci``: nothing is evaluated again."""
    result = json.loads((out_dir / "tradeoff.json").read_text())
    with gzip.open(out_dir / "per_image.json.gz", "rt") as f:
        per_image = json.load(f)
    result["bootstrap"] = {"resamples": resamples, "seed": seed, "ci": ci}
    _intervals(result, per_image, resamples, seed, ci)
    _write(out_dir, result)
    return result


def frontier_pairs(boot: dict[str, tuple[dict, np.ndarray, np.ndarray]], ci: float) -> list[dict]:
    """For every pair of rows, the unknown-PQ difference (first − second) at matched known PQ:
    at :data:`LEVELS` of the overlap of their frontiers' known-PQ ranges, interpolated on each
    frontier in every resample (``boot``: row -> (row, known [P, B], unknown [P, B]) of its
    report points; the frontier is the points chosen as Pareto points on the tuning split)."""
    def frontier(row: dict, known: np.ndarray, unknown: np.ndarray):
        # the Pareto points chosen on the tuning split; a shipped point off it is drawn only
        keep = [i for i, p in enumerate(row["points"]) if p.get("pareto", True)]
        return [(row["points"][i]["PQ_known"], row["points"][i]["PQ_unk"]) for i in keep], known[keep], unknown[keep]

    pairs = []
    for (a, (ra, ka, ua)), (b, (rb, kb, ub)) in itertools.combinations(boot.items(), 2):
        pa, ka, ua = frontier(ra, ka, ua)
        pb, kb, ub = frontier(rb, kb, ub)
        lo = max(min(x for x, _ in pa), min(x for x, _ in pb))
        hi = min(max(x for x, _ in pa), max(x for x, _ in pb))
        entry: dict = {"rows": [a, b], "overlap": [lo, hi] if lo <= hi else None, "levels": []}
        if lo <= hi:
            for q in LEVELS:
                level = lo + q * (hi - lo)
                point = float(interpolate(level, np.array([[x] for x, _ in pa]), np.array([[y] for _, y in pa]))[0]
                              - interpolate(level, np.array([[x] for x, _ in pb]), np.array([[y] for _, y in pb]))[0])
                diff = interpolate(level, ka, ua) - interpolate(level, kb, ub)
                low, high = percentile_interval(diff, ci)
                entry["levels"].append({"PQ_known": level, "difference": point, "low": low, "high": high,
                                        "sign_changes": sign_changes(point, diff),
                                        "real": bool(low > 0 or high < 0)})
        pairs.append(entry)
    return pairs


def plot(result: dict, path: Path) -> None:
    """Every row's report points as a frontier (known PQ on ``val_closed`` against unknown PQ on
    ``val_open``), the bootstrap intervals as bars, the shipped settings as stars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 6.5), dpi=110)
    for i, row in enumerate(result["rows"]):
        pts = sorted(row["points"], key=lambda p: p["PQ_known"])
        color = f"C{i}"
        x = np.array([p["PQ_known"] for p in pts])
        y = np.array([p["PQ_unk"] for p in pts])
        xerr = np.array([[p["PQ_known"] - p["PQ_known_interval"][0], p["PQ_known_interval"][1] - p["PQ_known"]]
                         for p in pts]).T
        yerr = np.array([[p["PQ_unk"] - p["PQ_unk_interval"][0], p["PQ_unk_interval"][1] - p["PQ_unk"]]
                         for p in pts]).T
        front = [p.get("pareto", True) for p in pts]
        ax.plot(x[front], y[front], "-o", color=color, ms=4, lw=1.4,
                ls="--" if row["row"].startswith("extension") else "-", label=row["row"])
        ax.errorbar(x, y, xerr=xerr, yerr=yerr, fmt="none", ecolor=color, alpha=0.35, lw=0.9)
        for p in pts:
            if p["shipped"]:
                ax.plot(p["PQ_known"], p["PQ_unk"], "*", color=color, ms=14, mec="black", mew=0.8)
    b = result["bootstrap"]
    ax.set_xlabel(f"known PQ on {result['report_splits']['known']} (row's mining)")
    ax.set_ylabel(f"unknown PQ on {result['report_splits']['unknown']}")
    ax.set_title(f"Settings chosen on {result['tuning_split']} (Pareto points); bars: {100 * b['ci']:g} % "
                 f"bootstrap intervals; ★ shipped setting", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7.5, loc="lower left")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _fmt_iv(v: float, iv: list[float]) -> str:
    return f"{v:.1f} [{iv[0]:.1f}, {iv[1]:.1f}]"


def markdown(result: dict) -> str:
    """The frontier's points and the pairwise comparisons as markdown."""
    b = result["bootstrap"]
    models = ", ".join(f"`{v}`" for v in result["models"].values())
    lines = ["# Known / unknown trade-off frontiers on shapes_ow v2", "",
             f"Made by `python tools/tradeoff.py` ({models}; its log: `log.txt`). Every row's knobs — the "
             "object-mask threshold "
             f"{{{', '.join(f'{t:g}' for t in result['thresholds'])}}}, K {{{', '.join(map(str, tuning.TOP_K_GRID))}}} "
             f"for hierarchy mining ({{{', '.join(map(str, QUERY_K_GRID))}}} where K counts queries), the "
             "known-side rejection's threshold (entropy "
             f"{{{', '.join(f'{t:g}' for t in tuning.ENTROPY_GRID)}}}; leaf distance: quantiles "
             f"{{{', '.join(f'{q:g}' for q in tuning.LEAF_QUANTILES)}}} of the kept known things' distances on "
             f"`{result['tuning_split']}`) or the mask-quality term's minimum score "
             f"{{{', '.join(f'{t:g}' for t in MIN_SCORES)}}} — are swept on `{result['tuning_split']}`; every trial is "
             "in `tradeoff.json`.", "", "![frontiers](frontier.png)", "",
             f"Report points: the Pareto settings of each row on `{result['tuning_split']}` (and the shipped "
             f"setting, ★), evaluated on `{result['report_splits']['known']}` (known PQ) and "
             f"`{result['report_splits']['unknown']}` (unknown PQ); [low, high]: {100 * b['ci']:g} % percentile "
             f"bootstrap intervals over images ({b['resamples']} resamples, seed {b['seed']}).", "",
             "| row | setting | tune known / unknown | known PQ | unknown PQ |", "|---|---|---|---|---|"]
    for row in result["rows"]:
        for p in sorted(row["points"], key=lambda p: p["PQ_known"]):
            tune = f"{p['tune']['PQ_known']:.1f} / {p['tune']['PQ_unk']:.1f}" if p["tune"] else "(not Pareto)"
            lines.append(f"| {row['row']} | {p['label']}{' ★' if p['shipped'] else ''} | {tune} | "
                         f"{_fmt_iv(p['PQ_known'], p['PQ_known_interval'])} | "
                         f"{_fmt_iv(p['PQ_unk'], p['PQ_unk_interval'])} |")
    lines += ["", "Unknown-PQ difference (first row − second) at matched known PQ (the 25 / 50 / 75 % points of "
              "the overlap of their frontiers' known-PQ ranges; a frontier: the row's Pareto points, not a shipped "
              "point off them), paired interval; **bold**: the interval excludes 0.", "",
              "| first row | second row | at known PQ | difference [interval] |", "|---|---|---|---|"]
    for pair in result["pairs"]:
        if not pair["levels"]:
            lines.append(f"| {pair['rows'][0]} | {pair['rows'][1]} | no overlap | — |")
            continue
        cells = [protocol.format_difference(lv["difference"], lv["low"], lv["high"]) for lv in pair["levels"]]
        levels = " / ".join(f"{lv['PQ_known']:.1f}" for lv in pair["levels"])
        lines.append(f"| {pair['rows'][0]} | {pair['rows'][1]} | {levels} | {' / '.join(cells)} |")
    sc = result.get("scope_choice")
    if sc:
        lines += ["", "## The K rule (`MINING.TOP_K_SCOPE`), decided on the tuning split", "",
                  f"K per scope by the zoo's rule (highest unknown PQ on `{result['tuning_split']}` at the shipped "
                  f"object threshold {sc['object_threshold']:g}; ties: the smaller K): "
                  + ", ".join(f"`{s}` K = {c['top_k']}" for s, c in sc["chosen"].items())
                  + f". Rule: {sc['rule']}. Paired intervals (segments − queries, images resampled):", "",
                  "| split | metric | segments | queries | difference [interval] |", "|---|---|---|---|---|"]
        for where in ("tuning", "report"):
            for split, metrics in sc[where].items():
                for key, v in metrics.items():
                    name = "mean of known and unknown PQ" if key == "mean" else key
                    lines.append(f"| `{split}` ({where}) | {name} | {v['segments']:.1f} | {v['queries']:.1f} | "
                                 f"{protocol.format_difference(v['difference'], v['low'], v['high'])} |")
        lines += ["", f"**Decision: `{sc['decision']}`.**"]
    lines.append("")
    return "\n".join(lines)

