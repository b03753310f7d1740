"""The training worker's OpenMP environment for the in-process training benches.

libgomp reads OMP_WAIT_POLICY and GOMP_SPINCOUNT once, when torch loads it, so a bench that trains
in its own process must have them before its first `import torch`: `as_training_worker()` re-runs
the bench under the worker's environment (services/model/jobs/runner.py worker_environment) unless
it already has it. Then a bench's training speed is what a job would see.
"""

from __future__ import annotations

import os
import sys


def as_training_worker() -> None:
    """Re-exec this process with the worker's OpenMP environment if it lacks it; print which it has."""
    from services.model.jobs.runner import SPIN_COUNT, worker_environment  # noqa: PLC0415 - imports torch

    if os.environ.get("OMP_WAIT_POLICY") != "ACTIVE" or os.environ.get("GOMP_SPINCOUNT") != SPIN_COUNT:
        sys.stdout.flush()
        os.execve(sys.executable, [sys.executable, *sys.argv], worker_environment(spin_wait=True))
    print(f"OpenMP as the training worker: OMP_WAIT_POLICY=ACTIVE GOMP_SPINCOUNT={SPIN_COUNT}")
