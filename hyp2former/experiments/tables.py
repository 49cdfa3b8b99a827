"""The paper tables written as markdown (``docs/paper_tables/tables.md``)."""

from __future__ import annotations

from .protocol import format_interval, format_mean_sd
from .tuning import THRESHOLD_GRID, TOP_K_GRID

__all__ = ["markdown_tables"]


def _cell(summary: dict, intervals: dict | None, key: str, digits: int = 1) -> str:
    """A table cell: the one seed's value and its interval, or mean ± sd over the seeds."""
    if intervals:
        return format_interval(summary[key]["mean"], intervals.get(key), digits)
    return format_mean_sd(summary[key], digits)


def markdown_tables(result: dict, command: str) -> str:
    """``tables.md`` of the paper tables' ``result`` (:func:`evaluate_and_tabulate` in
    ``tools/paper_tables.py``): per table, mean ± sd over the finished seeds, per-seed values and
    the unknown recall per held-out class; ``command`` is the command that made it."""
    fmt = format_mean_sd

    lines = ["# The paper's ablations on shapes_ow v2", "",
             f"Made by `{command}`{' (`make paper-tables`)' if command.endswith('paper_tables.py') else ''}; "
             "every number is mean ± sd over the seeds "
             "listed (sample sd; a row with one seed shows its value alone), per-seed values below each "
             "table. Unknown metrics: "
             "`val_open` (300 images); known PQ: `val_closed` (200 images) with the row's mining mode, "
             "and on `val_open` (PQ_known open); ΔPQ = closed-world − open-world known PQ on `val_closed`. "
             "AUROC of s: true unknowns vs the other object-consistent candidates (— without a "
             "hyperbolic branch). FU: false unknowns (unmatched `unknown` segments) lying mostly on "
             "stuff / on clutter stuff / on known things, summed over `val_open`. Claimed: ground-truth unknowns "
             "of `val_open` that a predicted *known* segment matches (IoU > 0.5), i.e. that the known side took "
             "before the mining could. Mining settings: the "
             "config's (β = 1, a = (2, 4, 2), w = (2, 3, 3, 0.5), K = ceil(Q/10) = 2 counting segments), "
             "except in rows marked *K tuned*: there K is chosen per run from "
             f"{{{', '.join(map(str, TOP_K_GRID))}}} by the highest unknown PQ on `val_open_tune` (ties: the "
             "smaller K; each run's choice and trials are in its `metrics.json`). Object-mask threshold "
             "(the known queries' score threshold; Mask2Former's 0.8): chosen per run from "
             f"{{{', '.join(map(str, THRESHOLD_GRID))}}} by the highest known PQ on `val_open_tune` in closed "
             "mode (ties: the higher) and used in every row but those marked *open-world threshold*, where it "
             "is chosen from the same grid by the highest mean of known PQ and unknown PQ of the row's own mining "
             "mode on `val_open_tune` (ties: the higher). Rows marked *extension* are not the paper's method: "
             "an opt-in addition (`MODEL.HYP2FORMER.MINING.MASK_QUALITY` / `KNOWN_REJECTION`, off by default) "
             "whose setting is chosen on `val_open_tune` by the highest mean of known and unknown PQ, the "
             "extension off being one of the trials. Nothing was chosen on `val_open` or `val_closed`. "
             "[low, high] after a one-seed value: its 95 % percentile bootstrap interval over the split's images "
             "(1,000 resamples; ΔPQ's paired), where the evaluation kept per-image statistics.", ""]
    for t in result["tables"].values():
        lines += [f"## {t['title']}", ""] + ([t["note"], ""] if t.get("note") else []) + [
                  "| row | seeds | PQ_unk | PQ_unk within | PQ_unk outside | SQ_unk | RQ_unk | PQ_known | "
                  "PQ_known open | ΔPQ | AUROC s | FU stuff / clutter / things | claimed |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in t["rows"]:
            s = r["summary"]
            if not s["seeds"]:
                lines.append(f"| {r['label']} | 0 of {r['planned_seeds']} | " + " | ".join(["not run yet"] * 11) + " |")
                continue
            fu = " / ".join(f"{s[k]['mean']:.0f}" for k in ("false_unknown_stuff", "false_unknown_clutter",
                                                            "false_unknown_known_thing"))
            # one seed with per-image statistics: its bootstrap interval over images; else mean ± sd
            iv = next(iter(r.get("intervals", {}).values()), None) if len(s["seeds"]) == 1 else None

            cells = [_cell(s, iv, k) for k in ("PQ_unk", "PQ_unk_within", "PQ_unk_outside", "SQ_unk", "RQ_unk",
                                       "PQ_known", "PQ_known_open")]
            claimed = s.get("claimed_unknowns", {"mean": None})["mean"]
            cells += [_cell(s, iv, "delta_PQ", 2), fmt(s["AUROC_s"]), fu,
                      "—" if claimed is None or claimed != claimed else f"{claimed:.0f}"]
            lines.append(f"| {r['label']} | {len(s['seeds'])} of {r['planned_seeds']} | " + " | ".join(cells) + " |")
        lines += ["", "Per seed (PQ_unk / PQ_known / AUROC s):", ""]
        for r in t["rows"]:
            s = r["summary"]
            per = ", ".join(
                f"s{seed}: {s['PQ_unk']['per_seed'][seed]:.1f} / {s['PQ_known']['per_seed'][seed]:.1f} / "
                + ("—" if s["AUROC_s"]["per_seed"][seed] != s["AUROC_s"]["per_seed"][seed]
                   else f"{s['AUROC_s']['per_seed'][seed]:.1f}") for seed in s["seeds"])
            ts = r.get("object_threshold")
            protocol = "open-world threshold" if r.get("threshold") == "open_world" else "object threshold"
            t_note = f" ({protocol}: {', '.join(f's{a}: {b:g}' for a, b in sorted(ts.items()))})" if ts else ""
            ext = r.get("extension_setting")
            if ext:
                t_note += " (extension setting chosen on val_open_tune: " + ", ".join(
                    f"s{a}: " + (", ".join(f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}" for k, v in b.items())
                                 or "off") for a, b in sorted(ext.items())) + ")"
            ks = r.get("chosen_top_k")
            k_note = f" (K chosen on val_open_tune: {', '.join(f's{a}: {b}' for a, b in sorted(ks.items()))})" \
                if ks else ""
            lines.append(f"* {r['label']}: {per or 'no finished seed'}{t_note}{k_note}")
        recall_classes = sorted({c for r in t["rows"] for c in r["summary"]["unknown_recall"]})
        if recall_classes:
            lines += ["", "Unknown recall per held-out class (%, mean over seeds):", "",
                      "| row | " + " | ".join(recall_classes) + " |", "|---" * (len(recall_classes) + 1) + "|"]
            for r in t["rows"]:
                rec = r["summary"]["unknown_recall"]
                lines.append(f"| {r['label']} | " + " | ".join(
                    f"{rec[c]['mean']:.1f}" if c in rec else "—" for c in recall_classes) + " |")
        lines.append("")
    return "\n".join(lines)
