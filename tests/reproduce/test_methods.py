"""Every method on a small benchmark scene with a known answer, played through real episodes of the
env service (the budget is the env's), and the pickers on hand-made beliefs."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import redis as redis_sync

from services.common.clients.env import EnvClient
from services.reproduce.beliefs import ObservedOnly, observed_rows
from services.reproduce.episode import play_scene
from services.reproduce.methods import BY_NAME, METHODS, information_gain, pick
from services.reproduce.truth import SceneTruth, scene_truth
from services.stack.local import LocalStack
from services.stack.processes import alive
from services.stack.redis_server import RedisServer, free_port
from tests.conftest import ServiceHandle

RNG = np.random.default_rng(0)


class GivenBeliefs:
    """A belief source that states a fixed prior (e.g. the ground truth: a perfect model) and writes
    the observed rows into it, as every model-backed belief does."""

    def __init__(self, prior: np.ndarray) -> None:
        self.given = prior.astype(np.float32)

    def prior(self, scene_id: str, num_objects: int) -> np.ndarray:
        return self.given

    def update(self, scene_id: str, observed, num_objects: int) -> np.ndarray:  # noqa: ANN001
        out = self.given.copy()
        for i, row in observed_rows(observed, num_objects).items():
            out[i] = row
        return out


@pytest.fixture(scope="module")
def env_service(
    redis_server: RedisServer, auth_secret: str, data_dir: Path, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[ServiceHandle]:
    """One env service for the whole module (tests/conftest.py's start_service starts one per test): its
    tests only read one scene and play episodes of their own on it, none stops it or needs Redis empty
    but at the start. The environment is service_env's of tests/conftest.py, on a running, emptied Redis."""
    if redis_server.pid is None or not alive(redis_server.pid):  # a test before may have stopped it
        redis_server.start()
    client = redis_sync.Redis.from_url(redis_server.url)
    client.flushall()
    client.close()
    env = {k: v for k, v in os.environ.items() if not k.startswith("IFR_")}
    env.update(
        IFR_REDIS_URL=redis_server.url,
        IFR_AUTH_SECRET=auth_secret,
        IFR_DATA_DIR=str(data_dir),
        IFR_ENV_PORT=str(free_port()),
        IFR_LOG_LEVEL="INFO",
        PYTHONUNBUFFERED="1",
        OMP_NUM_THREADS="1",
        OMP_WAIT_POLICY="PASSIVE",
    )
    handle = ServiceHandle("env", LocalStack(tmp_path_factory.mktemp("methods") / "stack", base_env=env), env)
    handle.start()
    yield handle
    handle.stop()


@pytest.fixture(scope="module")
def scene(env_service: ServiceHandle, tokens) -> Iterator[tuple[EnvClient, SceneTruth]]:  # noqa: ANN001
    client = EnvClient(env_service.url, tokens["evaluator"])
    page = client.list_scenes(split="test", room_type="bathroom", limit=500)
    smallest = min(page.items, key=lambda s: (s.num_objects, s.scene_id))
    yield client, scene_truth(client.ground_truth(smallest.scene_id))
    client.close()


def test_random_with_the_full_budget_finds_every_row(scene) -> None:  # noqa: ANN001
    env, truth = scene
    result = play_scene(BY_NAME["Random"], ObservedOnly(), env, truth, "1.0", RNG)  # type: ignore[arg-type]
    assert result.budget == truth.num_objects == len(set(result.touched))
    assert result.final.f1 == 1.0 and result.final.mcc == 1.0
    assert result.steps[0].f1 == 0.0  # nothing known before the first interaction


def test_random_at_20_percent_knows_exactly_the_rows_it_touched(scene) -> None:  # noqa: ANN001
    env, truth = scene
    result = play_scene(BY_NAME["Random"], ObservedOnly(), env, truth, "0.2", RNG)
    assert result.budget == max(1, int(0.2 * truth.num_objects)) == len(result.touched)
    found = truth.adjacency[result.touched].sum()
    assert result.final.recall == pytest.approx(found / truth.adjacency.sum())
    assert result.final.precision == (1.0 if found else 0.0)


def test_random_under_the_release_budget_rule_spends_int_n_plus_1_p_plus_1(scene) -> None:  # noqa: ANN001
    env, truth = scene
    release = dataclasses.replace(BY_NAME["Random"], budget_rule="release")
    for mode in ("0.1", "0.2"):
        result = play_scene(release, ObservedOnly(), env, truth, mode, RNG)  # type: ignore[arg-type]
        n, p = truth.num_objects, float(mode)
        assert result.budget == min(n, int((n + 1) * p) + 1) == len(result.touched)
        assert result.budget > max(1, int(p * n))  # the release always allows more than this system's rule


def test_prior_only_with_a_perfect_prior_is_perfect_without_touching(scene) -> None:  # noqa: ANN001
    env, truth = scene
    result = play_scene(BY_NAME["Ours-PriorOnly"], GivenBeliefs(truth.adjacency), env, truth, "0.2", RNG)
    assert result.touched == [] and result.final.f1 == 1.0 and result.final.mcc == 1.0


@pytest.mark.parametrize("name", [m.name for m in METHODS if m.belief != "observed_only"])
def test_every_model_method_with_a_perfect_belief_stays_perfect(scene, name: str) -> None:  # noqa: ANN001
    env, truth = scene
    method = BY_NAME[name]
    result = play_scene(method, GivenBeliefs(truth.adjacency), env, truth, "0.1", RNG)
    assert all(s.f1 == 1.0 for s in result.steps), [s.f1 for s in result.steps]
    assert len(result.touched) == (0 if method.picker == "none" else result.budget)
    if method.stops:  # confident from the start: the uncertainty-stop mode touches nothing
        stopped = play_scene(method, GivenBeliefs(truth.adjacency), env, truth, "stop", RNG)
        assert stopped.touched == [] and stopped.stop_reason == "confident"


def test_uncertain_rows_are_resolved_by_interaction(scene) -> None:  # noqa: ANN001
    """A belief that is right everywhere except the triggers' rows, which sit at 0.5: Ours-Final
    touches exactly those rows (most uncertain first) and ends perfect; the graph before was not."""
    env, truth = scene
    triggers = sorted({int(i) for i in np.flatnonzero(truth.adjacency.any(axis=1))})
    belief = truth.adjacency.astype(np.float32)
    belief[triggers] = 0.5
    result = play_scene(BY_NAME["Ours-Final"], GivenBeliefs(belief), env, truth, "stop", RNG)
    assert sorted(result.touched) == triggers and result.stop_reason == "confident"
    assert result.steps[0].f1 < 1.0 and result.final.f1 == 1.0
    assert result.kinds["binary"]["tp"] + result.kinds["self"]["tp"] == truth.adjacency.sum()


def test_temperature_changes_decisions_not_observations(scene) -> None:  # noqa: ANN001
    env, truth = scene
    belief = np.where(truth.adjacency, 0.85, 0.02).astype(np.float32)  # right but under tau = 0.9
    method = BY_NAME["Ours-PriorOnly"]
    sharp = dataclasses.replace(method, tau=0.9, temperature=0.5)
    assert play_scene(dataclasses.replace(method, tau=0.9), GivenBeliefs(belief), env, truth, "0.1", RNG).final.f1 == 0
    assert play_scene(sharp, GivenBeliefs(belief), env, truth, "0.1", RNG).final.f1 == 1.0


def test_pickers_on_hand_made_beliefs() -> None:
    belief = np.array(
        [[0.0, 0.0, 0.0, 0.0], [0.4, 0.4, 0.4, 0.0], [0.5, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0]], dtype=np.float32
    )
    rng = np.random.default_rng(0)
    # the paper's rule: the single most doubtful entry (row 2's 0.5); ours: the row with the most doubt
    assert pick(BY_NAME["Ours-Final"], belief, [], rng, stop_when_confident=False) == 2
    assert pick(BY_NAME["Ours-InfoGain"], belief, [], rng, stop_when_confident=False) == 1
    gains = information_gain(belief)
    assert gains[2] == pytest.approx(1.0) and gains[0] == pytest.approx(0.0, abs=1e-6)
    # Interaction-Exploration touches the object most likely to change something
    assert pick(BY_NAME["Interaction-Exploration"], belief, [], rng, stop_when_confident=False) == 3
    assert pick(BY_NAME["Ours-PriorOnly"], belief, [], rng, stop_when_confident=False) is None
    picks = {pick(BY_NAME["Abla-RandomAdapt"], belief, [0, 1], rng, stop_when_confident=False) for _ in range(50)}
    assert picks == {2, 3}
    confident = np.where(belief > 0.5, 0.99, 0.01).astype(np.float32)
    assert pick(BY_NAME["Ours-Final"], confident, [], rng, stop_when_confident=True) is None
    assert pick(BY_NAME["Ours-Final"], confident, [], rng, stop_when_confident=False) is not None
