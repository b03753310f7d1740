"""The actor-critic's masking: touched objects get probability 0, stop is always allowed, and the
probability the rollout stores (old) equals the one the update computes (new) on the same state, even
inside a padded minibatch of scenes of other sizes: one masking for both."""

from __future__ import annotations

import numpy as np
import torch

from services.orchestrator.policy.actor_critic import (
    STOP,
    ActorCritic,
    BeliefState,
    PolicyConfig,
    act,
    action_index,
    collate,
)
from services.orchestrator.policy.checkpoint import load_policy, save_policy


def _state(n: int, touched: list[int], seed: int = 0) -> BeliefState:
    rng = np.random.default_rng(seed)
    mask = np.zeros(n, dtype=bool)
    mask[touched] = True
    belief = rng.uniform(0, 1, (n, n)).astype(np.float32)
    return BeliefState(belief, mask, rng.normal(size=(n, 3)).astype(np.float32))


def test_touched_objects_are_masked_and_stop_is_always_allowed() -> None:
    torch.manual_seed(0)
    agent = ActorCritic(PolicyConfig(feat_dim=3))
    batch = collate([_state(5, [0, 3])], 3)
    logits, value = agent(batch)
    probs = torch.softmax(logits, -1)[0]
    assert logits.shape == (1, 6) and value.shape == (1,)
    assert probs[0] == 0 and probs[3] == 0 and probs[5] > 0
    assert torch.isclose(probs.sum(), torch.tensor(1.0))
    everything = collate([_state(3, [0, 1, 2])], 3)
    assert torch.softmax(agent(everything)[0], -1)[0, 3] == 1.0  # all touched: stop is certain


def test_old_and_new_probabilities_agree_in_a_padded_minibatch() -> None:
    torch.manual_seed(1)
    agent = ActorCritic(PolicyConfig(feat_dim=3))
    states = [_state(4, [1], 0), _state(7, [0, 2, 6], 1), _state(2, [], 2)]
    rng = np.random.default_rng(0)
    decisions = [act(agent, s, rng) for s in states] + [act(agent, states[0], rng, forced=STOP)]
    batch = collate(states + [states[0]], 3)  # padded to 7 objects; stop moves to index 7
    actions = action_index([d.action for d in decisions], batch)
    _, newlogprob, entropy, newvalue = agent.get_action_and_value(batch, actions)
    old = torch.tensor([d.logprob for d in decisions])
    assert torch.allclose(newlogprob, old, atol=1e-5)  # ratio 1 before any update
    assert torch.allclose(newvalue, torch.tensor([d.value for d in decisions]), atol=1e-5)
    assert torch.isfinite(entropy).all()
    assert all(d.action == STOP or not s.touched[d.action] for d, s in zip(decisions, states, strict=False))


def test_random_actions_only_pick_allowed_ones() -> None:
    agent = ActorCritic(PolicyConfig(feat_dim=3))
    rng = np.random.default_rng(0)
    picks = {act(agent, _state(4, [0, 1]), rng, epsilon=1.0).action for _ in range(200)}
    assert picks == {2, 3, STOP}


def test_checkpoint_round_trip_is_safetensors(tmp_path) -> None:
    agent = ActorCritic(PolicyConfig(feat_dim=3))
    path = tmp_path / "p0.safetensors"
    save_policy(agent, path, {"run_id": "r"})
    assert path.read_bytes()[8:9] == b"{"  # a safetensors header, not a pickle
    loaded = load_policy(path)
    batch = collate([_state(4, [1])], 3)
    assert torch.equal(agent(batch)[0], loaded(batch)[0])
