#!/usr/bin/env python
"""How inference cost grows with the image, the number of queries and the class set: forward,
closed and hierarchy post-processing (both K scopes), and the mining's own parts, with peak memory.

    python benchmarks/bench_cost_curves.py [--cases r50_coco133,r50_city19,r50_coco133_decisive,zoo_mnv2]
        [--sizes 256x256,512x512,512x1024,1024x1024,1024x2048] [--queries 100,200] [--reps 3]
        [--json output/bench/cost_curves.json] [--figure docs/images/cost_curves.png]

Cases (one model each, batch 1, CPU):

* ``r50_coco133`` / ``r50_city19``: the R50 Hyp2Former recipe with random weights, COCO's 133
  classes and COCO H4, or Cityscapes' 19 and Cityscapes H4 (undecided masks: logits near 0);
* ``r50_coco133_decisive``: the same network with *decisive masks by construction*: after the
  forward, each query's mask logits are replaced by ``±8`` inside / outside one random ellipse
  (centre uniform, semi-axes 4–25 % of the side), smoothed by a 3 × 3 box at the masks'
  resolution (borders one cell wide, as a trained model's), and 20 % of the queries get a
  confident known class;
* ``zoo_mnv2``: the trained zoo model ``shapes_ow/hyp2former_mnv2`` on a mosaic of ``val_open``
  images at their own 128 px (4 × 8 of them make 512 × 1024), cut to the requested size (its
  own Q only).

Per (case, size, Q), medians of ``--reps`` runs on one forward's outputs: ``forward`` (backbone,
decoder, hyperbolic branch), ``post_closed`` / ``post_hierarchy`` (everything after the network,
closed mode / hierarchy mining with the config's K scope and K), ``post_other_scope`` (the other
``MINING.TOP_K_SCOPE``, same K), ``post_hierarchy_full`` (the cap, where the scope has one,
decided on every candidate's full-resolution mask), and the parts of ``post_hierarchy``, run by
the pipeline's public stages: ``distances`` (queries to proxies), ``scores`` (the mining's ``s``
and object consistency), ``selection`` (known and candidate selection, less ``scores``), ``cap``
(which candidates win a segment; ``segments`` scope only), ``merge`` (masks to output size, the
competition and the panoptic merge). Peak memory (of the forward, and of the closed and the
hierarchy post-processing): the largest resident-set growth above the stage's start (Linux
``VmHWM`` after resetting it through ``/proc/self/clear_refs``; memory the allocator reuses is
not counted).
Each series' growth with the pixel count is fitted as ``t ∝ pixels^e`` (least squares on logs)
and stated per megapixel at the largest size.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from benchmarks_common import help_first

CASES = {
    "r50_coco133": "configs/coco/hyp2former_R50_ow.yaml",
    "r50_city19": "configs/cityscapes/hyp2former_R50_h4.yaml",
    "r50_coco133_decisive": "configs/coco/hyp2former_R50_ow.yaml",
    "zoo_mnv2": "zoo://shapes_ow/hyp2former_mnv2",
}


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--sizes", default="256x256,512x512,512x1024,1024x1024,1024x2048")
    ap.add_argument("--queries", default="100,200")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--json", default="")
    ap.add_argument("--figure", default="")
    ap.add_argument("--plot-only", default="", metavar="JSON", help="draw --figure from a written --json, run nothing")
    return ap


help_first(parser)  # --help answers here, before the heavy imports below

import torch
import torch.nn.functional as F
from detectron2.modeling import build_model

REPO = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(REPO)]

import hyp2former
from benchmarks_common import register_coco133, write_json
from hyp2former.modeling.postprocess import ClosedWorld, competition, segment_cap

PARTS = ("distances", "scores", "selection", "cap", "merge")  # merge: the competition and the merge
OTHER_SCOPE = {"segments": "queries", "queries": "segments"}


# ------------------------------------------------------------------ memory
def _status(field: str) -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])  # kB
    return 0


@contextmanager
def peak_rss(out: list[float]):
    """Appends the peak resident-set growth (MiB) over the block."""
    try:
        Path("/proc/self/clear_refs").write_text("5")  # VmHWM := VmRSS
        ok = True
    except OSError:
        ok = False
    start = _status("VmRSS")
    yield
    out.append((_status("VmHWM") - start) / 1024 if ok else math.nan)


# ------------------------------------------------------------------ the other ways, forced
@contextmanager
def other_ways(cap_by_competition: bool = False, whole_masks: bool = False):
    """The stages' other ways to the same answer, forced as the tests force them: the cap left to
    the competition at output resolution on every candidate's mask (an unreachable size minimum
    of the low-resolution route), and the competition on whole upsampled masks (not by bands)."""
    saved = segment_cap.MIN_ELEMENTS, competition.plain_upsampling
    if cap_by_competition:
        segment_cap.MIN_ELEMENTS = math.inf
    if whole_masks:
        competition.plain_upsampling = lambda *a: False
    try:
        yield
    finally:
        segment_cap.MIN_ELEMENTS, competition.plain_upsampling = saved


# ------------------------------------------------------------------ the parts, stage by stage
def staged(model, inputs: list[dict], images, outputs: dict) -> tuple[dict, list]:
    """The post-processing of ``model.inference`` run by the pipeline's public stages, each timed
    (seconds per part, and the panoptic results). ``scores`` is the hook's scoring timed alone
    (one more call); ``selection`` the known selection and the mining stage less it."""
    pp = model.postprocess
    t = dict.fromkeys(PARTS, 0.0)
    t0 = time.perf_counter()
    distances = model.query_distances(outputs)
    t["distances"] = time.perf_counter() - t0
    hook = pp.mining.hook
    if distances is not None and hasattr(hook, "scores"):
        t0 = time.perf_counter()
        hook.scores(distances)
        t["scores"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    known, unknown = pp.select(outputs["pred_logits"], outputs["pred_masks"], distances)
    t["selection"] = time.perf_counter() - t0 - t["scores"]
    padded = tuple(images.tensor.shape[-2:])
    results = []
    for b, (inp, size) in enumerate(zip(inputs, images.image_sizes)):
        masks = pp.image_masks(outputs["pred_masks"][b], padded, tuple(size),
                               (inp.get("height", size[0]), inp.get("width", size[1])))
        known_b, unknown_b = known.image(b), None if unknown is None else unknown.image(b)
        if unknown_b is not None and unknown_b.max_segments is not None:
            t0 = time.perf_counter()
            unknown_b = pp.cap(masks, known_b, unknown_b)
            t["cap"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        results.append(pp.merge(pp.compete(masks, known_b, unknown_b)[0]))
        t["merge"] += time.perf_counter() - t0
    return t, results


# ------------------------------------------------------------------ models and inputs
def build(case: str, queries: int, hw: tuple[int, int]):
    h, w = hw
    opts = ["MODEL.DEVICE", "cpu", "MODEL.HYP2FORMER.MINING.MODE", "hierarchy", "INPUT.MIN_SIZE_TEST", str(min(h, w)),
            "INPUT.MAX_SIZE_TEST", str(max(h, w))]
    if case.startswith("r50"):
        opts += ["MODEL.WEIGHTS", "", "MODEL.MASK_FORMER.NUM_OBJECT_QUERIES", str(queries)]
        if "coco133" in case:
            opts += ["MODEL.SEM_SEG_HEAD.NUM_CLASSES", "133", "MODEL.HYP2FORMER.HIERARCHY", "coco_panoptic_h4.yaml",
                     "DATASETS.TRAIN", f"('{register_coco133()}',)", "DATASETS.TEST", "()",
                     "MODEL.HYP2FORMER.MINING.BETA", "4.0"]
        else:
            opts += ["DATASETS.TEST", "()"]
    cfg_file = CASES[case]
    cfg = hyp2former.load_config(cfg_file if cfg_file.startswith("zoo://") else str(REPO / cfg_file), opts)
    if "coco133" in case:
        from detectron2.data import MetadataCatalog

        MetadataCatalog.get(cfg.DATASETS.TRAIN[0]).set(unknown_contiguous_id=134)
    torch.manual_seed(0)
    model = build_model(cfg).eval()
    if cfg.MODEL.WEIGHTS:
        hyp2former.model_zoo.load_checkpoint(model, cfg.MODEL.WEIGHTS)
    return cfg, model


def image_of(case: str, cfg, hw: tuple[int, int]) -> dict:
    h, w = hw
    if case != "zoo_mnv2":
        g = torch.Generator().manual_seed(0)
        return {"image": torch.randint(0, 255, (3, h, w), dtype=torch.uint8, generator=g), "height": h, "width": w}
    from detectron2.data import DatasetCatalog

    recs = DatasetCatalog.get("shapes_ow_val_open")
    tiles = [native_image(r["file_name"], cfg.INPUT.FORMAT) for r in recs[:1]]
    side = tiles[0].shape[-1]  # the images at their own size (128 px), as the model was trained
    ny, nx = -(-h // side), -(-w // side)
    tiles = [native_image(recs[i % len(recs)]["file_name"], cfg.INPUT.FORMAT) for i in range(ny * nx)]
    mosaic = torch.cat([torch.cat(tiles[r * nx:(r + 1) * nx], 2) for r in range(ny)], 1)[:, :h, :w]
    return {"image": mosaic.contiguous(), "height": h, "width": w}


def native_image(path: str, fmt: str) -> torch.Tensor:
    """``[3, H, W]`` uint8 of an image file at its own size, in the config's channel order."""
    from detectron2.data.detection_utils import read_image

    return torch.as_tensor(read_image(path, format=fmt).copy()).permute(2, 0, 1).contiguous()


