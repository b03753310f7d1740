"""A Gymnasium env over the benchmark's budgeted episodes, in two flavours sharing one episode logic:
in-process (``InteractiveRelationEnv.in_process``: the BenchmarkStore and the dynamics, no server) and
remote (``InteractiveRelationEnv.remote``: the REST API through the shared typed client).

Spaces. A scene has a variable number of objects N; everything is padded to ``max_objects`` (M).
- Action ``Discrete(M + 1)``: ``a < N`` acts on object a, ``a == M`` stops (terminated). ``N <= a < M``
  names no object: a no-op with reward 0 and ``info["invalid_action"]``; ``obs["action_mask"]`` marks
  the objects not yet acted on plus stop, for masked policies.
- Observation ``Dict``: ``centres`` [M, 3], ``scales`` [M] (FP32), ``object_mask`` [M], ``interacted``
  [M], ``observed`` [M, M] (rows revealed so far, e_ij), ``last_row`` [M] (the row the last step
  revealed), ``action_mask`` [M + 1] (int8), ``budget_left`` [1] (int64). Point clouds are large and
  fixed per episode: they are in ``info["scene"]`` (a ``SceneView``) at reset and in ``env.scene``.

Reward (docs/reference.md, Reward; ``services.common.reward``): with a belief provider,
``2 * max_j |r_ij - e_ij| + 1 * 1[any_j e_ij] - 1`` on the belief BEFORE row i is revealed; repeats,
stops and no-ops give 0. Without one the reward is 0. ``ModelBeliefProvider`` takes the belief from the
model service (its posteriors API), so the reward is the paper's, and gives the encoder's per-object
features: with ``feature_dim`` > 0 they are in ``obs["features"]`` [M, feature_dim] (padded or cut).

Masks: ``action_masks()`` (sb3-contrib MaskablePPO's hook) is ``obs["action_mask"]`` as bool; once the
budget is spent it is all false. Budget exhaustion is ``truncated``; ``reset(seed=...)`` picks the scene
with the env's seeded RNG (or ``options={"scene_id": ...}``), so equal seeds give equal episodes in both
flavours. Registered as ``ifr/InteractiveRelation-v0``: ``gymnasium.make(ENV_ID, data_dir=...)`` (in
process) or ``gymnasium.make(ENV_ID, env_url=..., token=...)`` (remote); see ``make_env``.
"""

from __future__ import annotations

import json
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from services.common.budget import DEFAULT_BUDGET_FRACTION, interaction_budget
from services.common.clients.env import EnvClient
from services.common.clients.model import ModelClient
from services.common.errors import ApiError
from services.common.reward import exploration_reward
from services.common.schemas.episodes import InteractionResult, StateChange
from services.common.schemas.scenes import SceneView
from services.env.benchmark.store import BenchmarkStore
from services.env.scenes import SceneCache

ENV_ID = "ifr/InteractiveRelation-v0"
FEATURE_BOUND = 1e4  # encoder features are finite activations; a bound keeps the Box finite for check_env
ROOM_BOUND_M = 100.0  # |centre| and scale bounds in metres: far beyond any room, finite for check_env


@dataclass(frozen=True)
class BeliefInput:
    """What a belief provider is given before object ``object_id``'s row is revealed."""

    scene: SceneView
    observed: np.ndarray  # bool [N, N]: rows revealed so far (zeros elsewhere)
    interacted: np.ndarray  # bool [N]: which rows those are
    object_id: int  # the object about to be acted on


BeliefProvider = Callable[[BeliefInput], np.ndarray]
"""Returns the belief r as float [N, N] in [0, 1] (only row ``object_id`` is used)."""


class ModelBeliefProvider:
    """Beliefs from the model service: the posterior given the rows revealed so far (the prior before
    any), and the encoder's per-object features, one call each. ``by_scene_id``: the model service
    fetches the scene from the env service (remote flavour); else the clouds go inline. The features
    call answers the scene's prior too, which is the first step's belief: that step makes no call."""

    def __init__(self, client: ModelClient, *, model_version: str | None = None, by_scene_id: bool = True) -> None:
        self.client = client
        self.model_version = model_version
        self.by_scene_id = by_scene_id
        self._prior: tuple[SceneView, np.ndarray] | None = None  # the scene its features were asked for

    def _scene(self, scene: SceneView) -> dict[str, Any]:
        if self.by_scene_id:
            return {"scene_id": scene.scene_id}
        return {"scene": {"points": scene.points, "centres": scene.centres, "scales": scene.scales}}

    def __call__(self, query: BeliefInput) -> np.ndarray:
        if self._prior is not None and self._prior[0] is query.scene and not query.interacted.any():
            return self._prior[1]
        observed = {
            int(i): [int(j) for j in np.flatnonzero(query.observed[i])] for i in np.flatnonzero(query.interacted)
        }
        answer = self.client.posterior(**self._scene(query.scene), observed=observed, model_version=self.model_version)
        return np.asarray(answer.posterior, dtype=np.float32)

    def features(self, scene: SceneView) -> np.ndarray:
        answer = self.client.prior(**self._scene(scene), model_version=self.model_version, return_features=True)
        self._prior = (scene, np.asarray(answer.scene_prior, dtype=np.float32))
        return np.asarray(answer.features, dtype=np.float32)


