"""The Gymnasium env: both flavours pass check_env, play the same episode observation by observation,
truncate on budget exhaustion, and pay the paper's reward when given a belief; the model service as
the belief provider (real processes) gives that reward and per-object features; MaskablePPO's
``action_masks()`` is all false once the budget is spent; ``gymnasium.make`` builds it."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from services.common.clients.env import EnvClient
from services.common.clients.model import ModelClient
from services.common.errors import ApiError
from services.env.benchmark import dynamics
from services.env.benchmark.store import BenchmarkStore
from services.env.gym_env import ENV_ID, BeliefInput, InteractiveRelationEnv, ModelBeliefProvider, exploration_reward

MAX_OBJECTS = 96


def _local(store: BenchmarkStore, scene_ids: list[str], **kwargs) -> InteractiveRelationEnv:
    return InteractiveRelationEnv.in_process(store, scene_ids=scene_ids, max_objects=MAX_OBJECTS, **kwargs)


def _play(env: InteractiveRelationEnv, seed: int, actions: list[int]) -> list[tuple]:
    """Reset with ``seed`` and take ``actions`` (object indices into the scene, modulo N) until done."""
    obs, info = env.reset(seed=seed)
    n = info["scene"].num_objects
    trace = [(info["scene_id"], obs)]
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a % n)
        trace.append((reward, terminated, truncated, obs))
        if terminated or truncated:
            break
    return trace


def _assert_same_trace(left: list[tuple], right: list[tuple]) -> None:
    assert len(left) == len(right)
    for a, b in zip(left, right, strict=True):
        *head_a, obs_a = a
        *head_b, obs_b = b
        assert head_a == head_b
        assert obs_a.keys() == obs_b.keys()
        for key in obs_a:
            np.testing.assert_array_equal(obs_a[key], obs_b[key], err_msg=key)


def test_in_process_flavour_passes_check_env(store: BenchmarkStore, small_scene_ids: list[str]) -> None:
    env = _local(store, small_scene_ids, budget=3)
    check_env(env, skip_render_check=True)


def test_remote_flavour_passes_check_env_and_matches_in_process(
    start_service,
    tokens: dict,
    store: BenchmarkStore,
    small_scene_ids: list[str],
) -> None:
    service = start_service("env")
    with EnvClient(service.url, tokens["participant"]) as client:
        remote = InteractiveRelationEnv.remote(
            client, scene_ids=small_scene_ids, max_objects=MAX_OBJECTS, budget_fraction=0.5
        )
        check_env(remote, skip_render_check=True)
        local = _local(store, small_scene_ids, budget_fraction=0.5)
        actions = [3, 0, 3, 5, 1, 2, 7, 4, 6, 8, 9, 10, 11, 12, 13, 14, 15]
        for seed in (0, 1):
            _assert_same_trace(_play(remote, seed, actions), _play(local, seed, actions))
        remote.close()


def test_budget_exhaustion_truncates_and_repeats_are_free(store: BenchmarkStore, scene_id: str) -> None:
    env = _local(store, [scene_id], budget=2)
    obs, _ = env.reset(seed=0)
    assert obs["budget_left"][0] == 2 and obs["action_mask"][MAX_OBJECTS] == 1
    *_, truncated, info = env.step(0)
    assert not truncated and obs is not None
    obs, _, _, truncated, info = env.step(0)
    assert info["repeated"] and not truncated and obs["budget_left"][0] == 1
    assert obs["action_mask"][0] == 0  # touched objects are masked for masked policies
    obs, _, terminated, truncated, _ = env.step(1)
    assert truncated and not terminated and obs["budget_left"][0] == 0
    with pytest.raises(ApiError) as refused:  # the same answer as the service's 409
        env.step(2)
    assert (refused.value.status, refused.value.code) == (409, "budget_exhausted")


def test_observation_carries_the_revealed_row(store: BenchmarkStore, scene_id: str) -> None:
    scene = store.load(scene_id)
    trigger = next(i for i in range(scene.num_objects) if dynamics.observe(scene, i))
    env = _local(store, [scene_id], budget=3)
    env.reset(seed=0)
    obs, reward, *_ = env.step(trigger)
    expected = np.zeros(MAX_OBJECTS, dtype=np.int8)
    expected[sorted(dynamics.observe(scene, trigger))] = 1
    np.testing.assert_array_equal(obs["last_row"], expected)
    np.testing.assert_array_equal(obs["observed"][trigger], expected)
    assert reward == 0.0  # no belief provider, no reward


def test_reward_uses_the_belief_before_the_row_is_revealed(store: BenchmarkStore, scene_id: str) -> None:
    scene = store.load(scene_id)
    trigger = next(i for i in range(scene.num_objects) if dynamics.observe(scene, i))
    seen: list[BeliefInput] = []

    def belief(query: BeliefInput) -> np.ndarray:
        seen.append(query)
        return np.full((query.scene.num_objects,) * 2, 0.25)

    env = _local(store, [scene_id], budget=3, belief_provider=belief)
    env.reset(seed=0)
    _, reward, *_ = env.step(trigger)
    assert not seen[0].interacted.any() and not seen[0].observed.any()  # asked before the reveal
    assert reward == pytest.approx(2 * 0.75 + 1 - 1)
    _, repeat_reward, *_ = env.step(trigger)
    _, stop_reward, terminated, _, _ = env.step(MAX_OBJECTS)
    assert repeat_reward == 0.0 and stop_reward == 0.0 and terminated
    assert len(seen) == 1


def test_exploration_reward_by_hand() -> None:
    assert exploration_reward(np.array([0.1, 0.9]), np.array([False, False])) == pytest.approx(2 * 0.9 - 1)
    assert exploration_reward(np.array([0.1, 0.9]), np.array([True, False])) == pytest.approx(2 * 0.9 + 1 - 1)


def test_reset_is_deterministic_and_padding_actions_are_no_ops(
    store: BenchmarkStore, small_scene_ids: list[str]
) -> None:
    env = _local(store, small_scene_ids, budget=2)
    picks = [env.reset(seed=s)[1]["scene_id"] for s in (5, 6, 5)]
    assert picks[0] == picks[2]
    obs, info = env.reset(seed=0)
    n = info["scene"].num_objects
    after, reward, terminated, truncated, step_info = env.step(n)  # an index beyond the scene's objects
    assert step_info["invalid_action"] and reward == 0.0 and not (terminated or truncated)
    np.testing.assert_array_equal(after["budget_left"], obs["budget_left"])


def test_action_masks_follow_the_budget_and_are_all_false_once_it_is_spent(
    store: BenchmarkStore, scene_id: str
) -> None:
    env = _local(store, [scene_id], budget=2)
    obs, _ = env.reset(seed=0)
    masks = env.action_masks()
    assert masks.dtype == bool and masks.shape == (MAX_OBJECTS + 1,)
    np.testing.assert_array_equal(masks, obs["action_mask"].astype(bool))
    env.step(0)
    assert not env.action_masks()[0] and env.action_masks()[MAX_OBJECTS]
    obs, _, _, truncated, _ = env.step(1)
    assert truncated and not env.action_masks().any() and not obs["action_mask"].any()


def test_gymnasium_make_builds_the_registered_env(store: BenchmarkStore, small_scene_ids: list[str]) -> None:
    env = gymnasium.make(ENV_ID, data_dir=store.data_dir, scene_ids=small_scene_ids, max_objects=MAX_OBJECTS, budget=2)
    obs, info = env.reset(seed=3)
    assert info["scene_id"] in small_scene_ids and obs["action_mask"][MAX_OBJECTS] == 1
    assert env.unwrapped.action_masks().any()  # type: ignore[attr-defined]
    env.close()


TINY_SERVED = {"IFR_MODEL_INIT_PRESET": "tiny", "IFR_MODEL_INIT_OVERRIDES": '{"n_points": 2048}'}


def test_the_model_service_is_the_belief_provider_and_gives_features(
    start_service, tokens: dict, small_scene_ids: list[str]
) -> None:
    env_service = start_service("env")
    model_service = start_service("model", extra_env=TINY_SERVED)
    token = tokens["participant"]
    with EnvClient(env_service.url, token) as env_client, ModelClient(model_service.url, token) as model:
        provider = ModelBeliefProvider(model)
        env = InteractiveRelationEnv.remote(
            env_client,
            scene_ids=small_scene_ids,
            max_objects=MAX_OBJECTS,
            budget=3,
            belief_provider=provider,
            feature_dim=24,
        )
        check_env(env, skip_render_check=True)
        obs, info = env.reset(seed=0)
        n = info["scene"].num_objects
        feats = model.prior(scene_id=info["scene_id"], return_features=True).features
        assert feats is not None and feats.shape == (n, 16)  # the tiny encoder's width, padded to 24
        np.testing.assert_allclose(obs["features"][:n, :16], feats, rtol=1e-6)
        assert not obs["features"][:, 16:].any() and not obs["features"][n:].any()
        prior = model.posterior(scene_id=info["scene_id"]).posterior
        asked: list[object] = []
        posterior = model.posterior
        model.posterior = lambda **kw: asked.append(kw) or posterior(**kw)  # type: ignore[method-assign]
        obs, reward, *_ = env.step(0)
        row = np.zeros(n, dtype=bool)
        row[np.flatnonzero(obs["observed"][0, :n])] = True
        assert reward == pytest.approx(exploration_reward(prior[0], row), abs=1e-6)
        assert asked == []  # the first step's belief is the prior the reset's features call answered
        env.step(1)
        assert len(asked) == 1 and asked[0]["observed"] == {0: [int(j) for j in np.flatnonzero(row)]}
        env.close()


def test_sb3_contribs_maskable_ppo_trains_on_it_and_never_takes_a_masked_action(
    store: BenchmarkStore, small_scene_ids: list[str]
) -> None:
    sb3_contrib = pytest.importorskip("sb3_contrib", reason="sb3-contrib is a dev dependency")

    class Recording(gymnasium.Wrapper):
        """Checks each action against the mask the agent was given for that step."""

        def __init__(self, env: InteractiveRelationEnv) -> None:
            super().__init__(env)
            self.masked_taken = self.steps = 0

        def action_masks(self) -> np.ndarray:
            return self.env.unwrapped.action_masks()  # type: ignore[attr-defined]

        def step(self, action):  # noqa: ANN001, ANN201
            self.masked_taken += int(not self.action_masks()[int(action)])
            self.steps += 1
            return super().step(action)

    env = Recording(_local(store, small_scene_ids, budget=3))
    agent = sb3_contrib.MaskablePPO("MultiInputPolicy", env, n_steps=32, batch_size=16, n_epochs=1, seed=0)
    agent.learn(total_timesteps=64)
    assert env.steps >= 64 and env.masked_taken == 0


def test_the_registered_env_waits_out_a_participant_tokens_rate_limit(
    start_service, tokens: dict, small_scene_ids: list[str]
) -> None:
    """With a participant token the model service's inference limit (here 60 a minute, a burst of 3)
    answers 429 + Retry-After within a few steps; the registered env waits them out and keeps stepping
    where it raised ApiError 429 before."""
    env_service = start_service("env")
    limited = {**TINY_SERVED, "IFR_MODEL_INFERENCE_PER_MINUTE": "60", "IFR_MODEL_INFERENCE_BURST": "3"}
    model_service = start_service("model", extra_env=limited)
    token = tokens["participant"]
    with ModelClient(model_service.url, token) as model:  # the limit is real: a plain client hits it
        with pytest.raises(ApiError) as refused:
            for _ in range(10):
                model.posterior(scene_id=small_scene_ids[0])
        assert refused.value.status == 429
    env = gymnasium.make(
        ENV_ID, env_url=env_service.url, token=token, model_url=model_service.url, scene_ids=small_scene_ids,
        max_objects=MAX_OBJECTS, budget=3, feature_dim=24,
    )  # fmt: skip
    steps = 0
    env.reset(seed=0)
    while steps < 8:  # each step asks for a posterior: several times the burst
        _, _, terminated, truncated, _ = env.step(int(np.flatnonzero(env.unwrapped.action_masks())[0]))
        steps += 1
        if terminated or truncated:
            env.reset()
    env.close()
    assert steps == 8