def decisive(outputs: dict, num_classes: int, seed: int = 0) -> dict:
    """The construction of the module docstring, in place of the network's masks and classes."""
    g = torch.Generator().manual_seed(seed)
    masks = outputs["pred_masks"]
    b, q, h, w = masks.shape
    yy = torch.arange(h, dtype=torch.float32)[:, None]
    xx = torch.arange(w, dtype=torch.float32)[None, :]
    cy, cx = torch.rand(q, generator=g) * h, torch.rand(q, generator=g) * w
    ry = (0.04 + 0.21 * torch.rand(q, generator=g)) * h
    rx = (0.04 + 0.21 * torch.rand(q, generator=g)) * w
    inside = ((yy[None] - cy[:, None, None]) / ry[:, None, None]) ** 2 \
        + ((xx[None] - cx[:, None, None]) / rx[:, None, None]) ** 2 <= 1
    logits = torch.where(inside, 8.0, -8.0)
    logits = F.avg_pool2d(logits[:, None], 3, 1, 1, count_include_pad=False)[:, 0]
    cls = torch.full((b, q, num_classes + 1), -4.0)
    cls[..., -1] = 2.0  # no-object by default
    known = torch.rand(q, generator=g) < 0.2
    labels = torch.randint(0, num_classes, (q,), generator=g)
    cls[0, known, labels[known]] = 8.0
    cls[0, known, -1] = -4.0
    out = dict(outputs)
    out["pred_masks"] = logits[None].expand(b, q, h, w).contiguous()
    out["pred_logits"] = cls
    return out


