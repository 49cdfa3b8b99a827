"""Mining diagnostics: what the unknown mining's candidate pool holds, how well each score ranks
it, and how much a better ranking could give (``tools/diagnose_mining.py``).

For every image of a split, with the model's own settings:

* **candidates** are the queries not kept as known (every mining mode's pool). Each is given
  one kind by its binary mask at output resolution (IoU > 0.5 is a match, as in PQ):
  ``unknown_within`` / ``unknown_outside`` (it matches a GT unknown of that kind),
  ``duplicate`` (it matches a GT segment that a kept segment already matches, or half of it
  lies on one kept segment), ``missed_known`` (it matches a known GT thing that no kept segment
  matches), ``stuff`` / ``clutter`` (it matches, or lies mostly on, GT stuff of that kind),
  ``nothing`` (an empty mask, or none of these);
* **claimed unknowns**: GT unknowns that a kept *known* segment matches (the known side took
  them before the mining could);
* **AUROC** of each candidate score for true unknowns against the other candidates: ``s``,
  ``S_hier``, ``S_div`` (hierarchy scorer), ``1 − max known prob``, ``entropy`` (of the
  ``K + 1`` class probabilities), ``no_object`` probability, ``mask_quality`` (mean mask
  probability inside the binary mask), ``leaf_distance`` (to the nearest leaf proxy, larger =
  more unknown);
* **unknown PQ per K** with the mined candidates ranked by ``s``, at random (seeded), and
  perfectly (by IoU with the best GT unknown): the same panoptic merge as the model's
  (:meth:`~hyp2former.modeling.PostProcessor.panoptic`, K counting segments), only the rank changed.

:func:`classify_candidates` is the per-image core (NumPy, testable on hand-built masks);
:func:`diagnose` runs a model over a registered dataset.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
import torch
from detectron2.data import DatasetCatalog, MetadataCatalog

from hyp2former_eval.files import read_id_png
from hyp2former_eval.open_set import OpenSetAccumulator, OpenSetSpec, auroc, mask_overlaps

from ..evaluation.export import contiguous_to_dataset
from ..evaluation.open_set_panoptic import spec_from_metadata

__all__ = ["FEATURES", "KINDS", "classify_candidates", "diagnose", "markdown", "plot"]

KINDS = ("unknown_within", "unknown_outside", "duplicate", "missed_known", "stuff", "clutter", "nothing")
FEATURES = ("s", "S_hier", "S_div", "one_minus_max_known", "entropy", "no_object", "mask_quality", "leaf_distance")
K_GRID = (1, 2, 3, 4, 6, 8, 10)
RANKINGS = ("s", "random", "perfect")


def classify_candidates(gt_ids: np.ndarray, segments: list[dict], spec: OpenSetSpec, kept: np.ndarray,
                        kept_known: np.ndarray, candidates: np.ndarray) -> dict:
    """The kinds of one image's candidates and the GT unknowns its kept known segments claim.

    Args:
        gt_ids: ``[H, W]`` GT segment ids (0 = VOID).
        segments: GT ``segments_info`` (dataset category ids; an unknown's kind in
            ``unknown_kind`` or through ``original_category_id`` and ``spec.held_out_kinds``).
        spec: the dataset's categories.
        kept: ``[M, H, W]`` bool, the kept segments of the prediction (known and unknown).
        kept_known: ``[M]`` bool, which of them are known classes.
        candidates: ``[N, H, W]`` bool, the candidates' binary masks.

    Returns:
        ``{"kinds": [N] kind names, "best_unknown_iou": [N] floats, "true": [N] bools,
        "gt_unknowns": count, "claimed": count}``.
    """
    segs = [s for s in segments if not s.get("iscrowd", 0)]
    cat = np.array([s["category_id"] for s in segs], dtype=np.int64)
    is_unknown = cat == (spec.unknown if spec.unknown is not None else -1)
    is_stuff = np.isin(cat, list(spec.stuff))
    is_clutter = np.isin(cat, list(spec.clutter))
    kinds_gt = [s.get("unknown_kind", spec.held_out_kinds.get(s.get("original_category_id"))) for s in segs]
    n = candidates.shape[0]
    _, kept_iou, _ = mask_overlaps(kept, gt_ids, segs)  # [S, M]
    matched_by_kept = (kept_iou > 0.5).any(1)
    claimed = int(((kept_iou[:, kept_known] > 0.5).any(1) & is_unknown).sum())
    out = {"kinds": [], "best_unknown_iou": [], "true": [], "gt_unknowns": int(is_unknown.sum()), "claimed": claimed}
    if n == 0:
        return out
    inter, iou, area = mask_overlaps(candidates, gt_ids, segs)  # [S, N]
    flat_c = candidates.reshape(n, -1).astype(np.float32)
    on_kept = (flat_c @ kept.reshape(len(kept), -1).astype(np.float32).T) if len(kept) else np.zeros((n, 0))
    stuff_px = inter[is_stuff & ~is_clutter].sum(0)  # [N] pixels on GT stuff, clutter apart
    clutter_px = inter[is_stuff & is_clutter].sum(0)
    for i in range(n):
        unk = np.where(is_unknown, iou[:, i], 0.0) if len(segs) else np.zeros(0)
        best_unk = float(unk.max()) if unk.size else 0.0
        out["best_unknown_iou"].append(best_unk)
        out["true"].append(best_unk > 0.5)
        if area[i] == 0:
            kind = "nothing"
        elif best_unk > 0.5:
            j = int(unk.argmax())
            kind = "unknown_outside" if kinds_gt[j] == "outside" else "unknown_within"
        else:
            j = int(iou[:, i].argmax()) if len(segs) else -1
            hit = j >= 0 and iou[j, i] > 0.5
            if (hit and matched_by_kept[j]) or (on_kept.shape[1] and on_kept[i].max() >= 0.5 * area[i]):
                kind = "duplicate"
            elif hit and not is_stuff[j]:
                kind = "missed_known"
            elif (hit and is_clutter[j]) or clutter_px[i] > 0.5 * area[i]:
                kind = "clutter"
            elif hit or stuff_px[i] > 0.5 * area[i]:
                kind = "stuff"
            else:
                kind = "nothing"
        out["kinds"].append(kind)
    return out


def _features(mask_cls: torch.Tensor, masks: torch.Tensor, scorer, distances: torch.Tensor | None,
              leaves: torch.Tensor | None) -> tuple[dict[str, np.ndarray], torch.Tensor | None]:
    """Every candidate score ``[Q]`` of one image (NaN where the model has no hyperbolic branch),
    and the scorer's object consistency ``[Q]`` (``None`` without one)."""
    q = mask_cls.shape[0]
    prob = mask_cls.float().softmax(-1)
    nan = np.full(q, np.nan)
    binary = masks > 0
    mp = masks.sigmoid() * binary
    out = {
        "one_minus_max_known": (1 - prob[:, :-1].max(-1).values).numpy(),
        "entropy": (-(prob * prob.clamp_min(1e-12).log()).sum(-1)).numpy(),
        "no_object": prob[:, -1].numpy(),
        "mask_quality": (mp.flatten(1).sum(1) / binary.flatten(1).sum(1).clamp_min(1)).numpy(),
        "s": nan, "S_hier": nan, "S_div": nan, "leaf_distance": nan,
    }
    consistent = None
    if scorer is not None and distances is not None:
        s, consistent, s_div, s_hier = scorer.scores(distances)
        out.update(s=s.numpy(), S_div=s_div.numpy(), S_hier=s_hier.float().numpy())
        out["leaf_distance"] = distances[:, leaves].min(-1).values.numpy()
    return out, consistent


