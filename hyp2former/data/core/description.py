"""Datasets described in a file, registered in detectron2's catalogs by every tool that loads a
config naming it (``DATASETS.REGISTER``). The description's format and its reading, with no torch:
:mod:`hyp2former_data.description`.

A config's ``DATASETS.REGISTER`` lists description files (``.yaml`` / ``.yml`` / ``.json``) or
importable module names (imported: they register datasets themselves). Loading the config
(``hyp2former.load_config``, ``tools/train_net.py``, ``tools/demo.py``, ``tools/export_model.py``,
``tools/tune_mining.py``, ...) registers them, so no tool needs a wrapper script. Loading the same
file again replaces its own names; a name that something else registered is refused.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path

from detectron2.data import DatasetCatalog, MetadataCatalog

from hyp2former_data.description import DatasetDescriptionError, expand, read_description

from .panoptic import register

__all__ = ["DatasetDescriptionError", "register_datasets_from_cfg", "register_datasets_from_file"]


def register_datasets_from_file(path: str | os.PathLike) -> list[str]:
    """Register every dataset of a description file (:mod:`hyp2former_data.description`); returns
    their names. Every name is checked before any is registered."""
    regs = read_description(Path(path).resolve(), taken=lambda name: name in DatasetCatalog.list())
    for reg in regs:
        if reg.name in DatasetCatalog.list():  # this file's own, read before: replaced
            DatasetCatalog.remove(reg.name)
            MetadataCatalog.remove(reg.name)
        register(reg)
    return [reg.name for reg in regs]


def register_datasets_from_cfg(cfg, config_file: str | None = None) -> list[str]:
    """Register what ``cfg.DATASETS.REGISTER`` names: description files (a path as given, else
    relative to ``config_file``'s folder) or importable modules. Returns the registered names."""
    entries = list(cfg.DATASETS.get("REGISTER", []) or [])
    names: list[str] = []
    for entry in entries:
        entry = str(entry)
        if entry.endswith((".yaml", ".yml", ".json")):
            p = Path(expand(entry))
            if not p.is_file() and config_file and not p.is_absolute() and "://" not in config_file:
                p = Path(config_file).parent / p
            if not p.is_file():
                where = f" or beside {config_file}" if config_file else ""
                raise DatasetDescriptionError(f"DATASETS.REGISTER: the description file {entry} does not exist "
                                              f"(looked in {Path.cwd()}{where})")
            names += register_datasets_from_file(p)
        else:
            try:
                importlib.import_module(entry)
            except ImportError as e:
                raise DatasetDescriptionError(f"DATASETS.REGISTER: cannot import the module {entry!r} ({e}); an entry "
                                              "is a description file (.yaml / .json) or an importable module") from None
    return names
