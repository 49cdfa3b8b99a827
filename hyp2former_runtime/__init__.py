"""Hyp2Former's deployment runtime: run a model exported by ``tools/export_model.py`` with
NumPy and ONNX Runtime (or TorchScript), without detectron2 or the training code.

    import cv2
    from hyp2former_runtime import PanopticRuntime

    runtime = PanopticRuntime("output/export/hyp2former_mnv2")    # graphs + runtime.json
    result = runtime(cv2.imread("image.png"))                       # BGR uint8
    result["panoptic_seg"]     # [H, W] int32 segment ids (0 = void)
    result["segments_info"]    # [{"id", "category_id", "score", "unknown", ...}, ...]

``python -m hyp2former_runtime`` runs it on image files from the command line.
"""

from .errors import ModelFolderError
from .panoptic_codec import id2rgb, rgb2id
from .preprocess import prepare, resize_bilinear, shortest_edge_size
from .runtime import PanopticRuntime, load_spec
from .segments import segments_info

__all__ = ["ModelFolderError", "PanopticRuntime", "id2rgb", "load_spec", "prepare", "resize_bilinear", "rgb2id",
           "segments_info", "shortest_edge_size"]
