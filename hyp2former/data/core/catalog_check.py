"""Checks that a dataset name is registered and carries the metadata a model needs, with errors
that name the registered names closest in spelling and the call that registers or sets them."""

from __future__ import annotations

import difflib

from detectron2.data import DatasetCatalog, MetadataCatalog

from hyp2former_eval.user_errors import UserInputError

__all__ = ["DatasetNotRegisteredError", "MetadataMissingError", "require_metadata", "require_registered"]

REGISTER_FIX = ("register it first: a description file in the config's DATASETS.REGISTER, or "
                "hyp2former.data.register_openworld_panoptic(...) (docs/CUSTOM_DATASET.md)")


class DatasetNotRegisteredError(UserInputError, KeyError):
    """A config names a dataset that no registration made."""

    def __str__(self) -> str:  # KeyError's str() would quote the message
        return str(self.args[0])


class MetadataMissingError(UserInputError, KeyError):
    """A registered dataset lacks a metadata key the model needs."""

    def __str__(self) -> str:
        return str(self.args[0])


def require_registered(name: str, where: str = "DATASETS") -> None:
    """Raise :class:`DatasetNotRegisteredError` unless ``name`` is registered."""
    names = DatasetCatalog.list()
    if name in names:
        return
    near = difflib.get_close_matches(name, names, n=3, cutoff=0.5)
    hint = f"; the closest registered names: {', '.join(near)}" if near else ""
    raise DatasetNotRegisteredError(f"{where}: dataset '{name}' is not registered{hint}; {REGISTER_FIX}")


def require_metadata(name: str, key: str, what: str) -> object:
    """The metadata value ``key`` of the registered dataset ``name``, or
    :class:`MetadataMissingError` naming the call that sets it (``what``: why it is needed)."""
    require_registered(name)
    value = MetadataCatalog.get(name).get(key, None)
    if value is None or (hasattr(value, "__len__") and not len(value)):
        raise MetadataMissingError(
            f"dataset '{name}' has no metadata '{key}' ({what}); hyp2former.data.register_openworld_panoptic "
            "sets it (or, for a dataset registered by other code, MetadataCatalog.get(name).set(...) with the keys "
            "of hyp2former.data.panoptic_metadata)")
    return value
