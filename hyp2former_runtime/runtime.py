"""Image in, panoptic result out, from an exported model (``tools/export_model.py``).

Needs NumPy and the chosen engine (``onnxruntime`` for ONNX, ``torch`` for TorchScript); no
detectron2, no training code. The post-processing (panoptic merge and unknown mining) is part
of the export, traced from the registered inference hook, so it is the model's own.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .backends import load_backend
from .errors import ModelFolderError, folder_error
from .preprocess import Prepared, prepare
from .segments import segments_info

__all__ = ["ModelFolderError", "PanopticRuntime", "SPEC_VERSION", "load_spec"]

SPEC_VERSION = 1
def load_spec(folder: str | Path) -> dict:
    """``folder/runtime.json``, checked for the fields the runtime reads.

    Raises:
        ModelFolderError: no such folder or file, not valid JSON, another spec version or a
            field missing.
    """
    path = Path(folder) / "runtime.json"
    if not Path(folder).is_dir():
        raise folder_error(Path(folder), "no such export folder")
    if not path.is_file():
        raise folder_error(path, "not found (give the folder that tools/export_model.py wrote)")
    try:
        spec = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise folder_error(path, f"not valid JSON ({e})") from e
    if not isinstance(spec, dict):
        raise folder_error(path, f"the top level is a {type(spec).__name__}, not an object")
    if spec.get("spec_version") != SPEC_VERSION:
        raise folder_error(path, f"spec_version {spec.get('spec_version')!r}, this runtime reads {SPEC_VERSION}")
    for key in ("format", "files", "input", "classes", "postprocess_outputs"):
        if key not in spec:
            raise folder_error(path, f"missing field {key!r}")
    files = spec["files"]
    for key in ("network", "postprocess"):
        if not isinstance(files, dict) or not isinstance(files.get(key), str):
            raise folder_error(path, f"'files' names no {key} graph")
        if not (Path(folder) / files[key]).is_file():
            raise folder_error(Path(folder) / files[key], f"the {key} graph that runtime.json names does not exist")
    return spec


class PanopticRuntime:
    """An exported model, ready to run.

    Args:
        folder: the export folder (graphs and ``runtime.json``).
        providers: ONNX Runtime execution providers (``["CUDAExecutionProvider",
            "CPUExecutionProvider"]`` on a GPU machine); default CPU.
        threads: intra-op threads (``None``: the engine's default).

    Calling it on a BGR ``[H, W, 3]`` uint8 image returns ``{"panoptic_seg": [H, W] int32,
    "segments_info": [{"id", "category_id", "isthing", "score", "area", "query", "unknown",
    "name"}, ...]}`` (contiguous category ids, as the detectron2 model returns them).
    """

    def __init__(self, folder: str | Path, providers: Sequence[str] | None = None, threads: int | None = None) -> None:
        self.folder = Path(folder)
        self.spec = load_spec(self.folder)
        self.backend = load_backend(self.folder, self.spec, providers, threads)
        # The network's precision (a TorchScript export of MODEL.PRECISION bfloat16 runs its
        # backbone and head in bfloat16, with the casts in the graph); outputs are float32.
        self.precision = str(self.spec.get("precision", "float32"))
        unknown = self.spec.get("unknown")
        self.unknown_id = None if unknown is None else int(unknown["contiguous_id"])
        self.names = {c["contiguous_id"]: c["name"] for c in self.spec["classes"]}
        if unknown is not None:
            self.names[self.unknown_id] = unknown["name"]

    def network(self, image_bgr: np.ndarray) -> tuple[list[np.ndarray], Prepared]:
        """The network's per-query outputs (``spec["network_outputs"]``) and the prepared input."""
        x = prepare(image_bgr, self.spec["input"])
        return self.backend.network(x.image), x

    def __call__(self, image_bgr: np.ndarray) -> dict:
        outs, x = self.network(image_bgr)
        got = dict(zip(self.spec["postprocess_outputs"], self.backend.postprocess(outs, x.image_hw, x.out_hw)))
        segments = segments_info(got["first"], got["category"], got["isthing"], got["score"], got["area"],
                                 unknown_id=self.unknown_id)
        for s in segments:
            s.setdefault("unknown", False)
            s["name"] = self.names.get(s["category_id"], str(s["category_id"]))
        result = {"panoptic_seg": got["panoptic"].astype(np.int32), "segments_info": segments}
        if "anomaly" in got:  # exported with a dense MODEL.HYP2FORMER.MINING.ANOMALY_MAP (runtime.json's anomaly_map)
            result["anomaly_map"] = got["anomaly"].astype(np.float32)
        return result

    def dataset_ids(self) -> dict[int, int]:
        """Contiguous category id -> dataset id (``unknown`` included)."""
        out = {c["contiguous_id"]: c["dataset_id"] for c in self.spec["classes"]}
        if self.spec.get("unknown") is not None:
            out[self.unknown_id] = self.spec["unknown"]["dataset_id"]
        return out

    def colors(self) -> dict[int, tuple[int, int, int]]:
        """Contiguous category id -> RGB colour."""
        out = {c["contiguous_id"]: tuple(c["color"]) for c in self.spec["classes"]}
        if self.spec.get("unknown") is not None:
            out[self.unknown_id] = tuple(self.spec["unknown"]["color"])
        return out