# ------------------------------------------------------------------ one case
def measure(case: str, queries: int, hw: tuple[int, int], reps: int) -> dict:
    cfg, model = build(case, queries, hw)
    image = image_of(case, cfg, hw)
    pp = model.postprocess
    hier, closed = pp.mining.hook, ClosedWorld()
    scope = hier.top_k_scope
    rec: dict = {"case": case, "queries": int(cfg.MODEL.MASK_FORMER.NUM_OBJECT_QUERIES), "size": f"{hw[0]}x{hw[1]}",
                 "pixels": hw[0] * hw[1], "classes": int(cfg.MODEL.SEM_SEG_HEAD.NUM_CLASSES),
                 "scope": scope, "top_k": hier.top_k, "other_scope": OTHER_SCOPE[scope]}
    times: dict[str, list[float]] = {k: [] for k in ("forward", "post_closed", "post_hierarchy", "post_other_scope",
                                                      "post_hierarchy_full", *PARTS)}
    mem: dict[str, list[float]] = {"forward": [], "post_closed": [], "post_hierarchy": []}
    with torch.no_grad():
        images = model.preprocess([image])
        for i in range(reps + 1):  # the first round warms up
            t0 = time.perf_counter()
            with peak_rss(mem["forward"]):
                outputs = model.network_outputs(images)
            t = {"forward": time.perf_counter() - t0}
            if case.endswith("decisive"):
                outputs = decisive(outputs, rec["classes"], seed=i)
            for name, hook, full, this_scope in (
                    ("post_closed", closed, False, scope), ("post_hierarchy", hier, False, scope),
                    ("post_other_scope", hier, False, OTHER_SCOPE[scope]), ("post_hierarchy_full", hier, True, scope)):
                pp.mining.hook = hook
                hier.top_k_scope = this_scope
                with other_ways(cap_by_competition=full):  # full: the cap on every candidate's full-resolution mask
                    t0 = time.perf_counter()
                    if name in mem:
                        with peak_rss(mem[name]):
                            model.inference([image], images, outputs)
                    else:
                        model.inference([image], images, outputs)
                    t[name] = time.perf_counter() - t0
            pp.mining.hook, hier.top_k_scope = hier, scope
            parts, _ = staged(model, [image], images, outputs)  # the shipped route's parts
            t.update(parts)
            if i > 0:
                for k, v in t.items():
                    times[k].append(v)
    rec["ms"] = {k: 1e3 * statistics.median(v) for k, v in times.items()}
    rec["peak_mib"] = {k: max(v[1:]) if len(v) > 1 else math.nan for k, v in mem.items()}
    rec["ratio_parts"] = (rec["ms"]["forward"] + rec["ms"]["post_hierarchy"]) / (
        rec["ms"]["forward"] + rec["ms"]["post_closed"])
    rec["ratio_parts_other_scope"] = (rec["ms"]["forward"] + rec["ms"]["post_other_scope"]) / (
        rec["ms"]["forward"] + rec["ms"]["post_closed"])
    return rec


