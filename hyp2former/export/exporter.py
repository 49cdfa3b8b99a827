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

``network_from``: the network graph of an earlier export of the same weights is reused and only
the post-processing graph is exported (seconds, where an ONNX network takes minutes): for new
inference settings (mining, thresholds, anomaly map) on the same network. The reused graph is
first run beside this model's eager network and refused, before anything is written, unless it
is the same network (:data:`REUSE_TOLERANCE`).
"""

from __future__ import annotations

import json
import logging
import shutil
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
# A reused network graph must give this model's eager outputs within this (an ONNX export of the
# same weights: ~4e-5 on mask logits; another model: differences of order 1).
REUSE_TOLERANCE = 1e-3
NETWORK_FILES = {"onnx": "network.onnx", "torchscript": "network.pt"}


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
          outs: tuple[torch.Tensor, ...], div: int, with_network: bool = True) -> dict[str, str]:
    """Both graphs as ONNX, traced on ``x`` (the network's outputs there: ``outs``); the
    post-processing graph only unless ``with_network``."""
    _require("onnx")
    _require("onnxscript")
    import onnx

    for name in ("onnxscript", "onnx_ir"):  # their graph-optimisation notes, one per folded node
        logging.getLogger(name).setLevel(logging.ERROR)
    files = {"network": NETWORK_FILES["onnx"], "postprocess": "postprocess.onnx"}
    if with_network:
        hd = torch.export.Dim("h_blocks", min=1, max=MAX_SIDE // div)
        wd = torch.export.Dim("w_blocks", min=1, max=MAX_SIDE // div)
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
                 outs: tuple[torch.Tensor, ...], with_network: bool = True) -> dict[str, str]:
    """Both graphs as TorchScript, traced on ``x`` (the network's outputs there: ``outs``); the
    post-processing graph only unless ``with_network``."""
    files = {"network": NETWORK_FILES["torchscript"], "postprocess": "postprocess.pt"}
    if with_network:
        with torch.no_grad():
            torch.jit.trace(net, (x,), check_trace=False).save(str(out / files["network"]))
    trace_postprocess(post, outs, tuple(x.shape[-2:])).save(str(out / files["postprocess"]))
    return files


def _reusable_network(source: Path, fmt: str, net: ExportableNetwork, precision: str, x: torch.Tensor,
                      outs: tuple[torch.Tensor, ...]) -> Path:
    """The network file of the export in ``source``, after checking that it is ``net``: the same
    format and precision, and its outputs on ``x`` equal ``outs`` (within :data:`REUSE_TOLERANCE`).
    Raises ``ValueError`` naming what differs."""
    try:
        spec = json.loads((source / "runtime.json").read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"--network-from {source}: not an export folder (its runtime.json: {e})") from e
    if spec.get("format") != fmt or spec.get("precision", "float32") != precision:
        raise ValueError(f"--network-from {source}: that export is {spec.get('format')} "
                         f"{spec.get('precision', 'float32')}, this one {fmt} {precision}")
    worst = max(_max_abs_diffs(spec["network_outputs"], load_backend(source, spec).network(x.numpy()), outs).values())
    if worst > REUSE_TOLERANCE:
        raise ValueError(f"--network-from {source}: its network is not this model's (largest difference of the "
                         f"outputs {worst:.3g} > {REUSE_TOLERANCE}); export the network again (leave out "
                         "--network-from) or give the weights it was exported from")
    return source / spec["files"]["network"]


def export_model(model: nn.Module, cfg, meta, output_dir: str | Path, fmt: str = "onnx",
                 sizes: list[tuple[int, int]] | None = None, network_from: str | Path | None = None) -> dict:
    """Export ``model`` (built from ``cfg``, weights loaded) to ``output_dir``.

    Args:
        model: a ``Hyp2Former`` model.
        cfg: its config.
        meta: the metadata that names its classes.
        output_dir: created if needed; gets the graphs and ``runtime.json``.
        fmt: ``onnx`` or ``torchscript``.
        sizes: padded input sizes ``(H, W)`` (multiples of the size divisibility): the first is
            traced, all are checked; default: the test size, padded.
        network_from: an export folder of the same weights and format whose network graph is
            reused (checked against the eager network first); only the post-processing graph
            is exported.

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
    net = ExportableNetwork(model, memory_format=fmt == "torchscript").eval()
    x = example_inputs(sizes[0])
    with torch.no_grad():
        outs = net(x)
    stride = sizes[0][0] // outs[1].shape[-2]
    if stride * outs[1].shape[-2] != sizes[0][0] or stride * outs[1].shape[-1] != sizes[0][1]:
        raise ValueError(f"masks {tuple(outs[1].shape[-2:])} are not an integer stride of the input {sizes[0]}")
    reused = None if network_from is None else _reusable_network(Path(network_from), fmt, net, model.precision, x,
                                                                  outs)
    out.mkdir(parents=True, exist_ok=True)
    if reused is not None and reused.resolve() != (out / NETWORK_FILES[fmt]).resolve():
        logger.info("reusing the network of %s", reused.parent)
        shutil.copyfile(reused, out / NETWORK_FILES[fmt])
    post = ExportablePostprocess(model, stride).eval()
    if fmt == "onnx":
        files = _onnx(net, post, out, x, outs, div, with_network=reused is None)
    else:
        files = _torchscript(net, post, out, x, outs, with_network=reused is None)
    spec = runtime_spec(cfg, model, meta, files, fmt, mask_stride=stride)
    spec["checked"] = check_export(out, spec, net, post, sizes)
    (out / "runtime.json").write_text(dumps(spec, indent=1) + "\n")
    return spec


def _max_abs_diffs(names, got, eager: tuple[torch.Tensor, ...]) -> dict[str, float]:
    """``{name: largest |got - eager|}`` of an exported graph's outputs ``got`` (arrays) beside the
    eager module's ``eager``, in float64."""
    return {n: float(abs(torch.as_tensor(g).double() - e.double()).max()) for n, g, e in zip(names, got, eager)}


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
        diffs = _max_abs_diffs(spec["network_outputs"], got, eager)
        report.append({"size": [h, w], "network_max_abs_diff": diffs,
                       "postprocess_max_abs_diff": _max_abs_diffs(spec["postprocess_outputs"], got_post, eager_post)})
        logger.info("checked %dx%d: %s", h, w, json.dumps(diffs))
    return report