class EpisodeBackend(Protocol):
    """One episode at a time: where the two flavours differ, and nothing else."""

    def scene_ids(self) -> list[str]: ...
    def start(self, scene_id: str) -> tuple[SceneView, int]: ...  # the view and the budget
    def interact(self, object_id: int) -> InteractionResult: ...
    def close(self) -> None: ...


class LocalBackend:
    """Episodes in memory with the service's rules: repeats are free, the budget is
    ``interaction_budget``, errors are the same ``ApiError`` codes as over HTTP."""

    def __init__(
        self,
        store: BenchmarkStore,
        *,
        budget: int | None,
        budget_fraction: float | None,
        split: str | None = None,
        room_type: str | None = None,
    ) -> None:
        self.scenes = SceneCache(store, capacity=8)
        self._spec = (budget, budget_fraction)
        self._filters = (split, room_type)
        self._episode = ""
        self._scene_id = ""
        self._budget = 0
        self._done: dict[int, InteractionResult] = {}

    def scene_ids(self) -> list[str]:
        split, room_type = self._filters
        return [s.scene_id for s in self.scenes.summaries(room_type, split)]

    def start(self, scene_id: str) -> tuple[SceneView, int]:
        loaded = self.scenes.load(scene_id)
        count, fraction = self._spec
        self._episode, self._scene_id = str(uuid.uuid4()), scene_id
        self._budget = interaction_budget(loaded.num_objects, count=count, fraction=fraction)
        self._done = {}
        return loaded.view(), self._budget

    def interact(self, object_id: int) -> InteractionResult:
        loaded = self.scenes.load(self._scene_id)
        if not 0 <= object_id < loaded.num_objects:
            raise ApiError(422, "unknown_object", f"object_id {object_id} is not in scene {self._scene_id}")
        left = self._budget - len(self._done)
        first = self._done.get(object_id)
        if first is not None:
            return first.model_copy(update={"repeated": True, "budget_left": left, "truncated": left == 0})
        if left <= 0:
            raise ApiError(409, "budget_exhausted", f"all {self._budget} interactions are spent")
        # the same JSON text the service sends, so both flavours observe byte-equal rows
        changes = [StateChange.model_validate(c) for c in json.loads(loaded.row(object_id)[0])]
        result = InteractionResult(
            episode_id=self._episode,
            object_id=object_id,
            step=len(self._done),
            changed=changes,
            repeated=False,
            budget_left=left - 1,
            truncated=left == 1,
        )
        self._done[object_id] = result
        return result

    def close(self) -> None:
        self._done = {}


class RemoteBackend:
    """Episodes on an env service; each reset closes the previous episode and opens a new one."""

    def __init__(
        self,
        client: EnvClient,
        *,
        budget: int | None,
        budget_fraction: float | None,
        split: str | None = None,
        room_type: str | None = None,
    ) -> None:
        self.client = client
        self._spec = (budget, budget_fraction)
        self._filters = (split, room_type)
        self._episode: str | None = None

    def scene_ids(self) -> list[str]:
        split, room_type = self._filters
        return sorted(s.scene_id for s in self.client.iter_scenes(split=split, room_type=room_type))

    def start(self, scene_id: str) -> tuple[SceneView, int]:
        self.close()
        view = self.client.get_scene(scene_id)
        count, fraction = self._spec
        episode = self.client.create_episode(scene_id, budget=count, budget_fraction=fraction)
        self._episode = episode.episode_id
        return view, episode.budget

    def interact(self, object_id: int) -> InteractionResult:
        if self._episode is None:
            raise RuntimeError("no episode: call reset() first")
        return self.client.interact(self._episode, object_id)

    def close(self) -> None:
        if self._episode is not None:
            episode, self._episode = self._episode, None
            try:
                self.client.close_episode(episode)
            except ApiError as exc:
                if exc.status != 404:  # an expired episode is already closed
                    raise


