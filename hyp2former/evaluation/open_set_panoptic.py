"""Open-set panoptic evaluator: the :class:`hyp2former_eval.open_set.OpenSetAccumulator` report inside
a detectron2 run, plus the ranking diagnostics of unknown mining.

Chosen through metadata (``evaluator_type``), see ``build.py``. GT is read from the dataset's
``panoptic_json`` / ``panoptic_root`` metadata; predictions are the model's ``panoptic_seg``
(contiguous ids, converted to dataset ids here, ``unknown`` included). Numbers equal
panopticapi's ``pq_compute`` on the same data (``pq.py``), computed in memory, and a split
without any category of a group reports zeros for it instead of dividing by zero.

Results (percent), in detectron2's ``{"panoptic_seg": {...}}``: ``PQ``/``SQ``/``RQ`` (all known),
``*_th`` (known things), ``*_st`` (known stuff), ``*_unk``, ``*_unk_within``,
``*_unk_outside``, ``*_all`` and ``*_things`` (panopticapi's All / Things, ``unknown``
included), ``unknown_recall/<held-out class>``, ``false_unknown/<place>`` (counts),
``claimed_unknowns`` (GT unknowns that a predicted known segment matches at IoU > 0.5: the known
side took them) out of ``claimed_unknowns/total`` and, when the model returns
``mining_candidates`` (``MODEL.HYP2FORMER.MINING.DIAGNOSTICS``):

* ``AUROC_s`` (and ``_within`` / ``_outside``): AUROC of the mining score ``s`` for true
  unknowns (a candidate query whose mask has IoU > 0.5 with a GT ``unknown`` segment) against
  the other object-consistent candidates; threshold-free, from the same pass;
* ``candidates/*``: how many candidates there were, how many were object-consistent, how many
  lay mostly on stuff and how many of those object consistency rejected.

On a split with ground-truth unknowns, SegmentMeIfYouCan's metrics beside PQ
(:mod:`hyp2former_eval.anomaly`, with the PQ intervals' resamples): ``anomaly/segments/*`` (the
predicted ``unknown`` segments as components: ``sIoU``, ``PPV``, ``mean_F1``, ``F1_25`` / ``_50`` /
``_75``) always, and, when the model returns ``anomaly_map`` (``MODEL.HYP2FORMER.MINING.ANOMALY_MAP``),
``anomaly/pixel/*`` (``AUPRC``, ``FPR95``, ``AUROC``, ``best_F1``, ``threshold``) and
``anomaly/map/*`` (the map's components at the best pixel-F1 threshold). The size filters are
the metadata's ``anomaly_rules`` (default the obstacle track's, 50 / 10 pixels).
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections import OrderedDict
from pathlib import Path

import numpy as np
from detectron2.data import MetadataCatalog
from detectron2.evaluation import DatasetEvaluator
from detectron2.utils import comm

from hyp2former_eval import jsonio
from hyp2former_eval.anomaly import RULES, AnomalyAccumulator, format_anomaly_table
from hyp2former_eval.bootstrap import Bootstrap, interval_report
from hyp2former_eval.files import read_id_png
from hyp2former_eval.open_set import OpenSetAccumulator, OpenSetSpec, auroc, mask_overlaps
from hyp2former_eval.table import EOPSN_ROWS, MODEL_ROWS, format_table, select_rows
from hyp2former_runtime.predictions import PredictionWriter

from .export import contiguous_to_dataset
from .progress import INFERENCE_LOGGER

__all__ = ["OpenSetPanopticEvaluator", "delta_pq", "eopsn_table", "spec_from_metadata"]

logger = logging.getLogger(__name__)
WARMUP_NOTE = 5  # images after which the evaluator reports once, before detectron2's lines begin

# Flat report name -> detectron2 result key (the keys earlier versions reported keep their names).
_RESULT_KEYS = {"known": "", "known_th": "_th", "known_st": "_st", "unk": "_unk", "unk_within": "_unk_within",
                "unk_outside": "_unk_outside", "all": "_all", "things": "_things"}


def spec_from_metadata(meta) -> OpenSetSpec:
    """The :class:`OpenSetSpec` of a registered panoptic dataset (dataset ids)."""
    things = frozenset(meta.thing_dataset_id_to_contiguous_id)
    stuff = frozenset(meta.stuff_dataset_id_to_contiguous_id) - things
    contig_names = list(meta.stuff_classes)
    names = {d: contig_names[c] for d, c in {**meta.stuff_dataset_id_to_contiguous_id,
                                               **meta.thing_dataset_id_to_contiguous_id}.items()}
    unknown = getattr(meta, "unknown_dataset_id", None)
    if unknown is not None:
        names[unknown] = "unknown"
    held = {int(k): v for k, v in (getattr(meta, "held_out_classes", {}) or {}).items()}
    kinds = {int(k): v for k, v in (getattr(meta, "held_out_kinds", {}) or {}).items()}
    clutter = frozenset(int(i) for i in (getattr(meta, "clutter_dataset_ids", []) or []))
    return OpenSetSpec(things, stuff, unknown, names, held, kinds, clutter)


class OpenSetPanopticEvaluator(DatasetEvaluator):
    """Evaluate ``panoptic_seg`` predictions of one dataset.

    Args:
        dataset_name: a registered dataset with panoptic metadata.
        output_dir: where ``open_set_pq.json`` (the full report) goes (``None``: nowhere).
        mining_mode: the model's ``MODEL.HYP2FORMER.MINING.MODE``; ``"closed"`` predicts no
            unknowns, so the printed table leaves the unknown rows out and says so (the results
            keep every key).
        bootstrap: resamples of the images for percentile intervals of every total (0: none;
            ``TEST.BOOTSTRAP.RESAMPLES``): results gain ``<key>/ci_low`` and ``<key>/ci_high``,
            the report ``intervals``, the printed table an interval column.
        bootstrap_seed / ci: the resampling's seed and the intervals' coverage.
        predictions_dir: also write the predictions there in the COCO panoptic format
            (``panoptic/<stem>.png`` + ``predictions.json``, dataset ids; ``TEST.PREDICTIONS_DIR``):
            the input of ``python -m hyp2former_eval`` and of ``tools/results_page.py``.
    """

    def __init__(self, dataset_name: str, output_dir: str | None = None, mining_mode: str | None = None,
                 bootstrap: int = 0, bootstrap_seed: int = 0, ci: float = 0.95,
                 predictions_dir: str | None = None) -> None:
        meta = MetadataCatalog.get(dataset_name)
        self.predictions_dir = predictions_dir or None
        self.dataset_name = dataset_name
        self.mining_mode = mining_mode
        self.bootstrap, self.bootstrap_seed, self.ci = int(bootstrap), int(bootstrap_seed), float(ci)
        self.output_dir = output_dir
        self.spec = spec_from_metadata(meta)
        self._contig_to_dataset = contiguous_to_dataset(meta)
        self._panoptic_root = Path(meta.panoptic_root)
        self._json = meta.panoptic_json
        with open(meta.panoptic_json) as f:
            gt = json.load(f)
        self._gt = {a["image_id"]: a for a in gt["annotations"]}
        self._categories = self.spec.categories
        rules = getattr(meta, "anomaly_rules", "SegEval-ObstacleTrack")
        if rules not in RULES:
            raise ValueError(f"{dataset_name}: metadata anomaly_rules {rules!r} is not one of {sorted(RULES)}")
        self._anomaly_rules = RULES[rules]
        # A named ground-truth protocol (Lost&Found's): registered and written ones must agree.
        self.protocol = getattr(meta, "gt_protocol", None)
        written = (gt.get("info") or {}).get("protocol")
        if written is not None and (self.protocol is None or not self.protocol.endswith(written)):
            raise ValueError(f"{dataset_name}: {meta.panoptic_json} was written for protocol {written!r}, "
                             f"the dataset is registered as {self.protocol!r}")
        self.reset()

    def reset(self) -> None:
        self.last_report: dict | None = None  # the full report of the last evaluate() (main process)
        self.last_anomaly: AnomalyAccumulator | None = None  # its anomaly metrics' frames, where reported
        self._acc = self._accumulator()
        self._writer = (PredictionWriter(self.predictions_dir, self._contig_to_dataset)
                        if self.predictions_dir else None)
        self._started = time.perf_counter()
        self._candidates: list[tuple[float, bool, str | None, bool, bool]] = []  # s, true, kind, consistent, on stuff

    def _accumulator(self) -> OpenSetAccumulator:
        return OpenSetAccumulator(self.spec, AnomalyAccumulator(self._anomaly_rules))

    def process(self, inputs: list[dict], outputs: list[dict]) -> None:
        for inp, out in zip(inputs, outputs):
            pan, infos = out["panoptic_seg"]
            pred_ids = pan.cpu().numpy()
            pred_segments = []
            for s in infos:
                cid = s["category_id"]
                if cid not in self._contig_to_dataset:
                    raise KeyError(f"{self.dataset_name}: predicted contiguous category {cid} has no dataset id")
                pred_segments.append({"id": s["id"], "category_id": self._contig_to_dataset[cid]})
            ann = self._gt[inp["image_id"]]
            gt_png = self._panoptic_root / ann["file_name"]
            gt_ids = read_id_png(gt_png)
            where = f"{self.dataset_name}: {self._json}: image {inp['image_id']} ({inp.get('file_name', '?')})"
            if self._writer is not None:
                self._writer.add(inp["image_id"], inp.get("file_name", ann["file_name"]), pred_ids, infos)
            amap = out.get("anomaly_map")
            self._acc.add(gt_ids, ann["segments_info"], pred_ids, pred_segments, image_id=inp["image_id"], gt_check={
                "png": str(gt_png), "where": where, "size": pred_ids.shape,
                "size_of": "the prediction (made at the image's size in the JSON) is",
                "fix": "make the PNG, the image and the JSON's images entry agree", "categories": self._categories},
                anomaly_map=None if amap is None else amap.float().cpu().numpy())
            if self._acc.images == WARMUP_NOTE:
                # detectron2's own progress lines start after its warm-up (about 11 images); one
                # line here keeps a slow machine from going quiet for longer than that.
                logging.getLogger(INFERENCE_LOGGER).info(
                    "Warm-up: %d of %d images in %.1f s", WARMUP_NOTE, len(self._gt),
                    time.perf_counter() - self._started)
            if "mining_candidates" in out:
                self._process_candidates(gt_ids, ann["segments_info"], out["mining_candidates"])

    def _process_candidates(self, gt_ids: np.ndarray, gt_segments: list[dict], cand: dict) -> None:
        """Label each candidate query: true unknown (IoU > 0.5 with a GT unknown), its kind,
        object-consistent or not, lying mostly (> 50 %) on GT stuff or not."""
        masks = cand["masks"].cpu().numpy()  # [N, H, W] bool
        if masks.shape[0] == 0:
            return
        s = cand["s"].cpu().numpy() if cand.get("s") is not None else np.full(masks.shape[0], np.nan)
        consistent = (cand["consistent"].cpu().numpy() if cand.get("consistent") is not None
                      else np.ones(masks.shape[0], bool))
        inter, iou, area = mask_overlaps(masks, gt_ids, gt_segments)  # [S, N]
        true = np.zeros(masks.shape[0], bool)
        kind = [None] * masks.shape[0]
        stuff_px = np.zeros(masks.shape[0], np.float32)
        for j, seg in enumerate(gt_segments):
            if seg["category_id"] in self.spec.stuff:
                stuff_px += inter[j]
            if seg["category_id"] != self.spec.unknown or seg.get("iscrowd", 0):
                continue
            hit = iou[j] > 0.5
            for i in np.nonzero(hit & ~true)[0]:
                kind[i] = seg.get("unknown_kind", self.spec.held_out_kinds.get(seg.get("original_category_id")))
            true |= hit
        on_stuff = stuff_px > 0.5 * np.maximum(area, 1)
        for i in range(masks.shape[0]):
            if area[i] == 0:
                continue
            self._candidates.append((float(s[i]), bool(true[i]), kind[i], bool(consistent[i]), bool(on_stuff[i])))

    def _candidate_results(self, cands: list[tuple]) -> dict[str, float]:
        if not cands:
            return {}
        res: dict[str, float] = {
            "candidates/total": len(cands),
            "candidates/object_consistent": sum(c[3] for c in cands),
            "candidates/true_unknown": sum(c[1] for c in cands),
            "candidates/true_unknown_consistent": sum(c[1] and c[3] for c in cands),
            "candidates/on_stuff": sum(c[4] for c in cands),
            "candidates/on_stuff_rejected": sum(c[4] and not c[3] for c in cands),
        }
        cons = [c for c in cands if c[3] and not math.isnan(c[0])]
        if cons and self.spec.unknown is not None:
            res["AUROC_s"] = 100 * auroc([c[0] for c in cons], [c[1] for c in cons])
            for k in ("within", "outside"):
                sub = [c for c in cons if not c[1] or c[2] == k]
                res[f"AUROC_s_{k}"] = 100 * auroc([c[0] for c in sub], [c[1] for c in sub])
        return res

    def evaluate(self) -> OrderedDict:
        comm.synchronize()
        accs = comm.gather(self._acc, dst=0)
        cands = comm.gather(self._candidates, dst=0)
        written = comm.gather(self._writer.annotations if self._writer is not None else [], dst=0)
        if not comm.is_main_process():
            return OrderedDict()
        if self._writer is not None:  # every process wrote its PNGs; the main one writes the JSON
            self._writer.annotations = [a for part in written for a in part]
            self._writer.write()
        total = self._accumulator()
        for a in accs:
            total += a
        boot = Bootstrap(self.bootstrap, self.bootstrap_seed, self.ci) if self.bootstrap else None
        report = interval_report(total, boot)
        pct = report["percent"]
        res: dict[str, float] = {}
        for flat, key in _RESULT_KEYS.items():
            if flat.startswith("unk") and self.spec.unknown is None:
                continue
            for m in ("PQ", "SQ", "RQ"):
                res[f"{m}{key}"] = pct[f"{m}_{flat}"]
                v = report.get("intervals", {}).get("percent", {}).get(f"{m}_{flat}")
                if v is not None:
                    res[f"{m}{key}/ci_low"], res[f"{m}{key}/ci_high"] = v["low"], v["high"]
        if self.spec.unknown is not None:
            for name, r in report["unknown_recall"].items():
                res[f"unknown_recall/{name}"] = r["recall_percent"]
            for place, n in report["false_unknowns"].items():
                res[f"false_unknown/{place}"] = n
            res["claimed_unknowns"] = report["claimed_unknowns"]["claimed"]
            res["claimed_unknowns/total"] = report["claimed_unknowns"]["total"]
        if "anomaly" in report:
            for k, v in report["anomaly"]["values"].items():
                res[f"anomaly/{k}"] = v
                iv = report["anomaly"].get("intervals", {}).get(k)
                if iv is not None:
                    res[f"anomaly/{k}/ci_low"], res[f"anomaly/{k}/ci_high"] = iv["low"], iv["high"]
        diag = self._candidate_results([c for part in cands for c in part])
        res.update(diag)
        report["mining_diagnostics"] = diag
        report["gt_protocol"] = self.protocol
        self.last_report = report
        self.last_anomaly = total.anomaly if "anomaly" in report else None
        self._log(res, report)
        if self.output_dir:
            Path(self.output_dir).mkdir(parents=True, exist_ok=True)
            (Path(self.output_dir) / "open_set_pq.json").write_text(jsonio.dumps(report, indent=2))
        return OrderedDict({"panoptic_seg": res})

    def _log(self, res: dict, report: dict) -> None:
        closed = self.mining_mode == "closed"
        # a split without ground-truth unknowns (val_closed) measures no unknown PQ: its 0 would read as a result
        no_gt_unknowns = self.spec.unknown is not None and not report["claimed_unknowns"].get("total", 0)
        # closed mode predicts no unknowns; the kinds exist only where the dataset has them
        rows = select_rows(MODEL_ROWS, report["percent"], unknown=not (closed or no_gt_unknowns),
                           kinds=bool(self.spec.held_out_kinds))
        table = format_table(report["percent"], rows, report.get("intervals"), style="pipe", digits=3,
                             interval_metrics=("PQ",))
        protocol = f", protocol {self.protocol}" if self.protocol else ""
        boot = (f"; intervals: percentile bootstrap, {self.bootstrap} resamples of the images, seed "
                f"{self.bootstrap_seed}") if self.bootstrap else ""
        logger.info("Open-set panoptic evaluation on %s (%d images%s%s):\n%s", self.dataset_name,
                    self._acc.images, protocol, boot, table)
        if no_gt_unknowns and not closed:
            logger.info("%s has no ground-truth unknowns: unknown PQ is not reported on it (its false unknowns "
                        "are, in false_unknown/*); the split with unknowns measures it", self.dataset_name)
        if closed and self.spec.unknown is not None:
            logger.info("closed mode: no unknowns predicted (MODEL.HYP2FORMER.MINING.MODE closed), so unknown PQ "
                        "is not reported; MODEL.HYP2FORMER.MINING.MODE hierarchy evaluates open-world")
        if self.protocol and self.protocol.startswith("EOPSN") and "PQ_unk" in res and not closed:
            logger.info("As EOPSN reports it (%s):\n%s", self.protocol, eopsn_table(res))
        anomaly = report.get("anomaly")
        if anomaly and not closed:
            r = anomaly["rules"]
            logger.info("SegmentMeIfYouCan's metrics on %s (%s: predicted components under %d, ground-truth ones "
                        "under %d pixels left out%s):\n%s", self.dataset_name, r["name"], r["min_pred"], r["min_gt"],
                        "" if "pixel/AUPRC" in anomaly["values"] else
                        "; no anomaly map: MODEL.HYP2FORMER.MINING.ANOMALY_MAP adds the pixel metrics",
                        format_anomaly_table(anomaly["values"], anomaly.get("intervals")))
        rec = {k: v for k, v in res.items() if k.startswith("unknown_recall/")}
        if rec:
            logger.info("Unknown recall per held-out class: %s",
                        ", ".join(f"{k.split('/', 1)[1]} {v:.1f}" for k, v in rec.items()))


def eopsn_table(res: dict) -> str:
    """The three-way PQ (known things / unknown things / stuff, and EOPSN's "All" over the known
    classes) of ``panoptic_seg`` results: the one table's :data:`~hyp2former_eval.table.EOPSN_ROWS`."""
    percent = {f"{m}_{r.suffix}": res[f"{m}{_RESULT_KEYS[r.suffix]}"] for r in EOPSN_ROWS for m in ("PQ", "SQ", "RQ")}
    return format_table(percent, EOPSN_ROWS, style="pipe", digits=1)


def delta_pq(closed_world: dict, open_world: dict) -> float:
    """ΔPQ = PQ(closed-world) − PQ(open-world) on known classes (``panoptic_seg`` results)."""
    return closed_world["PQ"] - open_world["PQ"]