def growth(rows: list[dict], key: str) -> tuple[float, float]:
    """``(e, ms per megapixel at the largest size)`` of ``t ∝ pixels^e`` over ``rows``."""
    pts = [(math.log(r["pixels"]), math.log(max(r["ms"][key], 1e-6))) for r in rows]
    if len(pts) < 2:
        return math.nan, math.nan
    mx = statistics.fmean(x for x, _ in pts)
    my = statistics.fmean(y for _, y in pts)
    e = sum((x - mx) * (y - my) for x, y in pts) / sum((x - mx) ** 2 for x, _ in pts)
    last = max(rows, key=lambda r: r["pixels"])
    return e, last["ms"][key] / (last["pixels"] / 1e6)


def plot(rows: list[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series = sorted({(r["case"], r["queries"]) for r in rows})
    ncols = min(4, len(series))
    nrows = -(-len(series) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.6 * nrows), dpi=100, squeeze=False)
    for ax in axes.flat[len(series):]:
        ax.axis("off")
    for ax, (case, q) in zip(axes.flat, series):
        sub = sorted((r for r in rows if r["case"] == case and r["queries"] == q), key=lambda r: r["pixels"])
        px = [r["pixels"] / 1e6 for r in sub]
        for key, style in (("forward", "-o"), ("post_closed", "-s"), ("post_hierarchy", "-^"),
                           ("post_other_scope", "-.^"), ("post_hierarchy_full", "--^"), ("cap", ":x"),
                           ("distances", ":.")):
            ax.loglog(px, [max(r["ms"][key], 1e-3) for r in sub], style, label=key, ms=4)
        ax.set_title(f"{case}, Q = {q}", fontsize=9)
        ax.set_xlabel("megapixels")
        ax.set_ylabel("ms (median)")
        ax.grid(alpha=0.3, which="both")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def main() -> int:
    args = parser().parse_args()
    if args.plot_only:
        import json

        plot(json.loads(Path(args.plot_only).read_text())["rows"], args.figure)
        return 0
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    plan = [(c, q, hw) for c in args.cases.split(",") for q in ([100] if c == "zoo_mnv2" else
                                                                 [int(v) for v in args.queries.split(",")])
            for hw in sizes]
    rows, start = [], time.perf_counter()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; {len(plan)} cases, {args.reps} reps each",
          flush=True)
    for i, (case, q, hw) in enumerate(plan, 1):
        r = measure(case, q, hw, args.reps)
        rows.append(r)
        el = time.perf_counter() - start
        ms = r["ms"]
        print(f"[{i}/{len(plan)}] {case} Q={r['queries']} {r['size']}: forward {ms['forward']:.0f} ms, post closed "
              f"{ms['post_closed']:.1f}, hierarchy ({r['scope']}, K {r['top_k']}) {ms['post_hierarchy']:.1f}, "
              f"{r['other_scope']} {ms['post_other_scope']:.1f}, full-res cap {ms['post_hierarchy_full']:.1f}; "
              f"ratio_parts {r['ratio_parts']:.3f} ({r['other_scope']} {r['ratio_parts_other_scope']:.3f}) "
              f"({el:.0f} s, ETA {el / i * (len(plan) - i):.0f} s)", flush=True)
    print(f"\n{'case':<22} {'Q':>4} {'size':>10} {'fwd ms':>8} {'closed':>8} {'hier':>8} {'other':>8} {'full cap':>8} "
          + " ".join(f"{p:>9}" for p in PARTS) + f" {'ratio':>6} {'other':>6} {'fwd MiB':>8} {'closed MiB':>10} "
          f"{'hier MiB':>8}")
    for r in rows:
        ms, mib = r["ms"], r["peak_mib"]
        print(f"{r['case']:<22} {r['queries']:>4} {r['size']:>10} {ms['forward']:>8.0f} {ms['post_closed']:>8.1f} "
              f"{ms['post_hierarchy']:>8.1f} {ms['post_other_scope']:>8.1f} {ms['post_hierarchy_full']:>8.1f} "
              + " ".join(f"{ms[p]:>9.2f}" for p in PARTS)
              + f" {r['ratio_parts']:>6.3f} {r['ratio_parts_other_scope']:>6.3f} {mib['forward']:>8.0f} "
              f"{mib['post_closed']:>10.0f} {mib['post_hierarchy']:>8.0f}")
    fits = []
    print("\ngrowth with the pixel count (t ∝ pixels^e; ms per megapixel at the largest size)")
    for case, q in sorted({(r["case"], r["queries"]) for r in rows}):
        sub = [r for r in rows if r["case"] == case and r["queries"] == q]
        fit = {"case": case, "queries": q}
        for key in ("forward", "post_closed", "post_hierarchy", "post_other_scope", "post_hierarchy_full", *PARTS):
            fit[key] = dict(zip(("exponent", "ms_per_mpx"), growth(sub, key)))
        fits.append(fit)
        print(f"{case:<22} Q={q:<4} " + ", ".join(
            f"{k} e={fit[k]['exponent']:.2f} ({fit[k]['ms_per_mpx']:.1f} ms/Mpx)"
            for k in ("forward", "post_closed", "post_hierarchy", "cap", "merge")))
    write_json(args.json, {"reps": args.reps, "rows": rows, "growth": fits})
    if args.figure:
        plot(rows, args.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
