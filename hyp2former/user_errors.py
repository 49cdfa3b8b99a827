"""Errors in a user's data or settings, and how the command-line tools show them: the convention
of :mod:`hyp2former_eval.user_errors` (one ``error:`` line, exit status 2, ``--debug`` for the
traceback), which lives in the NumPy-only package so that the file evaluator follows it without
importing the training code."""

from hyp2former_eval.user_errors import (
    DEBUG_ENV,
    MissingInputError,
    UserInputError,
    is_user_error,
    run_tool,
    take_debug_flag,
)

__all__ = ["DEBUG_ENV", "MissingInputError", "UserInputError", "is_user_error", "run_tool", "take_debug_flag"]
