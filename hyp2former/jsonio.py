"""Strict JSON for every file the project writes: :mod:`hyp2former_eval.jsonio` (in the NumPy-only
package, which the file evaluator's reports use too)."""

from hyp2former_eval.jsonio import dumps, nan_for_null, strict

__all__ = ["dumps", "nan_for_null", "strict"]
