"""PPO for the exploration policy, in CleanRL's order and names: the rollout buffer, GAE, then the
clipped update with the value loss, the entropy bonus and gradient clipping; ``approx_kl`` and
``clipfrac`` are logged. The release's PPO compared a masked old probability with an unmasked new one
(docs/reference.md, PPO masks): here both come from ``ActorCritic.get_action_and_value`` on the same stored masks.

An episode is one training scene; transitions of all the loop's scenes form one flat buffer in play
order, ``dones[t] = 1`` where transition t ended its scene (a stop, or the budget spent).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np
import torch
from torch import Tensor, nn

from services.orchestrator.policy.actor_critic import ActorCritic, BeliefState, action_index, collate


@dataclass(frozen=True)
class PPOConfig:
    learning_rate: float = 1e-3
    """Adam step size (the release: 1e-5). A loop gives one buffer of ~1,000 decisions, so the
    policy gets few updates per run: CleanRL's 3e-4 left approx_kl at ~1e-6 after a loop."""
    gamma: float = 0.99
    """discount over a scene's decisions (the release: 0, a one-step bandit)."""
    gae_lambda: float = 0.95
    """GAE's lambda."""
    update_epochs: int = 10
    """passes over the buffer per update (the release's 10)."""
    num_minibatches: int = 4
    """minibatches per pass."""
    norm_adv: bool = True
    """normalise advantages within a minibatch."""
    clip_coef: float = 0.2
    """ratio clipping (the release: 0.1)."""
    clip_vloss: bool = True
    """clip the value loss around the old values, as CleanRL does."""
    ent_coef: float = 0.01
    """entropy bonus (the release: none)."""
    vf_coef: float = 0.5
    """value loss weight."""
    max_grad_norm: float = 0.5
    """global gradient-norm clip."""
    target_kl: float | None = None
    """stop the epochs early past this approx_kl (None: never)."""
    random_action_prob: float = 0.0
    """share of uniformly random actions while exploring (the release: 0.1)."""

    @classmethod
    def release(cls) -> PPOConfig:
        """The release's three choices that make it a bandit: discount 0, no entropy, 10 % random.
        The runs' default: on bathroom it beat the discounted setting (README, orchestrator section)."""
        return replace(cls(), gamma=0.0, ent_coef=0.0, random_action_prob=0.1)

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


@dataclass
class RolloutBuffer:
    """One loop's decisions, flat, in play order (CleanRL's storage, one env)."""

    obs: list[BeliefState]
    actions: list[int]
    logprobs: Tensor  # [T] masked log-probs at collection
    rewards: Tensor  # [T]
    dones: Tensor  # [T] 1.0 where the transition ended its scene
    values: Tensor  # [T]

    def __len__(self) -> int:
        return len(self.actions)


def compute_gae(
    rewards: Tensor, values: Tensor, dones: Tensor, next_value: float, gamma: float, gae_lambda: float
) -> tuple[Tensor, Tensor]:
    """Generalised advantage estimation over a flat buffer. Returns (advantages, returns), [T] each.

    delta_t = r_t + gamma * V_{t+1} * (1 - done_t) - V_t;  A_t = delta_t + gamma * lambda * (1 - done_t) * A_{t+1}
    (``next_value`` is V after the last transition, used only if that one did not end its scene)."""
    num_steps = rewards.shape[0]
    advantages = torch.zeros_like(rewards)
    lastgaelam = torch.zeros(())
    for t in reversed(range(num_steps)):
        nextnonterminal = 1.0 - dones[t]
        nextvalues = values[t + 1] if t < num_steps - 1 else torch.tensor(next_value)
        delta = rewards[t] + gamma * nextvalues * nextnonterminal - values[t]
        advantages[t] = lastgaelam = delta + gamma * gae_lambda * nextnonterminal * lastgaelam
    return advantages, advantages + values


def clipped_policy_loss(newlogprob: Tensor, oldlogprob: Tensor, advantages: Tensor, clip_coef: float) -> Tensor:
    """mean(max(-A * ratio, -A * clip(ratio, 1 - eps, 1 + eps)))."""
    ratio = (newlogprob - oldlogprob).exp()
    pg_loss1 = -advantages * ratio
    pg_loss2 = -advantages * torch.clamp(ratio, 1 - clip_coef, 1 + clip_coef)
    return torch.max(pg_loss1, pg_loss2).mean()


