"""Export a built ``Hyp2Former`` model: two graphs (network, post-processing) and ``runtime.json``.

* ``onnx``: the exporter of ``torch.onnx`` built on ``torch.export`` (opset 18), with dynamic
  height and width (any multiple of the size divisibility), checked by ``onnx.checker``.
* ``torchscript``: ``torch.jit.trace``. Every size in both graphs is read from tensor shapes
  (the post-processing takes its two sizes as empty ``[H, W, 0]`` tensors), so the traced
  graphs follow the input size too.

A model built with ``MODEL.PRECISION bfloat16`` exports its network in bfloat16 (the casts of
``torch.autocast`` are traced into the graph; outputs stay float32): TorchScript only, as
ONNX's ``Conv`` takes no bfloat16 at opset 18.

After writing, every graph is run at every requested size beside the eager model and the
largest absolute difference of each output is recorded in ``runtime.json`` (``checked``).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import torch
from torch import nn

from hyp2former_runtime.backends import load_backend, size_carrier

from ..jsonio import dumps
from .formats import FORMATS
from .modules import ExportableNetwork, ExportablePostprocess
from .spec import runtime_spec

__all__ = ["FORMATS", "export_model", "example_inputs", "onnx_postprocess", "trace_postprocess"]

logger = logging.getLogger(__name__)

OPSET = 18
MAX_SIDE = 4096  # the largest padded side the dynamic ONNX graphs accept


def _require(module: str, extra: str = "deploy"):
    try:
        return __import__(module)
    except ImportError as e:
        raise ImportError(f"exporting needs {module!r}: pip install 'hyp2former[{extra}]' "
                          f"(or pip install onnx onnxscript onnxruntime)") from e


def example_inputs(padded_hw: tuple[int, int], seed: int = 0) -> torch.Tensor:
    """A reproducible normalised input ``[1, 3, H, W]`` for tracing and checking."""
    g = torch.Generator().manual_seed(seed)
    return torch.randn((1, 3, *padded_hw), generator=g)


def _post_args(outs: tuple[torch.Tensor, ...], image_hw: tuple[int, int], out_hw: tuple[int, int],
               size=torch.tensor) -> tuple:
    """The post-processing graph's arguments from the network's outputs; ``size`` makes the two
    size inputs (``[2]`` long tensors, or :func:`~hyp2former_runtime.backends.size_carrier`)."""
    return (outs[0], outs[1], size(list(image_hw)), size(list(out_hw)), *outs[2:])


def _check_sizes(sizes: list[tuple[int, int]], div: int) -> None:
    if not sizes:
        raise ValueError("give at least one padded input size (HxW)")
    for h, w in sizes:
        if h < div or w < div or h % div or w % div or max(h, w) > MAX_SIDE:
            raise ValueError(f"size {h}x{w}: height and width must be multiples of the size divisibility {div}, "
                             f"between {div} and {MAX_SIDE}")


def _onnx(net: ExportableNetwork, post: ExportablePostprocess, out: Path, x: torch.Tensor,
          outs: tuple[torch.Tensor, ...], div: int) -> dict[str, str]:
    """Both graphs as ONNX, traced on ``x`` (the network's outputs there: ``outs``)."""
    _require("onnx")
    _require("onnxscript")
    import onnx

    for name in ("onnxscript", "onnx_ir"):  # their graph-optimisation notes, one per folded node
        logging.getLogger(name).setLevel(logging.ERROR)
    hd = torch.export.Dim("h_blocks", min=1, max=MAX_SIDE // div)
    wd = torch.export.Dim("w_blocks", min=1, max=MAX_SIDE // div)
    files = {"network": "network.onnx", "postprocess": "postprocess.onnx"}
    logger.info("exporting the network to %s", out / files["network"])
    torch.onnx.export(net, (x,), str(out / files["network"]), dynamo=True, opset_version=OPSET,
                      input_names=["image"], output_names=list(net.output_names),
                      dynamic_shapes={"image": {2: div * hd, 3: div * wd}}, external_data=False,
                      verbose=False)
    logger.info("exporting the post-processing to %s", out / files["postprocess"])
    onnx_postprocess(post, outs, tuple(x.shape[-2:]), out / files["postprocess"])
    for f in files.values():
        onnx.checker.check_model(str(out / f), full_check=True)
    return files


def onnx_postprocess(post: ExportablePostprocess, outs: tuple[torch.Tensor, ...], hw: tuple[int, int],
                     path: Path) -> None:
    """The post-processing graph as ONNX at ``path``, traced on the network's outputs ``outs`` of a
    padded ``hw`` input, with dynamic mask sizes (any input size up to :data:`MAX_SIDE`)."""
    dyn = dict.fromkeys(post.input_names)
    dyn["pred_masks"] = {2: torch.export.Dim("mask_h", min=1, max=MAX_SIDE),
                         3: torch.export.Dim("mask_w", min=1, max=MAX_SIDE)}
    torch.onnx.export(post, _post_args(outs, hw, hw), str(path), dynamo=True, opset_version=OPSET,
                      input_names=list(post.input_names), output_names=list(post.output_names),
                      dynamic_shapes=dyn, external_data=False, verbose=False)


def trace_postprocess(post: ExportablePostprocess, outs: tuple[torch.Tensor, ...],
                      hw: tuple[int, int]) -> torch.jit.ScriptModule:
    """The post-processing graph as TorchScript, traced on the network's outputs ``outs`` of a
    padded ``hw`` input; its sizes come from the shapes of its size inputs (any input size)."""
    with torch.no_grad():
        return torch.jit.trace(post, _post_args(outs, hw, hw, size=size_carrier), check_trace=False)


def _torchscript(net: ExportableNetwork, post: ExportablePostprocess, out: Path, x: torch.Tensor,
                 outs: tuple[torch.Tensor, ...]) -> dict[str, str]:
    """Both graphs as TorchScript, traced on ``x`` (the network's outputs there: ``outs``)."""
    with torch.no_grad():
        traced = torch.jit.trace(net, (x,), check_trace=False)
    post_traced = trace_postprocess(post, outs, tuple(x.shape[-2:]))
    files = {"network": "network.pt", "postprocess": "postprocess.pt"}
    traced.save(str(out / files["network"]))
    post_traced.save(str(out / files["postprocess"]))
    return files


def export_model(model: nn.Module, cfg, meta, output_dir: str | Path, fmt: str = "onnx",
                 sizes: list[tuple[int, int]] | None = None) -> dict:
    """Export ``model`` (built from ``cfg``, weights loaded) to ``output_dir``.

    Args:
        model: a ``Hyp2Former`` model.
        cfg: its config.
        meta: the metadata that names its classes.
        output_dir: created if needed; gets the graphs and ``runtime.json``.
        fmt: ``onnx`` or ``torchscript``.
        sizes: padded input sizes ``(H, W)`` (multiples of the size divisibility): the first is
            traced, all are checked; default: the test size, padded.

    Returns:
        The ``runtime.json`` content.
    """
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {FORMATS}, got {fmt!r}")
    if fmt == "onnx" and model.precision != "float32":
        raise ValueError(f"MODEL.PRECISION {model.precision}: ONNX (opset {OPSET}) has no {model.precision} "
                         "convolution; export it with --format torchscript, or export MODEL.PRECISION float32")
    model = model.eval()
    div = int(model.size_divisibility)
    if sizes is None:
        side = -(-int(cfg.INPUT.MIN_SIZE_TEST) // div) * div
        sizes = [(side, side)]
    sizes = [tuple(int(v) for v in s) for s in sizes]
    _check_sizes(sizes, div)
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    net = ExportableNetwork(model).eval()
    x = example_inputs(sizes[0])
    with torch.no_grad():
        outs = net(x)
    stride = sizes[0][0] // outs[1].shape[-2]
    if stride * outs[1].shape[-2] != sizes[0][0] or stride * outs[1].shape[-1] != sizes[0][1]:
        raise ValueError(f"masks {tuple(outs[1].shape[-2:])} are not an integer stride of the input {sizes[0]}")
    post = ExportablePostprocess(model, stride).eval()
    files = _onnx(net, post, out, x, outs, div) if fmt == "onnx" else _torchscript(net, post, out, x, outs)
    spec = runtime_spec(cfg, model, meta, files, fmt, mask_stride=stride)
    spec["checked"] = check_export(out, spec, net, post, sizes)
    (out / "runtime.json").write_text(dumps(spec, indent=1) + "\n")
    return spec


def check_export(out: Path, spec: dict, net: ExportableNetwork, post: ExportablePostprocess,
                 sizes: list[tuple[int, int]]) -> list[dict]:
    """Run the exported graphs at each padded size beside the eager modules (the post-processing
    on the eager network's outputs, for an image smaller than the padding shown at a third
    size): per size, the largest absolute difference of each output."""
    backend = load_backend(out, spec)
    report = []
    div = int(spec["input"]["size_divisibility"])
    for h, w in sizes:
        x = example_inputs((h, w), seed=1)
        # An image inside the padding, shown at another size: both resizes of the masks run.
        image_hw = (h - div // 2, w - div // 2) if div > 1 else (h, w)
        out_hw = (image_hw[0] * 3 // 2, image_hw[1] * 5 // 4)
        with torch.no_grad():
            eager = net(x)
            eager_post = post(*_post_args(eager, image_hw, out_hw))
        got = backend.network(x.numpy())
        got_post = backend.postprocess([t.numpy() for t in eager], image_hw, out_hw)
        diffs = {n: float(abs(torch.as_tensor(g).double() - e.double()).max())
                 for n, g, e in zip(spec["network_outputs"], got, eager)}
        post_diffs = {n: float(abs(torch.as_tensor(g).double() - e.double()).max())
                      for n, g, e in zip(spec["postprocess_outputs"], got_post, eager_post)}
        report.append({"size": [h, w], "network_max_abs_diff": diffs, "postprocess_max_abs_diff": post_diffs})
        logger.info("checked %dx%d: %s", h, w, json.dumps(diffs))
    return report
