"""A training worker's OpenMP threads: they spin between ops (fast steps) and still give their core
back once the worker is idle (the service and the other services share the machine)."""

from __future__ import annotations

import subprocess
import sys

from services.model.jobs.runner import worker_environment

IDLE_CPU = """
import resource, time, torch
torch.set_num_threads(2)
torch.ones(1 << 22).mul_(2)  # one parallel op: the second thread now waits for the next one
before = resource.getrusage(resource.RUSAGE_SELF)
time.sleep(1.5)
after = resource.getrusage(resource.RUSAGE_SELF)
print(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
"""


def idle_cpu_seconds(env: dict[str, str]) -> float:
    out = subprocess.run([sys.executable, "-c", IDLE_CPU], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip())


def test_spin_wait_is_active_and_bounded() -> None:
    env = worker_environment(spin_wait=True)
    assert env["OMP_WAIT_POLICY"] == "ACTIVE"
    # bounded: about a quarter of a second of spinning, then the thread sleeps
    assert idle_cpu_seconds(env) < 0.8
    # what the bound prevents: unbounded, ACTIVE spins through the whole idle time
    assert idle_cpu_seconds({k: v for k, v in env.items() if k != "GOMP_SPINCOUNT"}) > 0.8


def test_without_spin_wait_the_service_policy_applies(monkeypatch) -> None:
    monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    env = worker_environment(spin_wait=False)
    assert env["OMP_WAIT_POLICY"] == "PASSIVE"
    assert idle_cpu_seconds(env) < 0.2
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    assert worker_environment(spin_wait=False)["OMP_WAIT_POLICY"] == "ACTIVE"
