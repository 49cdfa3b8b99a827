"""The engines that run an exported model's two graphs: ONNX Runtime, or TorchScript.

A backend is loaded from the export folder and its ``runtime.json`` (:func:`load_backend`) and
offers ``network(image)`` and ``postprocess(outputs, image_hw, out_hw)``, NumPy in and out.
Each engine is imported only when chosen, with an error that says what to install when it is
missing.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .errors import folder_error

__all__ = ["OnnxBackend", "TorchScriptBackend", "load_backend", "size_carrier"]


def size_carrier(hw: Sequence[int]):
    """The empty ``[H, W, 0]`` torch tensor that gives a traced (TorchScript) post-processing
    graph a size: a traced graph keeps values read from tensors as constants, but follows sizes
    read from shapes."""
    import torch

    return torch.empty((int(hw[0]), int(hw[1]), 0), dtype=torch.uint8)


class OnnxBackend:
    """Both graphs run by ONNX Runtime.

    Args:
        folder: the export folder.
        spec: its ``runtime.json``.
        providers: ONNX Runtime execution providers (default: CPU).
        threads: intra-op threads of each graph (``None``: ONNX Runtime's default).
    """

    def __init__(self, folder: Path, spec: dict, providers: Sequence[str] | None = None,
                 threads: int | None = None) -> None:
        try:
            import onnxruntime as ort
        except ImportError as e:
            raise ImportError("running an ONNX export needs onnxruntime: pip install onnxruntime "
                              "(or pip install 'hyp2former[deploy]')") from e
        opts = ort.SessionOptions()
        if threads is not None:
            opts.intra_op_num_threads = int(threads)
        prov = list(providers) if providers else ["CPUExecutionProvider"]
        files = spec["files"]
        self.net = _load_graph(lambda p: ort.InferenceSession(p, opts, providers=prov), folder / files["network"])
        self.post = _load_graph(lambda p: ort.InferenceSession(p, opts, providers=prov), folder / files["postprocess"])
        self.providers = self.net.get_providers()
        self.post_inputs = [i.name for i in self.post.get_inputs()]

    def network(self, image: np.ndarray) -> list[np.ndarray]:
        return self.net.run(None, {self.net.get_inputs()[0].name: image})

    def postprocess(self, outputs: Sequence[np.ndarray], image_hw, out_hw) -> list[np.ndarray]:
        feeds = dict(zip(["pred_logits", "pred_masks"], outputs[:2]))
        feeds["image_hw"] = np.asarray(image_hw, dtype=np.int64)
        feeds["out_hw"] = np.asarray(out_hw, dtype=np.int64)
        feeds.update(zip(["hyp_embed", "hyp_proxies"], outputs[2:]))
        return self.post.run(None, {k: feeds[k] for k in self.post_inputs})


class TorchScriptBackend:
    """Both graphs as TorchScript modules (``torch.jit.load``; no detectron2 needed)."""

    def __init__(self, folder: Path, spec: dict, threads: int | None = None) -> None:
        try:
            import torch
        except ImportError as e:
            raise ImportError("running a TorchScript export needs torch: pip install torch") from e
        self.torch = torch
        if threads is not None:
            torch.set_num_threads(int(threads))
        files = spec["files"]
        self.net = _load_graph(lambda p: torch.jit.load(p, map_location="cpu"), folder / files["network"]).eval()
        self.post = _load_graph(lambda p: torch.jit.load(p, map_location="cpu"), folder / files["postprocess"]).eval()

    def network(self, image: np.ndarray) -> list[np.ndarray]:
        with self.torch.inference_mode():
            outs = self.net(self.torch.from_numpy(image))
        return [o.numpy() for o in outs]

    def postprocess(self, outputs: Sequence[np.ndarray], image_hw, out_hw) -> list[np.ndarray]:
        t = self.torch
        args = [t.from_numpy(np.ascontiguousarray(o)) for o in outputs[:2]] + [size_carrier(image_hw),
                                                                               size_carrier(out_hw)]
        args += [t.from_numpy(np.ascontiguousarray(o)) for o in outputs[2:]]
        with t.inference_mode():
            outs = self.post(*args)
        return [o.numpy() for o in outs]


def _load_graph(load, path: Path):
    """``load(str(path))``; a file the engine cannot read (truncated, another format) is a
    :class:`~.errors.ModelFolderError` naming it."""
    try:
        return load(str(path))
    except Exception as e:  # noqa: BLE001  (ONNX Runtime's InvalidProtobuf / Fail derive from Exception only)
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise folder_error(path, f"the engine cannot read this graph ({first[:200]})") from e


def load_backend(folder: str | Path, spec: dict, providers: Sequence[str] | None = None,
                 threads: int | None = None):
    """The backend for ``spec["format"]`` (``onnx`` or ``torchscript``)."""
    folder = Path(folder)
    if spec["format"] == "onnx":
        return OnnxBackend(folder, spec, providers, threads)
    if spec["format"] == "torchscript":
        return TorchScriptBackend(folder, spec, threads)
    raise folder_error(folder / "runtime.json", f"unknown format {spec['format']!r} (onnx or torchscript)")
