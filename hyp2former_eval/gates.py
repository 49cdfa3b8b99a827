"""The gates of a report, after its totals and intervals: every ``--min`` threshold
(:func:`check_gates`), the regressions against a stored report (:func:`compare_reports`), and the
drops that a paired interval says are real (:func:`significant_drops`). Each returns the failed
gates as lines; the command prints them and exits 1."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

__all__ = ["check_gates", "compare_reports", "significant_drops"]


def check_gates(percent: dict[str, float], gates: dict[str, float]) -> list[str]:
    """Failed ``--min`` gates: ``"KEY = value < min"`` (or ``"KEY missing"``) for each."""
    failed = []
    for key, minimum in gates.items():
        if key not in percent:
            failed.append(f"{key} missing from the report (known: {', '.join(sorted(percent))})")
        elif not percent[key] >= minimum:
            failed.append(f"{key} = {percent[key]:.3f} < {minimum:g}")
    return failed


def compare_reports(current: dict[str, float], stored: dict[str, float], tolerance: float,
                    keys: Iterable[str] | None = None) -> list[str]:
    """Regressions of ``current`` against ``stored`` (percent metrics): every key of ``keys``
    (default: the PQ totals both have) that dropped by more than ``tolerance`` points."""
    keys = list(keys) if keys is not None else [k for k in stored if k.startswith("PQ_") and k in current]
    failed = []
    for k in keys:
        if k not in current or k not in stored:
            failed.append(f"{k} missing from {'the report' if k not in current else 'the stored report'}")
        elif current[k] < stored[k] - tolerance:
            failed.append(f"{k} = {current[k]:.3f} dropped below stored {stored[k]:.3f} - {tolerance:g}")
    return failed


def significant_drops(paired_result: dict, tolerance: float = 0.0, keys: Sequence[str] | None = None) -> list[str]:
    """The regressions a paired interval says are real: every PQ total (or ``keys``) whose whole
    interval of ``current − stored`` lies below ``−tolerance``."""
    pct = paired_result["percent"]
    keys = list(keys) if keys is not None else [k for k in pct if k.startswith("PQ_")]
    failed = []
    for k in keys:
        if k not in pct:
            failed.append(f"{k} missing from the paired comparison")
        elif pct[k]["high"] < -tolerance:
            p = pct[k]
            failed.append(f"{k} dropped by {-p['difference']:.3f} (paired {100 * paired_result['ci']:g} % interval "
                          f"[{p['low']:.3f}, {p['high']:.3f}], entirely below -{tolerance:g})")
    return failed