class InteractiveRelationEnv(gym.Env):
    """Explore a scene's interactive functional relations under an interaction budget (module doc)."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        backend: EpisodeBackend,
        *,
        max_objects: int = 128,
        scene_ids: Sequence[str] | None = None,
        belief_provider: BeliefProvider | None = None,
        feature_dim: int = 0,
    ) -> None:
        self.backend = backend
        self.feature_dim = feature_dim
        self.max_objects = m = max_objects
        self.scene_ids = list(scene_ids) if scene_ids is not None else backend.scene_ids()
        if not self.scene_ids:
            raise ValueError("no scene to play: the filters match nothing")
        self.belief_provider = belief_provider
        self.action_space = spaces.Discrete(m + 1)
        self.observation_space = spaces.Dict(
            {
                "centres": spaces.Box(-ROOM_BOUND_M, ROOM_BOUND_M, (m, 3), np.float32),
                "scales": spaces.Box(0.0, ROOM_BOUND_M, (m,), np.float32),
                "object_mask": spaces.MultiBinary(m),
                "interacted": spaces.MultiBinary(m),
                "observed": spaces.MultiBinary((m, m)),
                "last_row": spaces.MultiBinary(m),
                "action_mask": spaces.MultiBinary(m + 1),
                "budget_left": spaces.Box(0, m, (1,), np.int64),
                **(
                    {"features": spaces.Box(-FEATURE_BOUND, FEATURE_BOUND, (m, feature_dim), np.float32)}
                    if feature_dim
                    else {}
                ),
            }
        )
        self.scene: SceneView | None = None
        self._observed = np.zeros((0, 0), dtype=bool)
        self._interacted = np.zeros(0, dtype=bool)
        self._last_row = np.zeros(0, dtype=bool)
        self._budget_left = 0
        self._features = np.zeros((0, feature_dim), dtype=np.float32)

    @classmethod
    def in_process(
        cls,
        store: BenchmarkStore | str | Path | None = None,
        *,
        budget: int | None = None,
        budget_fraction: float | None = None,
        split: str | None = None,
        room_type: str | None = None,
        **kwargs: Any,
    ) -> InteractiveRelationEnv:
        """No server: ``store`` is a BenchmarkStore or its data dir (default: the default data dir).
        Without a budget, the paper's 10 % of the objects."""
        if not isinstance(store, BenchmarkStore):
            from services.env.benchmark.store import default_data_dir

            store = BenchmarkStore(Path(store) if store is not None else default_data_dir())
        count, fraction = _budget_spec(budget, budget_fraction)
        backend = LocalBackend(store, budget=count, budget_fraction=fraction, split=split, room_type=room_type)
        return cls(backend, **kwargs)

    @classmethod
    def remote(
        cls,
        client: EnvClient | str,
        token: str | None = None,
        *,
        budget: int | None = None,
        budget_fraction: float | None = None,
        split: str | None = None,
        room_type: str | None = None,
        **kwargs: Any,
    ) -> InteractiveRelationEnv:
        """Over HTTP: ``client`` is an EnvClient or the service's base URL (then ``token`` is needed)."""
        if not isinstance(client, EnvClient):
            client = EnvClient(client, token)
        count, fraction = _budget_spec(budget, budget_fraction)
        backend = RemoteBackend(client, budget=count, budget_fraction=fraction, split=split, room_type=room_type)
        return cls(backend, **kwargs)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        scene_id = (options or {}).get("scene_id")
        if scene_id is None:
            scene_id = self.scene_ids[int(self.np_random.integers(len(self.scene_ids)))]
        view, budget = self.backend.start(scene_id)
        if view.num_objects > self.max_objects:
            raise ValueError(f"scene {scene_id} has {view.num_objects} objects > max_objects {self.max_objects}")
        n = view.num_objects
        self.scene = view
        self._observed = np.zeros((n, n), dtype=bool)
        self._interacted = np.zeros(n, dtype=bool)
        self._last_row = np.zeros(n, dtype=bool)
        self._budget_left = budget
        self._features = np.zeros((n, self.feature_dim), dtype=np.float32)
        features = getattr(self.belief_provider, "features", None)
        if self.feature_dim and features is not None:
            given = np.clip(features(view), -FEATURE_BOUND, FEATURE_BOUND)
            width = min(self.feature_dim, given.shape[1])
            self._features[:, :width] = given[:, :width]
        return self._obs(), {"scene_id": scene_id, "scene": view, "budget": budget}

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self.scene is None:
            raise RuntimeError("call reset() before step()")
        a = int(action)
        if a == self.max_objects:
            self.backend.close()  # the agent is done: free the episode (server side) right away
            return self._obs(), 0.0, True, False, {"stopped": True}
        if not 0 <= a < self.scene.num_objects:
            return self._obs(), 0.0, False, False, {"invalid_action": True}
        belief = None
        if self.belief_provider is not None and not self._interacted[a]:
            belief = np.asarray(self.belief_provider(self._belief_input(a)), dtype=np.float64)
        result = self.backend.interact(a)
        row = np.zeros(self.scene.num_objects, dtype=bool)
        row[[c.object_id for c in result.changed]] = True
        reward = 0.0
        if not result.repeated:
            self._observed[a] = row
            self._interacted[a] = True
            if belief is not None:
                reward = exploration_reward(belief[a], row)
        self._last_row = row
        self._budget_left = result.budget_left
        info = {"changed": result.changed, "repeated": result.repeated}
        return self._obs(), reward, False, result.truncated, info

    def action_masks(self) -> np.ndarray:
        """bool [M + 1]: untouched objects and stop; all false once the budget is spent (sb3-contrib)."""
        return self._action_mask().astype(bool)

    def close(self) -> None:
        self.backend.close()
        super().close()

    def _belief_input(self, object_id: int) -> BeliefInput:
        assert self.scene is not None
        return BeliefInput(self.scene, self._observed.copy(), self._interacted.copy(), object_id)

    def _obs(self) -> dict[str, np.ndarray]:
        assert self.scene is not None
        m, n = self.max_objects, self.scene.num_objects
        centres = np.zeros((m, 3), dtype=np.float32)
        centres[:n] = self.scene.centres
        scales = np.zeros(m, dtype=np.float32)
        scales[:n] = self.scene.scales
        observed = np.zeros((m, m), dtype=np.int8)
        observed[:n, :n] = self._observed
        out = {
            "centres": centres,
            "scales": scales,
            "object_mask": _padded(np.ones(n, dtype=bool), m),
            "interacted": _padded(self._interacted, m),
            "observed": observed,
            "last_row": _padded(self._last_row, m),
            "action_mask": self._action_mask(),
            "budget_left": np.array([self._budget_left], dtype=np.int64),
        }
        if self.feature_dim:
            features = np.zeros((m, self.feature_dim), dtype=np.float32)
            features[:n] = self._features
            out["features"] = features
        return out

    def _action_mask(self) -> np.ndarray:
        assert self.scene is not None
        m, n = self.max_objects, self.scene.num_objects
        action_mask = np.zeros(m + 1, dtype=np.int8)
        if self._budget_left > 0:
            action_mask[:n] = ~self._interacted
            action_mask[m] = 1
        return action_mask


