"""The export formats (``tools/export_model.py --format``), with no export code."""

FORMATS = ("onnx", "torchscript")
