"""Plays one training scene: beliefs from the model service (posteriors API, pinned to one version),
actions from the policy, interactions through the env service's episodes API, one replay record per
interaction. Yields nothing to the model service directly: data crosses env -> rollout -> replay stream.

Resumable: a scene whose episode already has history (a crash mid-scene) replays that history first as
forced actions (the env answers a repeated object with its first observation and spends nothing), and
``append_replay_once`` writes only the records that are missing. Random choices are drawn from an RNG
seeded by (run seed, loop, scene, step), so a resumed scene makes the same decisions.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np
from redis.asyncio import Redis
from safetensors.numpy import load, save

from services.common.clients.env import AsyncEnvClient
from services.common.clients.model import AsyncModelClient
from services.common.errors import ApiError
from services.common.replay import ReplayRecord, append_replay_once
from services.common.reward import exploration_reward
from services.orchestrator.policy.actor_critic import STOP, ActorCritic, BeliefState, act


@dataclass(frozen=True)
class RolloutContext:
    """Everything a rollout of one loop needs; fixed for the loop."""

    env: AsyncEnvClient
    model: AsyncModelClient
    redis: Redis
    replay_stream: str
    run_id: str
    loop: int
    seed: int
    policy: ActorCritic
    policy_version: str
    model_version: str
    random_action_prob: float


@dataclass
class Transition:
    belief: np.ndarray  # [N, N] before the decision
    touched: np.ndarray  # bool [N]
    action: int  # object id or STOP
    logprob: float
    value: float
    reward: float
    done: bool


@dataclass
class SceneTrajectory:
    scene_id: str
    episode_id: str
    features: np.ndarray | None
    transitions: list[Transition] = field(default_factory=list)

    @property
    def interactions(self) -> int:
        return sum(t.action != STOP for t in self.transitions)

    def states(self) -> list[BeliefState]:
        return [BeliefState(t.belief, t.touched, self.features) for t in self.transitions]

    def to_bytes(self) -> bytes:
        """safetensors: beliefs [T, N, N], touched [T, N], actions, logprobs, values, rewards, dones [T]."""
        ts = self.transitions
        arrays: dict[str, np.ndarray] = {
            "beliefs": np.stack([t.belief for t in ts]).astype(np.float32),
            "touched": np.stack([t.touched for t in ts]).astype(np.uint8),
            "actions": np.array([t.action for t in ts], np.int64),
            "logprobs": np.array([t.logprob for t in ts], np.float32),
            "values": np.array([t.value for t in ts], np.float32),
            "rewards": np.array([t.reward for t in ts], np.float32),
            "dones": np.array([t.done for t in ts], np.uint8),
        }
        if self.features is not None:
            arrays["features"] = self.features.astype(np.float32)
        meta = {"ifr.json": json.dumps({"scene_id": self.scene_id, "episode_id": self.episode_id})}
        return save(arrays, metadata=meta)

    @classmethod
    def from_bytes(cls, data: bytes) -> SceneTrajectory:
        arrays = load(data)
        header_len = int.from_bytes(data[:8], "little")  # safetensors: u64 header size, then the JSON header
        meta = json.loads(json.loads(data[8 : 8 + header_len])["__metadata__"]["ifr.json"])
        transitions = [
            Transition(
                arrays["beliefs"][t],
                arrays["touched"][t].astype(bool),
                int(arrays["actions"][t]),
                float(arrays["logprobs"][t]),
                float(arrays["values"][t]),
                float(arrays["rewards"][t]),
                bool(arrays["dones"][t]),
            )
            for t in range(arrays["actions"].shape[0])
        ]
        return cls(meta["scene_id"], meta["episode_id"], arrays.get("features"), transitions)


def _rng(ctx: RolloutContext, scene_index: int, step: int) -> np.random.Generator:
    return np.random.default_rng([ctx.seed, ctx.loop, scene_index, step])


async def _history(ctx: RolloutContext, episode_id: str) -> list[int]:
    """Objects already acted on in the episode, in step order (a resumed scene's forced prefix)."""
    episode = await ctx.env.get_episode(episode_id)
    return [i.object_id for i in sorted(episode.interactions, key=lambda i: i.step)]


async def _record(
    ctx: RolloutContext,
    scene_id: str,
    episode_id: str,
    step: int,
    object_id: int,
    changed: list[int],
    belief: np.ndarray,
) -> float:
    """The interaction's reward (on the belief row before it) and its replay record, written once."""
    row = np.zeros(belief.shape[0], dtype=bool)
    row[changed] = True
    reward = exploration_reward(belief[object_id], row)
    record = ReplayRecord(
        scene_id=scene_id,
        episode_id=episode_id,
        step=step,
        object_id=object_id,
        num_objects=belief.shape[0],
        changed=changed,
        reward=reward,
        policy_version=ctx.policy_version,
        model_version=ctx.model_version,
        run_id=ctx.run_id,
        loop=ctx.loop,
        belief_before=[float(v) for v in belief[object_id]],
    )
    await append_replay_once(ctx.redis, ctx.replay_stream, record)
    return reward


async def play_scene(ctx: RolloutContext, scene_id: str, scene_index: int, episode_id: str) -> SceneTrajectory:
    """Play ``scene_id`` in ``episode_id`` (created by the caller with the scene's share of the loop's
    budget) until the policy stops or the budget is spent."""
    forced = await _history(ctx, episode_id)
    observed: dict[int, list[int]] = {}
    trajectory = SceneTrajectory(scene_id, episode_id, None)
    step = 0
    while True:
        answer = await ctx.model.posterior(
            scene_id=scene_id,
            observed=observed,
            model_version=ctx.model_version,
            return_features=trajectory.features is None,
        )
        if trajectory.features is None:
            trajectory.features = np.asarray(answer.features, dtype=np.float32)
        belief = np.asarray(answer.posterior, dtype=np.float32)
        touched = np.zeros(belief.shape[0], dtype=bool)
        touched[list(observed)] = True
        state = BeliefState(belief, touched, trajectory.features)
        if touched.all():
            break  # nothing left to touch: the scene is done without a decision
        choice = forced[step] if step < len(forced) else None
        decision = act(ctx.policy, state, _rng(ctx, scene_index, step), epsilon=ctx.random_action_prob, forced=choice)
        if decision.action == STOP:
            trajectory.transitions.append(
                Transition(belief, touched, STOP, decision.logprob, decision.value, 0.0, True)
            )
            break
        try:
            result = await ctx.env.interact(episode_id, decision.action)
        except ApiError as exc:
            if exc.code != "budget_exhausted":
                raise
            break
        changed = sorted(c.object_id for c in result.changed)
        reward = await _record(ctx, scene_id, episode_id, result.step, decision.action, changed, belief)
        trajectory.transitions.append(
            Transition(belief, touched, decision.action, decision.logprob, decision.value, reward, False)
        )
        observed[decision.action] = changed
        step += 1
        if result.truncated and step >= len(forced):  # a replayed history runs to its end first
            break
    if trajectory.transitions:
        trajectory.transitions[-1].done = True
    return trajectory
