"""Imported first by the tools: OpenMP threads sleep while they wait (``OMP_WAIT_POLICY=PASSIVE``)
unless the user set a policy, before torch loads (libgomp reads it then).

Measured by ``benchmarks/bench_threads.py`` (docs/BENCHMARKS.md, "Threads on a shared CPU"):
beside another two-thread job the passive policy trains 9.5x and predicts 3.4x faster; on an idle
machine it costs 15-20 %, which ``OMP_WAIT_POLICY=ACTIVE`` buys back on a dedicated machine.
"""

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
