"""Experiments over trained models: the open-world protocol of the paper's tables
(:mod:`.protocol`: one evaluation pass, table rows, seed summaries), the one tuning sweep
(:mod:`.tuning`, its command line :mod:`.tuning_cli`: settings chosen on ``val_open_tune``), the
paper-tables plan runner (:mod:`.paper_plan`), the zoo report of ``make demo``
(:mod:`.zoo_report`) and the mining diagnostics (:mod:`.mining_diagnostics`), and the commands over
them (``*_cli``; the paper tables': :mod:`.paper_plan` itself). They build on the model zoo and
the evaluators; nothing below them imports them. The files in ``tools/`` are shims of these
commands."""

from . import protocol, tuning

__all__ = ["protocol", "tuning"]
