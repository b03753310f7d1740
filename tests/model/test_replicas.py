"""Model-service replicas: any replica answers any robot session (its state is in Redis, its model
version in the shared store), and a replica killed mid-session loses nothing (real processes)."""

from __future__ import annotations

import os
import signal
import time

import numpy as np

from services.common.clients.model import ModelClient
from tests.model._api_data import make_scene

TINY = {"IFR_MODEL_INIT_PRESET": "tiny"}


def _killed(pid: int, timeout: float = 10.0) -> None:
    os.kill(pid, signal.SIGKILL)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if os.waitpid(pid, os.WNOHANG)[0] == pid:
                return
        except ChildProcessError:  # not our child: poll its existence instead
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                return
        time.sleep(0.05)
    raise AssertionError(f"replica {pid} still running {timeout} s after SIGKILL")


def test_any_replica_answers_any_session_and_a_killed_one_loses_nothing(start_service, env, tokens) -> None:  # noqa: ANN001
    first, second = start_service("model", extra_env=TINY), start_service("model", extra_env=TINY)
    one, two = ModelClient(first.url, tokens["participant"]), ModelClient(second.url, tokens["participant"])
    scene = make_scene(8, seed=3)

    state = one.create_session(scene=scene, budget=6)
    played = []
    for client, changed in ((two, [1]), (one, []), (two, [0, 2])):  # each step on the other replica
        object_id = state.next_object
        assert object_id is not None
        state = client.observe(state.session_id, object_id, changed)
        played.append((object_id, changed))
    assert state.steps == 3 and state.budget_left == 3

    _killed(first.pid)  # no shutdown, no flush: whatever it held only in memory is gone
    first.pid = 0
    resumed = two.session(state.session_id)
    assert (resumed.steps, resumed.touched, resumed.model_version) == (3, state.touched, state.model_version)
    np.testing.assert_array_equal(resumed.belief, state.belief)
    after = two.observe(state.session_id, resumed.next_object or 0, [])
    assert after.steps == 4 and after.budget_left == 2

    # the same observations on one replica alone give the same beliefs: nothing was lost on the way
    alone = two.create_session(scene=scene, budget=6)
    for object_id, changed in [*played, (resumed.next_object or 0, [])]:
        alone = two.observe(alone.session_id, object_id, changed)
    np.testing.assert_allclose(alone.belief, after.belief, atol=1e-6)
    assert alone.touched == after.touched
