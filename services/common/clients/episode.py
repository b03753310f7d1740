"""The one way to play an env episode: every loop of the system (exploration, validation, the paper's
tables, remote evaluation, the demo) opens an ``EpisodeSession``, acts through it and reads from it
what has been observed and what budget is left. The env service is the one judge of the budget; the
session mirrors its answers and adds the steps that never reached env (a refused answer of a policy
under evaluation), so there is one budget rule in one place.

``play`` is the loop itself: a *picker* chooses the next object (or stops), ``on_step`` sees each row
as it is revealed. ``EpisodeSession`` is asyncio; ``SyncEpisodeSession`` / ``play_sync`` are the same
for the synchronous clients (the CLI, ``ifr reproduce``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass

from services.common.clients.env import AsyncEnvClient, EnvClient
from services.common.replay import ReplayTags
from services.common.schemas.episodes import Episode, InteractionResult
from services.common.schemas.policy import EndReason  # one vocabulary: what the policy protocol reports

Observed = dict[int, list[int]]
"""Object acted on -> the sorted ids of the objects whose state changed (row i of the interaction
matrix), in the order acted on. The one type for what an agent has seen of a scene."""


@dataclass(frozen=True)
class Failed:
    """A step that reached no object (a policy's refused answer): it uses one action of the budget."""

    reason: str


Choice = int | None | Failed  # an object to act on, None to stop, or a failed step


class BudgetSpent(Exception):
    """An interaction asked of a session with no budget left (env is not called)."""


class _Session:
    def __init__(self, episode: Episode, earlier: Sequence[int] = ()) -> None:
        self.episode = episode
        self.observed: Observed = {}
        self.failed: list[tuple[int, str]] = []  # (step, reason)
        self.earlier = list(earlier)  # granted before this session attached (a resumed episode)
        self._env_budget_left = episode.budget_left + len(self.earlier)  # the earlier ones are replayed

    @property
    def episode_id(self) -> str:
        return self.episode.episode_id

    @property
    def num_objects(self) -> int:
        return self.episode.num_objects

    @property
    def budget(self) -> int:
        return self.episode.budget

    @property
    def steps(self) -> int:
        """Actions taken: interactions and failed steps."""
        return len(self.observed) + len(self.failed)

    @property
    def budget_left(self) -> int:
        return max(0, self._env_budget_left - len(self.failed))

    @property
    def replaying(self) -> bool:
        """Objects of an earlier session remain to be acted on again (env answers them for free)."""
        return any(i not in self.observed for i in self.earlier)

    @property
    def truncated(self) -> bool:
        return self.budget_left == 0 and not self.replaying

    @property
    def all_touched(self) -> bool:
        return len(self.observed) == self.num_objects

    def end_reason(self) -> EndReason | None:
        """Why the episode is over, or None while it is not."""
        if self.all_touched:
            return "all_touched"
        return "budget_spent" if self.truncated else None

    def fail(self, reason: str) -> None:
        self.failed.append((self.steps, reason))

    def _check(self, object_id: int) -> None:
        if self.truncated and object_id not in self.observed:
            raise BudgetSpent(f"episode {self.episode_id} has no budget left")

    def _record(self, result: InteractionResult) -> list[int]:
        row = sorted(c.object_id for c in result.changed)
        self.observed.setdefault(result.object_id, row)
        self._env_budget_left = result.budget_left
        if self.replaying:  # env's count already has the earlier objects spent
            self._env_budget_left += sum(i not in self.observed for i in self.earlier)
        return row


class EpisodeSession(_Session):
    """An env episode played with the asyncio client; ``async with`` closes it."""

    def __init__(self, env: AsyncEnvClient, episode: Episode, earlier: Sequence[int] = ()) -> None:
        super().__init__(episode, earlier)
        self.env = env

    @classmethod
    async def open(
        cls,
        env: AsyncEnvClient,
        scene_id: str,
        *,
        budget: int | None = None,
        budget_fraction: float | None = None,
        replay_stream: str | None = None,
        replay_tags: ReplayTags | None = None,
        owner: str | None = None,
    ) -> EpisodeSession:
        episode = await env.create_episode(
            scene_id,
            budget=budget,
            budget_fraction=budget_fraction,
            replay_stream=replay_stream,
            replay_tags=replay_tags,
            owner=owner,
        )
        return cls(env, episode)

    @classmethod
    async def attach(cls, env: AsyncEnvClient, episode_id: str) -> EpisodeSession:
        """An episode opened earlier (a resumed scene): its granted objects are ``earlier``, in step order."""
        history = await env.get_episode(episode_id)
        earlier = [i.object_id for i in sorted(history.interactions, key=lambda i: i.step)]
        return cls(env, history, earlier)

    async def interact(self, object_id: int) -> list[int]:
        """The row revealed by acting on ``object_id`` (a repeat answers the first row, spending nothing)."""
        self._check(object_id)
        return self._record(await self.env.interact(self.episode_id, object_id))

    async def close(self) -> None:
        with contextlib.suppress(Exception):  # an episode left open expires on its own
            await self.env.close_episode(self.episode_id)

    async def __aenter__(self) -> EpisodeSession:
        return self

    async def __aexit__(self, *_: object) -> None:
        await self.close()


class SyncEpisodeSession(_Session):
    """The same with the synchronous client; ``with`` closes it."""

    def __init__(self, env: EnvClient, episode: Episode) -> None:
        super().__init__(episode)
        self.env = env

    @classmethod
    def open(
        cls,
        env: EnvClient,
        scene_id: str,
        *,
        budget: int | None = None,
        budget_fraction: float | None = None,
        replay_stream: str | None = None,
    ) -> SyncEpisodeSession:
        episode = env.create_episode(
            scene_id, budget=budget, budget_fraction=budget_fraction, replay_stream=replay_stream
        )
        return cls(env, episode)

    def interact(self, object_id: int) -> list[int]:
        self._check(object_id)
        return self._record(self.env.interact(self.episode_id, object_id))

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.env.close_episode(self.episode_id)

    def __enter__(self) -> SyncEpisodeSession:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


Picker = Callable[[EpisodeSession], Awaitable[Choice]]
OnStep = Callable[[int, list[int]], Awaitable[None]]


async def play(session: EpisodeSession, pick: Picker, on_step: OnStep | None = None) -> EndReason:
    """Act on what ``pick`` chooses until it stops, every object is touched or the budget is spent."""
    while (ended := session.end_reason()) is None:
        choice = await pick(session)
        if choice is None:
            return "stopped"
        if isinstance(choice, Failed):
            session.fail(choice.reason)
            continue
        row = await session.interact(choice)
        if on_step is not None:
            await on_step(choice, row)
    return ended


SyncPicker = Callable[[SyncEpisodeSession], Choice]
SyncOnStep = Callable[[int, list[int]], None]


def play_sync(session: SyncEpisodeSession, pick: SyncPicker, on_step: SyncOnStep | None = None) -> EndReason:
    """``play`` for the synchronous client."""
    while (ended := session.end_reason()) is None:
        choice = pick(session)
        if choice is None:
            return "stopped"
        if isinstance(choice, Failed):
            session.fail(choice.reason)
            continue
        row = session.interact(choice)
        if on_step is not None:
            on_step(choice, row)
    return ended
