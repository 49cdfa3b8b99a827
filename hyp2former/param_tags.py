"""Parameter tags: a parameter may name the optimizer group it belongs to.

The owner of a parameter tags it (e.g. the hyperbolic proxies with
``hyperbolic.HYPERBOLIC_PARAM_GROUP``); :mod:`hyp2former.solver` reads the tag. Both import
this module and nothing of each other runs the other way.
"""

from __future__ import annotations

from torch import nn

__all__ = ["param_group_tag", "tag_param_group"]

_TAG = "_hyp2former_param_group"


def tag_param_group(param: nn.Parameter, group: str) -> nn.Parameter:
    """Mark ``param`` as a member of the named extra parameter group. Returns ``param``."""
    setattr(param, _TAG, group)
    return param


def param_group_tag(param: nn.Parameter) -> str | None:
    """The group ``param`` was tagged with, or ``None``."""
    return getattr(param, _TAG, None)