def _padded(values: np.ndarray, size: int) -> np.ndarray:
    out = np.zeros(size, dtype=np.int8)
    out[: values.shape[0]] = values
    return out


def _budget_spec(budget: int | None, budget_fraction: float | None) -> tuple[int | None, float | None]:
    if budget is None and budget_fraction is None:
        return None, DEFAULT_BUDGET_FRACTION
    return budget, budget_fraction


RATE_LIMIT_PATIENCE_S = 120.0  # per call: longer than any limit's window (a minute), so a step waits, not fails


def make_env(
    *,
    data_dir: str | Path | None = None,
    env_url: str | None = None,
    token: str | None = None,
    model_url: str | None = None,
    model_version: str | None = None,
    **kwargs: Any,
) -> InteractiveRelationEnv:
    """The entry point of ``gymnasium.make(ENV_ID, ...)``: remote with ``env_url`` (and ``token``), else
    in process on ``data_dir``; with ``model_url`` the model service is the belief provider (and the
    feature source: ``feature_dim`` defaults to 64 then). Other kwargs go to the flavour's constructor."""
    if model_url is not None:
        # a training loop outruns a participant token's inference limit: wait out its 429s, as asked
        model = ModelClient(model_url, token, wait_on_429_s=RATE_LIMIT_PATIENCE_S)
        provider = ModelBeliefProvider(model, model_version=model_version, by_scene_id=env_url is not None)
        kwargs.setdefault("belief_provider", provider)
        kwargs.setdefault("feature_dim", 64)
    if env_url is not None:
        return InteractiveRelationEnv.remote(EnvClient(env_url, token, wait_on_429_s=RATE_LIMIT_PATIENCE_S), **kwargs)
    return InteractiveRelationEnv.in_process(data_dir, **kwargs)


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point=make_env)
