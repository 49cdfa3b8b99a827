"""SegmentMeIfYouCan submissions: each frame's anomaly map in the benchmark's own file format.

The benchmark (``SegmentMeIfYouCan/road-anomaly-benchmark``) scores a method from the files it
saved while running it (``Evaluation.save_output``; the facts below are read from its public
code, the code is ours):

* one HDF5 file per frame, ``<outputs>/anomaly_p/<method>/<dataset>/<frame id>.hdf5``
  (``Evaluation.channels['anomaly_p']``), holding one dataset ``value``: the frame's anomaly map
  ``[H, W]`` as float16 (``anomaly_p.astype(np.float16)``), gzip-compressed
  (``ChannelLoaderHDF5(..., compression=9)``);
* ``<dataset>`` is the name it saves under: ``LostAndFound-test`` (also for
  ``LostAndFound-testNoKnown``, whose ``name_for_persistence`` it is), ``ObstacleTrack-test``
  (every ObstacleTrack split is saved there), ``AnomalyTrack-test``;
* the frame id is the image file's stem, for Lost&Found without its ``_leftImg8bit`` suffix
  (``DatasetLostAndFound.laf_id_from_image_path``).

Its hidden test sets are scored from such a folder; ``python -m hyp2former_runtime MODEL IMAGES
--output DIR --smiyc DATASET --method NAME`` writes it (datasets/README.md). Needs ``h5py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .image_ids import frame_key

__all__ = ["frame_id", "submission_path", "write_frame"]

def frame_id(image: str | Path) -> str:
    """The benchmark's frame id of an image file: its stem, less a Lost&Found ``_leftImg8bit``
    (the frame name of :func:`~.image_ids.frame_key`)."""
    return frame_key(str(image))


def submission_path(outputs: str | Path, method: str, dataset: str, image: str | Path) -> Path:
    """``<outputs>/anomaly_p/<method>/<dataset>/<frame id>.hdf5``."""
    for what, name in (("--method", method), ("--smiyc", dataset)):
        if not name or "/" in name or name in (".", ".."):
            raise ValueError(f"{what} {name!r}: a folder name (no '/')")
    return Path(outputs) / "anomaly_p" / method / dataset / f"{frame_id(image)}.hdf5"


def write_frame(path: str | Path, anomaly_map: np.ndarray) -> None:
    """One frame's file: dataset ``value``, the map as float16, gzip level 9."""
    try:
        import h5py
    except ImportError as e:
        raise ImportError("a SegmentMeIfYouCan submission is HDF5: pip install h5py") from e
    amap = np.asarray(anomaly_map)
    if amap.ndim != 2:
        raise ValueError(f"an anomaly map is [H, W], got shape {amap.shape}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as f:
        f.create_dataset("value", data=amap.astype(np.float16), compression=9)
