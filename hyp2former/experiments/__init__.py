"""Experiments over trained models: the open-world protocol of the paper's tables
(:mod:`.protocol`: one evaluation pass, table rows, seed summaries) and the one tuning sweep
(:mod:`.tuning`: settings chosen on ``val_open_tune``). They build on the model zoo and the
evaluators; nothing below them imports them."""

from . import protocol, tuning

__all__ = ["protocol", "tuning"]
