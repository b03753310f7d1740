"""Plays one training scene: beliefs from the model service (posteriors API, pinned to one version),
actions from the policy, interactions through an env episode that names the run's replay stream. Env
writes each interaction's replay record atomically with the budget (the one replay writer); what PPO
needs (beliefs, actions, rewards) is the scene's trajectory, kept in the run's own store.

Resumable: a scene whose episode already has history (a crash mid-scene) replays that history first as
forced actions (env answers a repeated object with its first observation and spends nothing). Random
choices are drawn from an RNG seeded by (run seed, loop, scene, step), so a resumed scene makes the same
decisions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from services.common.clients.env import AsyncEnvClient
from services.common.clients.episode import Choice, EpisodeSession, play
from services.common.clients.model import AsyncModelClient
from services.common.codec import pack, unpack
from services.common.reward import exploration_reward
from services.orchestrator.policy.actor_critic import STOP, ActorCritic, BeliefState, act


@dataclass(frozen=True)
class RolloutContext:
    """Everything a rollout of one loop needs; fixed for the loop."""

    env: AsyncEnvClient
    model: AsyncModelClient
    loop: int
    seed: int
    policy: ActorCritic
    model_version: str
    random_action_prob: float


@dataclass
class Transition:
    belief: np.ndarray  # [N, N] before the decision
    touched: np.ndarray  # bool [N]
    action: int  # object id or STOP
    logprob: float
    value: float
    reward: float  # the paper's exploration reward on belief[action] and the row it revealed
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
        """The system's binary encoding: beliefs [T, N, N], touched [T, N]; actions, logprobs, values,
        rewards, dones [T]; features [N, F] when the scene had a decision."""
        ts = self.transitions
        return pack(
            {
                "scene_id": self.scene_id,
                "episode_id": self.episode_id,
                "features": None if self.features is None else self.features.astype(np.float32),
                "beliefs": np.stack([t.belief for t in ts]).astype(np.float32),
                "touched": np.stack([t.touched for t in ts]).astype(bool),
                "actions": np.array([t.action for t in ts], np.int64),
                "logprobs": np.array([t.logprob for t in ts], np.float32),
                "values": np.array([t.value for t in ts], np.float32),
                "rewards": np.array([t.reward for t in ts], np.float32),
                "dones": np.array([t.done for t in ts], bool),
            }
        )

    @classmethod
    def from_bytes(cls, data: bytes) -> SceneTrajectory:
        d = unpack(data)
        names = ("beliefs", "touched", "actions", "logprobs", "values", "rewards", "dones")
        columns = zip(*(d[name] for name in names), strict=True)
        transitions = [
            Transition(b, t, int(a), float(lp), float(v), float(r), bool(done)) for b, t, a, lp, v, r, done in columns
        ]
        return cls(d["scene_id"], d["episode_id"], d["features"], transitions)


def _rng(ctx: RolloutContext, scene_index: int, step: int) -> np.random.Generator:
    return np.random.default_rng([ctx.seed, ctx.loop, scene_index, step])


async def play_scene(ctx: RolloutContext, scene_id: str, scene_index: int, episode_id: str) -> SceneTrajectory:
    """Play ``scene_id`` in ``episode_id`` (opened by the caller with the scene's share of the loop's
    budget and the run's replay stream) until the policy stops, every object is touched or the budget
    is spent."""
    session = await EpisodeSession.attach(ctx.env, episode_id)
    trajectory = SceneTrajectory(scene_id, episode_id, None)

    async def pick(session: EpisodeSession) -> Choice:
        answer = await ctx.model.posterior(
            scene_id=scene_id,
            observed=session.observed,
            model_version=ctx.model_version,
            return_features=trajectory.features is None,
        )
        if trajectory.features is None:
            trajectory.features = np.asarray(answer.features, dtype=np.float32)
        belief = np.asarray(answer.posterior, dtype=np.float32)
        touched = np.zeros(belief.shape[0], dtype=bool)
        touched[list(session.observed)] = True
        step = len(session.observed)
        forced = session.earlier[step] if step < len(session.earlier) else None  # a resumed scene's history
        state = BeliefState(belief, touched, trajectory.features)
        decision = act(ctx.policy, state, _rng(ctx, scene_index, step), epsilon=ctx.random_action_prob, forced=forced)
        transition = Transition(belief, touched, decision.action, decision.logprob, decision.value, 0.0, False)
        trajectory.transitions.append(transition)
        return None if decision.action == STOP else decision.action

    async def on_step(object_id: int, changed: list[int]) -> None:
        last = trajectory.transitions[-1]
        row = np.zeros(last.belief.shape[0], dtype=bool)
        row[changed] = True
        last.reward = exploration_reward(last.belief[object_id], row)

    await play(session, pick, on_step)
    if trajectory.transitions:
        trajectory.transitions[-1].done = True
    return trajectory
