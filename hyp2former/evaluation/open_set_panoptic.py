"""Open-set panoptic evaluator: PQ/SQ/RQ for known things, known stuff, all known and
``unknown``, and the recall of each held-out class among the GT ``unknown`` segments.

Chosen through metadata (``evaluator_type``), see ``build.py``. GT is read from the dataset's
``panoptic_json`` / ``panoptic_root`` metadata; predictions are the model's ``panoptic_seg``
(contiguous ids, converted to dataset ids here, ``unknown`` included). Numbers equal
panopticapi's ``pq_compute`` on the same data (``pq.py``), computed in memory, and a split
without any category of a group reports zeros for it instead of dividing by zero.
"""

from __future__ import annotations

import json
import logging
from collections import OrderedDict, defaultdict
from pathlib import Path

from detectron2.data import MetadataCatalog
from detectron2.evaluation import DatasetEvaluator
from detectron2.utils import comm
from tabulate import tabulate

from ..data.dataset_mapper import read_panoptic_ids
from .pq import PQStat, pq_image

__all__ = ["OpenSetPanopticEvaluator", "delta_pq"]

logger = logging.getLogger(__name__)


class OpenSetPanopticEvaluator(DatasetEvaluator):
    """Evaluate ``panoptic_seg`` predictions of one dataset.

    Args:
        dataset_name: a registered dataset with panoptic metadata.
        output_dir: where ``open_set_pq.json`` goes (``None``: nowhere).
    """

    def __init__(self, dataset_name: str, output_dir: str | None = None) -> None:
        meta = MetadataCatalog.get(dataset_name)
        self.dataset_name = dataset_name
        self.output_dir = output_dir
        self._contig_to_dataset = {v: k for k, v in meta.thing_dataset_id_to_contiguous_id.items()}
        self._contig_to_dataset.update({v: k for k, v in meta.stuff_dataset_id_to_contiguous_id.items()})
        self._thing_ids = set(meta.thing_dataset_id_to_contiguous_id)
        self._stuff_ids = set(meta.stuff_dataset_id_to_contiguous_id) - self._thing_ids
        self._unknown_contig = getattr(meta, "unknown_contiguous_id", None)
        self._unknown_id = getattr(meta, "unknown_dataset_id", None)
        if self._unknown_contig is not None and self._unknown_id is not None:
            self._contig_to_dataset[self._unknown_contig] = self._unknown_id
        self._held_out = {int(k): v for k, v in (getattr(meta, "held_out_classes", {}) or {}).items()}
        self._panoptic_root = Path(meta.panoptic_root)
        with open(meta.panoptic_json) as f:
            gt = json.load(f)
        self._gt = {a["image_id"]: a for a in gt["annotations"]}
        self.reset()

    def reset(self) -> None:
        self._stat = PQStat()
        self._recall = defaultdict(lambda: [0, 0])  # original class id -> [matched, total]
        self._images = 0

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
            gt_ids = read_panoptic_ids(str(self._panoptic_root / ann["file_name"]))
            stat, matched = pq_image(gt_ids, ann["segments_info"], pred_ids, pred_segments)
            self._stat += stat
            for seg in ann["segments_info"]:
                if "original_category_id" in seg and not seg.get("iscrowd", 0):
                    r = self._recall[seg["original_category_id"]]
                    r[0] += seg["id"] in matched
                    r[1] += 1
            self._images += 1

    def evaluate(self) -> OrderedDict:
        comm.synchronize()
        stats = comm.gather(self._stat, dst=0)
        recalls = comm.gather(dict(self._recall), dst=0)
        if not comm.is_main_process():
            return OrderedDict()
        total = PQStat()
        for s in stats:
            total += s
        recall = defaultdict(lambda: [0, 0])
        for r in recalls:
            for k, (m, n) in r.items():
                recall[k][0] += m
                recall[k][1] += n
        groups = {
            "": self._thing_ids | self._stuff_ids,
            "_th": self._thing_ids,
            "_st": self._stuff_ids,
        }
        res: dict[str, float] = {}
        for suffix, ids in groups.items():
            avg = total.average(ids)
            res.update({f"PQ{suffix}": 100 * avg["pq"], f"SQ{suffix}": 100 * avg["sq"], f"RQ{suffix}": 100 * avg["rq"]})
        if self._unknown_id is not None:
            avg = total.average([self._unknown_id])
            res.update({"PQ_unk": 100 * avg["pq"], "SQ_unk": 100 * avg["sq"], "RQ_unk": 100 * avg["rq"]})
            for k, (m, n) in sorted(recall.items()):
                name = self._held_out.get(k, str(k))
                res[f"unknown_recall/{name}"] = 100.0 * m / max(n, 1)
        self._log(res)
        if self.output_dir:
            ids = sorted(self._thing_ids | self._stuff_ids | ({self._unknown_id} if self._unknown_id else set()))
            per_class = {str(k): {m: 100 * v for m, v in d.items()} for k, d in total.per_category(ids).items()}
            Path(self.output_dir).mkdir(parents=True, exist_ok=True)
            (Path(self.output_dir) / "open_set_pq.json").write_text(
                json.dumps({**res, "per_class": per_class, "images": self._images}, indent=2))
        return OrderedDict({"panoptic_seg": res})

    def _log(self, res: dict) -> None:
        rows = []
        for label, suf in (("All known", ""), ("Things", "_th"), ("Stuff", "_st"), ("Unknown", "_unk")):
            if f"PQ{suf}" in res:
                rows.append([label, res[f"PQ{suf}"], res[f"SQ{suf}"], res[f"RQ{suf}"]])
        table = tabulate(rows, headers=["", "PQ", "SQ", "RQ"], tablefmt="pipe", floatfmt=".3f")
        logger.info("Open-set panoptic evaluation on %s (%d images):\n%s", self.dataset_name, self._images, table)
        rec = {k: v for k, v in res.items() if k.startswith("unknown_recall/")}
        if rec:
            logger.info("Unknown recall per held-out class: %s",
                        ", ".join(f"{k.split('/', 1)[1]} {v:.1f}" for k, v in rec.items()))


def delta_pq(closed_world: dict, open_world: dict) -> float:
    """ΔPQ = PQ(closed-world) − PQ(open-world) on known classes (``panoptic_seg`` results)."""
    return closed_world["PQ"] - open_world["PQ"]

