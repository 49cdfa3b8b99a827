"""Imported first by the tools: OpenMP threads sleep while they wait (``OMP_WAIT_POLICY=PASSIVE``)
unless the user set a policy, before torch loads (libgomp reads it then). The policy is
:func:`hyp2former_eval.command.thread_policy`, which ``python -m hyp2former_runtime`` applies too.

Measured by ``benchmarks/bench_threads.py`` (docs/BENCHMARKS.md, "Threads on a shared CPU"):
beside another two-thread job the passive policy trains 9.5x and predicts 3.4x faster; on an idle
machine it costs 15-20 %, which ``OMP_WAIT_POLICY=ACTIVE`` buys back on a dedicated machine.
"""

from hyp2former_eval.command import thread_policy

thread_policy()