@torch.no_grad()
def diagnose(model: torch.nn.Module, cfg, dataset: str, limit: int | None = None, seed: int = 0,
             k_grid: tuple[int, ...] = K_GRID, progress=None) -> dict:
    """Diagnostics of ``model`` (built from ``cfg``, weights loaded; its config's thresholds and
    mining) on a registered panoptic ``dataset`` with an ``unknown`` category (its first
    ``limit`` images). ``progress(i, n)`` is called after each image.

    The ``s`` ranking is the hierarchy score where the model has the hyperbolic branch, else the
    candidates' objectness (the baseline has no ``s``; the report says which).

    Returns the JSON-able report: candidate kinds (counts), GT unknowns and how many kept known
    segments claim, per-feature AUROC (percent; NaN where undefined), and unknown PQ per K for
    each ranking.
    """
    from ..data import build_mapper
    from ..modeling.postprocess import HierarchyMining, QuerySelection

    model.eval()
    meta = MetadataCatalog.get(dataset)
    spec = spec_from_metadata(meta)
    if spec.unknown is None:
        raise ValueError(f"{dataset} has no `unknown` category: the diagnostics need a split with unknowns")
    pp = model.postprocess
    unknown_id = pp.unknown_id if pp.unknown_id is not None else int(meta.unknown_contiguous_id)
    to_dataset = contiguous_to_dataset(meta)
    scorer, leaves = None, None
    if model.hyperbolic is not None:
        scorer = pp.mining.hook if isinstance(pp.mining.hook, HierarchyMining) else None
        if scorer is None:
            raise ValueError("a model with the hyperbolic branch needs MODEL.HYP2FORMER.MINING.MODE hierarchy here "
                             "(its scorer ranks the candidates)")
        leaves = model.hyperbolic.hierarchy.level == 0
    records = DatasetCatalog.get(dataset)[:limit]  # (generates a missing built-in split first)
    gt = {a["image_id"]: a for a in json.loads(Path(meta.panoptic_json).read_text())["annotations"]}
    if not any(seg["category_id"] == spec.unknown for a in gt.values() for seg in a["segments_info"]):
        raise ValueError(f"{dataset} has no GT `unknown` segment: the diagnostics need a split with unknowns")
    mapper = build_mapper(cfg, False)
    rng = np.random.default_rng(seed)
    kinds: Counter = Counter()
    per_feature: dict[str, list[tuple[float, bool]]] = {f: [] for f in FEATURES}
    accs = {(r, k): OpenSetAccumulator(spec) for r in RANKINGS for k in k_grid}
    gt_unknowns = claimed = 0
    for i, rec in enumerate(records, 1):
        inp = mapper(rec)
        images = model.preprocess([inp])
        outputs = model.network_outputs(images)
        distances = model.query_distances(outputs)
        known, extra = pp.select(outputs["pred_logits"], outputs["pred_masks"], distances)
        h, w = inp.get("height", images.image_sizes[0][0]), inp.get("width", images.image_sizes[0][1])
        image_masks = pp.image_masks(outputs["pred_masks"][0], tuple(images.tensor.shape[-2:]),
                                     images.image_sizes[0], (h, w))
        image_masks.full = masks = image_masks.at_output()  # every candidate's mask is read below
        mask_cls = outputs["pred_logits"][0]
        known_b = known.image(0)
        pan, info = pp.panoptic(image_masks, known_b, None if extra is None else extra.image(0))
        pan = pan.numpy()
        kept = np.stack([pan == s["id"] for s in info]) if info else np.zeros((0, h, w), bool)
        kept_known = np.array([s["category_id"] != unknown_id for s in info], bool)
        cand = (~known_b.keep).nonzero().squeeze(1)
        ann = gt[rec["image_id"]]
        gt_ids = read_id_png(str(Path(meta.panoptic_root) / ann["file_name"]))
        res = classify_candidates(gt_ids, ann["segments_info"], spec, kept, kept_known, (masks[cand] > 0).numpy())
        gt_unknowns += res["gt_unknowns"]
        claimed += res["claimed"]
        kinds.update(res["kinds"])
        feats, consistent = _features(mask_cls, masks, scorer, None if distances is None else distances[0], leaves)
        for f in FEATURES:
            vals = feats[f][cand.numpy()]
            per_feature[f] += [(float(v), bool(t)) for v, t in zip(vals, res["true"]) if not math.isnan(float(v))]
        # Unknown PQ per K: the pool the hierarchy mining ranks (not kept as known, object-consistent;
        # every candidate without the hyperbolic branch) under each ranking, K counting segments.
        eligible = ~known_b.keep if consistent is None else ~known_b.keep & consistent
        iou_full = np.zeros(mask_cls.shape[0])
        iou_full[cand.numpy()] = res["best_unknown_iou"]
        ranks = {"s": torch.as_tensor(feats["s"]) if scorer is not None else 1 - torch.as_tensor(feats["no_object"]),
                 "random": torch.as_tensor(rng.random(mask_cls.shape[0])),
                 "perfect": torch.as_tensor(iou_full)}
        objectness = 1.0 - mask_cls.float().softmax(-1)[:, -1]
        labels = torch.full_like(known_b.labels, unknown_id)
        for r in RANKINGS:
            for k in k_grid:
                sel = QuerySelection(eligible, labels, objectness, rank=ranks[r].float(), max_segments=k)
                p, segs = pp.panoptic(image_masks, known_b, sel)
                accs[r, k].add(gt_ids, ann["segments_info"], p.numpy(),
                               [{"id": s["id"], "category_id": to_dataset[s["category_id"]]} for s in segs])
        if progress is not None:
            progress(i, len(records))
    candidates = sum(kinds.values())
    return {
        "dataset": dataset, "images": len(records), "object_mask_threshold": pp.object_mask_threshold,
        "mining_mode": type(pp.mining.hook).__name__ if pp.mining.hook is not None else "ClosedWorld",
        "candidates": candidates, "kinds": {k: kinds.get(k, 0) for k in KINDS},
        "gt_unknowns": gt_unknowns, "claimed_by_kept_known": claimed,
        "true_unknown_candidates": kinds.get("unknown_within", 0) + kinds.get("unknown_outside", 0),
        "auroc": {f: 100 * auroc([v for v, _ in per_feature[f]], [t for _, t in per_feature[f]])
                  if per_feature[f] else math.nan for f in FEATURES},
        "pq_unknown_per_k": {r: {str(k): accs[r, k].report()["percent"]["PQ_unk"] for k in k_grid} for r in RANKINGS},
        "s_ranking": "s = S_div + beta * S_hier" if scorer is not None else "objectness (no hyperbolic branch)",
        "seed": seed,
    }