def value_loss(newvalue: Tensor, oldvalue: Tensor, returns: Tensor, clip_coef: float, clip: bool) -> Tensor:
    if not clip:
        return 0.5 * ((newvalue - returns) ** 2).mean()
    v_loss_unclipped = (newvalue - returns) ** 2
    v_clipped = oldvalue + torch.clamp(newvalue - oldvalue, -clip_coef, clip_coef)
    v_loss_clipped = (v_clipped - returns) ** 2
    return 0.5 * torch.max(v_loss_unclipped, v_loss_clipped).mean()


def make_optimizer(agent: ActorCritic, config: PPOConfig) -> torch.optim.Adam:
    """The run's one optimizer: made once with the policy and carried across loops (CleanRL keeps one
    for the whole run; a new one per update would reset Adam's moments every loop)."""
    return torch.optim.Adam(agent.parameters(), lr=config.learning_rate, eps=1e-5)


def ppo_update(
    agent: ActorCritic, optimizer: torch.optim.Optimizer, buffer: RolloutBuffer, config: PPOConfig, *, seed: int = 0
) -> dict[str, float]:
    """GAE, then ``update_epochs`` passes of clipped minibatch updates. Returns the logged figures."""
    if len(buffer) == 0:
        return {}
    torch.manual_seed(seed)
    advantages, returns = compute_gae(buffer.rewards, buffer.values, buffer.dones, 0.0, config.gamma, config.gae_lambda)
    # flatten the batch (already flat: one env)
    b_logprobs, b_advantages, b_returns, b_values = buffer.logprobs, advantages, returns, buffer.values
    batch_size = len(buffer)
    rng = np.random.default_rng(seed)
    clipfracs: list[float] = []
    stats: dict[str, float] = {}
    for _epoch in range(config.update_epochs):
        b_inds = rng.permutation(batch_size)
        # near-equal minibatches: a remainder of one would skip advantage normalisation
        for mb_inds in np.array_split(b_inds, min(config.num_minibatches, batch_size)):
            mb_batch = collate([buffer.obs[i] for i in mb_inds], agent.config.feat_dim)
            mb_actions = action_index([buffer.actions[i] for i in mb_inds], mb_batch)
            _, newlogprob, entropy, newvalue = agent.get_action_and_value(mb_batch, mb_actions)
            logratio = newlogprob - b_logprobs[mb_inds]
            ratio = logratio.exp()
            with torch.no_grad():
                old_approx_kl = (-logratio).mean()
                approx_kl = ((ratio - 1) - logratio).mean()
                clipfracs.append(((ratio - 1.0).abs() > config.clip_coef).float().mean().item())
            mb_advantages = b_advantages[mb_inds]
            if config.norm_adv and len(mb_inds) > 1:
                mb_advantages = (mb_advantages - mb_advantages.mean()) / (mb_advantages.std() + 1e-8)
            pg_loss = clipped_policy_loss(newlogprob, b_logprobs[mb_inds], mb_advantages, config.clip_coef)
            v_loss = value_loss(newvalue, b_values[mb_inds], b_returns[mb_inds], config.clip_coef, config.clip_vloss)
            entropy_loss = entropy.mean()
            loss = pg_loss - config.ent_coef * entropy_loss + v_loss * config.vf_coef
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(agent.parameters(), config.max_grad_norm)
            optimizer.step()
        stats = {
            "losses/policy_loss": pg_loss.item(),
            "losses/value_loss": v_loss.item(),
            "losses/entropy": entropy_loss.item(),
            "losses/old_approx_kl": old_approx_kl.item(),
            "losses/approx_kl": approx_kl.item(),
            "losses/clipfrac": float(np.mean(clipfracs)),
        }
        if config.target_kl is not None and approx_kl.item() > config.target_kl:
            break
    y_pred, y_true = b_values.numpy(), b_returns.numpy()
    var_y = np.var(y_true)
    stats["losses/explained_variance"] = 0.0 if var_y == 0 else float(1 - np.var(y_true - y_pred) / var_y)
    stats["charts/mean_reward"] = float(buffer.rewards.mean())
    return stats
