"""PPO's pieces against hand computations: GAE over two scenes, the clipped surrogate, the value loss,
and an update that makes a rewarded action more likely."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from services.orchestrator.policy.actor_critic import ActorCritic, BeliefState, PolicyConfig, act
from services.orchestrator.policy.ppo import (
    PPOConfig,
    RolloutBuffer,
    clipped_policy_loss,
    compute_gae,
    make_optimizer,
    ppo_update,
    value_loss,
)


def test_gae_by_hand_across_a_scene_boundary() -> None:
    rewards = torch.tensor([1.0, 0.0, 2.0])
    values = torch.tensor([0.5, 0.2, 0.1])
    dones = torch.tensor([0.0, 1.0, 0.0])  # transition 1 ends the first scene
    advantages, returns = compute_gae(rewards, values, dones, next_value=0.3, gamma=0.9, gae_lambda=0.8)
    # t=2: 2 + 0.9*0.3 - 0.1 = 2.17; t=1 (terminal): 0 - 0.2 = -0.2; t=0: 1 + 0.9*0.2 - 0.5 + 0.9*0.8*(-0.2)
    assert torch.allclose(advantages, torch.tensor([0.536, -0.2, 2.17]), atol=1e-6)
    assert torch.allclose(returns, torch.tensor([1.036, 0.0, 2.27]), atol=1e-6)


def test_discount_zero_makes_the_advantage_reward_minus_value() -> None:
    rewards, values = torch.tensor([1.0, -1.0, 0.5]), torch.tensor([0.2, 0.3, 0.4])
    advantages, _ = compute_gae(rewards, values, torch.zeros(3), next_value=9.0, gamma=0.0, gae_lambda=0.95)
    assert torch.allclose(advantages, rewards - values)


def test_clipped_surrogate_by_hand() -> None:
    ratio = torch.tensor([1.5, 0.5, 1.0, 0.5])
    advantages = torch.tensor([1.0, 1.0, -2.0, -1.0])
    old = torch.zeros(4)
    loss = clipped_policy_loss(ratio.log(), old, advantages, clip_coef=0.2)
    # per entry max(-A r, -A clip(r, 0.8, 1.2)): -1.2, -0.5, 2.0, 0.8
    assert loss.item() == pytest.approx((-1.2 - 0.5 + 2.0 + 0.8) / 4)


def test_value_loss_clips_around_the_old_value() -> None:
    new, old, ret = torch.tensor([1.0]), torch.tensor([0.0]), torch.tensor([2.0])
    assert value_loss(new, old, ret, 0.2, clip=False).item() == pytest.approx(0.5 * 1.0)
    # clipped value 0.2 is further from the return (1.8^2 > 1^2): the max takes it
    assert value_loss(new, old, ret, 0.2, clip=True).item() == pytest.approx(0.5 * 1.8**2)


def _state(n: int, touched: list[int]) -> BeliefState:
    rng = np.random.default_rng(n)
    mask = np.zeros(n, dtype=bool)
    mask[touched] = True
    return BeliefState(rng.uniform(0, 1, (n, n)).astype(np.float32), mask, rng.normal(size=(n, 5)).astype(np.float32))


def _collect(agent: ActorCritic, state: BeliefState, rng: np.random.Generator) -> RolloutBuffer:
    """64 one-step scenes on one state: object 2 pays 1, anything else -1."""
    decisions = [act(agent, state, rng) for _ in range(64)]
    return RolloutBuffer(
        obs=[state] * 64,
        actions=[d.action for d in decisions],
        logprobs=torch.tensor([d.logprob for d in decisions]),
        rewards=torch.tensor([1.0 if d.action == 2 else -1.0 for d in decisions]),
        dones=torch.ones(64),
        values=torch.tensor([d.value for d in decisions]),
    )


def test_updates_make_the_rewarded_object_more_likely_and_never_pick_a_touched_one() -> None:
    torch.manual_seed(0)
    agent = ActorCritic(PolicyConfig(feat_dim=5))
    state = _state(4, [0])
    rng = np.random.default_rng(0)
    before = np.exp(act(agent, state, rng, forced=2).logprob)
    config = PPOConfig(learning_rate=1e-2)
    optimizer = make_optimizer(agent, config)
    for _ in range(3):
        buffer = _collect(agent, state, rng)
        assert 0 not in buffer.actions  # object 0 is touched
        stats = ppo_update(agent, optimizer, buffer, config)
        assert stats["losses/clipfrac"] >= 0.0
    after = np.exp(act(agent, state, rng, forced=2).logprob)
    assert before < 0.3 and after > 0.6, (before, after)
    assert {"losses/approx_kl", "losses/clipfrac", "losses/entropy", "charts/mean_reward"} <= stats.keys()


def test_the_optimizer_carries_across_loops_and_checkpoints(tmp_path) -> None:
    """CleanRL keeps one Adam for the whole run; one made inside each update reset its moments every
    loop. The run saves its state with each policy and the next loop picks it up."""
    from services.orchestrator.policy.checkpoint import load_optimizer_state, load_policy, save_policy

    torch.manual_seed(0)
    agent, config = ActorCritic(PolicyConfig(feat_dim=5)), PPOConfig(update_epochs=2, num_minibatches=2)
    optimizer = make_optimizer(agent, config)
    rng = np.random.default_rng(0)
    ppo_update(agent, optimizer, _collect(agent, _state(4, [0]), rng), config)
    steps = lambda o: {int(s["step"]) for s in o.state_dict()["state"].values()}  # noqa: E731
    assert steps(optimizer) == {4}  # 2 epochs x 2 minibatches
    save_policy(agent, tmp_path / "p1.safetensors", {}, optimizer)
    loaded = load_policy(tmp_path / "p1.safetensors")
    resumed = make_optimizer(loaded, config)
    load_optimizer_state(tmp_path / "p1.safetensors", resumed)
    before, after = optimizer.state_dict()["state"], resumed.state_dict()["state"]
    assert before.keys() == after.keys()
    assert all(torch.equal(before[k]["exp_avg"], after[k]["exp_avg"]) for k in before)
    ppo_update(loaded, resumed, _collect(loaded, _state(4, [0]), rng), config)
    assert steps(resumed) == {8}  # the second loop goes on from the first's moments