def _fmt(v: float) -> str:
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.1f}"


def markdown(report: dict) -> str:
    """The report as markdown tables."""
    n = max(report["candidates"], 1)
    lines = [f"# Mining diagnostics: {report['dataset']} ({report['images']} images)", "",
             f"Object threshold {report['object_mask_threshold']:g}, mining `{report['mining_mode']}`; "
             f"{report['candidates']} candidates (queries not kept as known); {report['gt_unknowns']} GT unknowns, "
             f"**{report['claimed_by_kept_known']} claimed by kept known segments**.", "",
             "| candidate kind | count | share |", "|---|---|---|"]
    lines += [f"| {k} | {c} | {100 * c / n:.1f} % |" for k, c in report["kinds"].items()]
    lines += ["", "AUROC (percent) of each score for true unknowns against the other candidates:", "",
              "| " + " | ".join(FEATURES) + " |", "|" + "---|" * len(FEATURES),
              "| " + " | ".join(_fmt(report["auroc"][f]) for f in FEATURES) + " |", "",
              f"Unknown PQ per K (the `s` ranking: {report['s_ranking']}; random: seed {report['seed']}; "
              "perfect: by IoU with the best GT unknown):", ""]
    ks = list(next(iter(report["pq_unknown_per_k"].values())))
    lines += ["| ranking | " + " | ".join(f"K = {k}" for k in ks) + " |", "|---|" + "---|" * len(ks)]
    lines += [f"| {r} | " + " | ".join(_fmt(v[k]) for k in ks) + " |" for r, v in report["pq_unknown_per_k"].items()]
    return "\n".join(lines) + "\n"


def plot(report: dict, path: str | Path) -> Path:
    """One figure: the candidate pool by kind, and unknown PQ per K for each ranking."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    kinds = list(report["kinds"])
    a.barh(kinds[::-1], [report["kinds"][k] for k in kinds[::-1]], color="#4c72b0")
    a.set_xlabel("candidates")
    a.set_title(f"candidate pool ({report['claimed_by_kept_known']} of {report['gt_unknowns']} GT unknowns "
                "claimed by known)", fontsize=9)
    for r, v in report["pq_unknown_per_k"].items():
        ks = [int(k) for k in v]
        b.plot(ks, [v[str(k)] for k in ks], marker="o", label=r)
    b.set_xlabel("K (unknown segments per image)")
    b.set_ylabel("unknown PQ")
    b.legend()
    b.set_title(report["dataset"], fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
