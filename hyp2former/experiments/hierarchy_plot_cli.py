"""Hyperbolic distances between one segment's embedding and every proxy (paper Figure 5).

    python tools/plot_hierarchy_distances.py --config-file zoo://shapes_ow/hyp2former_mnv2 \
        --input IMG --output OUT.png [--segment ID] [--opts KEY VALUE ...]

Runs the model on IMG, picks a segment (``--segment``: an id from ``tools/demo.py``'s JSON;
default: the first ``unknown`` segment, else the largest thing), and draws the class
hierarchy with each node coloured by its distance to that segment's query embedding (nearer =
brighter) and the nearest node of each level ringed in yellow. A panel shows the image
with the segment outlined, beside the tree.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from hyp2former_data.hierarchy import HierarchyTree
from hyp2former_eval.command import command_parser, run_command
from hyp2former_eval.user_errors import CommandError


def pick_segment(segments: list[dict], unknown_id: int | None, wanted: int | None) -> dict:
    if wanted is not None:
        for s in segments:
            if s["id"] == wanted:
                return s
        raise KeyError(f"--segment {wanted}: the prediction has segments {[s['id'] for s in segments]}")
    unknown = [s for s in segments if s["category_id"] == unknown_id]
    if unknown:
        return unknown[0]
    things = sorted((s for s in segments if s["isthing"]), key=lambda s: -s["area"])
    if things:
        return things[0]
    if not segments:
        raise ValueError("the model predicted no segment on this image")
    return max(segments, key=lambda s: s["area"])


def plot(hierarchy: HierarchyTree, dist: np.ndarray, title: str, image: np.ndarray, mask: np.ndarray,
         out: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hyp2former_data.hierarchy_tools import tree_layout

    pos = tree_layout(hierarchy)
    width = max(8, 0.55 * hierarchy.num_classes + 4)
    fig, (ax_img, ax) = plt.subplots(1, 2, figsize=(width + 3, 5.5), gridspec_kw={"width_ratios": [1, 4]})
    for i, p in enumerate(hierarchy.parent):
        if p >= 0:
            (x0, y0), (x1, y1) = pos[i], pos[p]
            ax.plot([x0, x1], [y0, y1], color="0.7", lw=1, zorder=1)
    order = sorted(pos)
    xs = [pos[i][0] for i in order]
    ys = [pos[i][1] for i in order]
    d = dist[order]
    sc = ax.scatter(xs, ys, c=d, cmap="viridis_r", s=260, zorder=2, edgecolors="k", linewidths=0.5)
    nearest = {}
    for lvl in range(hierarchy.depth - 1):  # the root level has one node
        idx = [i for i in order if int(hierarchy.level[i]) == lvl]
        best = min(idx, key=lambda i: dist[i])
        nearest[lvl] = hierarchy.names[best]
        ax.scatter([pos[best][0]], [pos[best][1]], s=520, facecolors="none", edgecolors="gold", linewidths=3,
                   zorder=3)
    for i in order:
        x, y = pos[i]
        ax.annotate(f"{hierarchy.names[i]}\n{dist[i]:.2f}", (x, y), textcoords="offset points",
                    xytext=(0, -22 if y == 0 else 14), ha="center", fontsize=7,
                    rotation=60 if y == 0 else 0, va="top" if y == 0 else "bottom")
    ax.set_yticks(range(hierarchy.depth))
    ax.set_yticklabels([f"level {lvl}" for lvl in range(hierarchy.depth)])
    ax.set_xticks([])
    ax.set_ylim(-1.3, hierarchy.depth - 0.4)
    ax.set_title(title)
    fig.colorbar(sc, ax=ax, label="hyperbolic distance to the segment's embedding")
    ax_img.imshow(image)
    ax_img.contour(mask, levels=[0.5], colors="red", linewidths=1.5)
    ax_img.axis("off")
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return nearest


def parser() -> argparse.ArgumentParser:
    ap = command_parser("python tools/plot_hierarchy_distances.py", __doc__)
    ap.add_argument("--config-file", required=True)
    ap.add_argument("--input", required=True)
    ap.add_argument("--output", required=True)
    ap.add_argument("--segment", type=int, default=None)
    ap.add_argument("--opts", nargs=argparse.REMAINDER, default=[])
    return ap


def _main(args: argparse.Namespace) -> int:
    from ..data.dataset_mappers.dataset_mapper import read_image_checked
    from ..model_zoo import load_config
    from ..predictor import Predictor

    cfg = load_config(args.config_file, args.opts)
    predictor = Predictor(cfg)
    if predictor.model.hyperbolic is None:
        raise CommandError("this model has no hyperbolic branch (MODEL.HYP2FORMER.HYPERBOLIC_ON is off)")
    image = read_image_checked(args.input, cfg.INPUT.FORMAT)
    rgb = image[..., ::-1] if cfg.INPUT.FORMAT == "BGR" else image
    summary = draw_segment_distances(predictor(image), predictor.model.hyperbolic.hierarchy.tree, predictor.metadata,
                                     rgb, Path(args.input).name, Path(args.output), args.segment)
    print(json.dumps(summary))
    return 0


def draw_segment_distances(prediction: dict, hierarchy: HierarchyTree, meta, rgb: np.ndarray, name: str,
                           output: Path, segment: int | None = None) -> dict:
    """The figure for one image's ``prediction`` (a predictor's output, with ``proxy_distances
    [Q, P]``): the segment ``segment`` (default: :func:`pick_segment`'s) and its distances to
    every node of the model's ``hierarchy`` (``Hierarchy.tree``), beside the image ``rgb [H, W, 3]``
    (titled ``name``), written to ``output``. Returns ``{"segment", "class", "nearest_per_level", "output"}``."""
    _, segments = prediction["panoptic_seg"]
    seg = pick_segment(segments, getattr(meta, "unknown_contiguous_id", None), segment)
    dist = prediction["proxy_distances"][seg["query"]].cpu().numpy()
    pan = prediction["panoptic_seg"][0].cpu().numpy()
    label = meta.stuff_classes[seg["category_id"]]
    title = f"{name}: segment {seg['id']} ({label}, score {seg['score']:.2f})"
    nearest = plot(hierarchy, dist, title, rgb, pan == seg["id"], output)
    return {"segment": seg["id"], "class": label, "nearest_per_level": nearest, "output": str(output)}


def main(argv: list[str] | None = None) -> int:
    """``python tools/plot_hierarchy_distances.py``: the exit status (bad input: one ``error:`` line, status 2)."""
    return run_command(parser(), _main, argv)
