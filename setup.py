#!/usr/bin/env python
"""Hyp2Former: hierarchy-aware hyperbolic embeddings for open-set panoptic segmentation.

Pinned versions live in ``requirements/pins.txt`` (the one place); ``tools/setup_env.py``
installs them. ``install_requires`` names the runtime packages without pins so that an
existing environment with its own torch/detectron2 build is never downgraded. detectron2 is
not on PyPI under its own name and is therefore not listed (see the README).
"""

from pathlib import Path

from setuptools import find_packages, setup

ROOT = Path(__file__).resolve().parent


def version() -> str:
    for line in (ROOT / "hyp2former" / "__init__.py").read_text().splitlines():
        if line.startswith("__version__"):
            return line.split("=")[1].strip().strip("\"'")
    raise RuntimeError("__version__ not found in hyp2former/__init__.py")


setup(
    name="hyp2former",
    version=version(),
    description="Hyp2Former: hyperbolic hierarchy-aware open-set panoptic segmentation "
    "(a detectron2 plugin)",
    license="Apache-2.0",
    python_requires=">=3.9",
    # hyp2former_data: the data tools without torch; hyp2former_eval: the evaluation core (NumPy +
    # OpenCV); hyp2former_runtime: the deployment runtime
    packages=find_packages(include=("hyp2former", "hyp2former.*", "hyp2former_data", "hyp2former_eval",
                                    "hyp2former_eval.*", "hyp2former_runtime", "hyp2former_runtime.*")),
    include_package_data=True,
    # Every data file the packages read (tests/test_install.py compares the wheel with the tracked
    # files): the hierarchies, splits, category lists and the zoo's folders.
    package_data={
        "hyp2former": [
            "data/**/*.json",
            "data/**/*.yaml",
            "data/**/*.txt",
            "model_zoo/checkpoints/*/*",
        ],
        "hyp2former_eval.page": ["assets/*"],  # the results page's script and style
    },
    install_requires=[
        "torch",
        "torchvision",
        "fvcore",
        "pycocotools",
        "opencv-python-headless",
        "scipy",
        "PyYAML",
    ],
    extras_require={
        "test": ["pytest", "pytest-xdist", "hypothesis", "ruff", "geoopt", "scikit-image", "hotcoco", "scikit-learn",
                 "selenium"],
        "cityscapes": ["cityscapesscripts"],
        # benchmarks/bench_inference_hf.py: the Hugging Face Mask2Former it is compared with
        "bench": ["transformers>=4.40,<5"],
        # tools/export_model.py (onnx + onnxscript: torch.onnx's exporter) and hyp2former_runtime
        # (onnxruntime runs the export; numpy and opencv-python-headless are the only other needs)
        "deploy": ["onnx", "onnxscript", "onnxruntime"],
        # python -m hyp2former_runtime --smiyc: SegmentMeIfYouCan's submission files are HDF5
        "smiyc": ["h5py"],
    },
)
