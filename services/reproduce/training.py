"""Which trained networks each method uses, and getting them: explore-train runs through the
orchestrator (Ours-Final: PPO; Abla-RandomExplore: random exploration; Abla-NoBinaryPrior: PPO with SR
edges at 1), given versions, or the served version; the Interaction-Exploration baseline trained here.

Outcomes are kept in ``<out>/state/trainings.json`` (run ids as soon as submitted), so a rerun never
trains twice. Test-time-only methods never train: they reuse Ours-Final's version. A saved version the
model store does not hold is an error (``MissingModelVersion``) unless ``--retrain`` asks to train it
again: never a silent retrain.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from services.common.clients.env import EnvClient
from services.common.clients.episode import SyncEpisodeSession, SyncPicker, play_sync
from services.common.clients.model import ModelClient
from services.common.errors import ApiError
from services.reproduce import interaction_exploration as ie
from services.reproduce.config import ReproduceConfig
from services.reproduce.runs import RunFailed, RunSpec, train_through_orchestrator

ROLE_RUNS: dict[str, dict[str, Any]] = {
    "final": {"policy": "ppo"},
    "random_explore": {"policy": "random"},
    "no_binary_prior": {"policy": "ppo", "net_overrides": {"edge_init": "all_ones"}},
}


def training_key(role: str, room: str, seed: int, preset: str) -> str:
    """A training's key in ``<out>/state/trainings.json``."""
    return f"{role}/{room}/seed{seed}/{preset}"


class TrainingState:
    """The JSON file of training outcomes, rewritten atomically after every change."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.data: dict[str, dict[str, Any]] = json.loads(path.read_text()) if path.exists() else {}

    def get(self, key: str) -> dict[str, Any]:
        return self.data.get(key, {})

    def put(self, key: str, **values: Any) -> None:
        self.data[key] = {**self.data.get(key, {}), **values}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.data, indent=2, sort_keys=True))
        tmp.replace(self.path)


class MissingModelVersion(RuntimeError):
    """A trained version the saved state names is not in the model store, and --retrain was not given."""


class Trainer:
    def __init__(
        self,
        config: ReproduceConfig,
        env: EnvClient,
        model: ModelClient,
        *,
        orchestrator_url: str,
        token: str,
        progress: Callable[[str], None] = print,
    ) -> None:
        self.config = config
        self.env = env
        self.model = model
        self.orchestrator_url = orchestrator_url
        self.token = token
        self.progress = progress
        self.state = TrainingState(config.out / "state" / "trainings.json")
        self.failed: dict[str, str] = {}  # training key -> why (not retried within one run)

    def key(self, role: str, room: str, seed: int) -> str:
        return training_key(role, room, seed, self.config.preset)

    def served_version(self) -> str:
        page = self.model.models(limit=1)
        if page.serving is None:
            raise RuntimeError("the model service serves no version; train and promote one first")
        return page.serving

    def version(self, role: str, room: str, seed: int) -> str:
        """The model version of a training role, training it if needed (RunFailed if that fails)."""
        if role in self.config.versions:
            return self.config.versions[role]
        if not self.config.train:
            if role == "no_binary_prior":
                return self.version("final", room, seed)  # the all-ones edges are then test-time only
            return self.served_version()
        key = self.key(role, room, seed)
        saved = self.state.get(key)
        missing = self.missing_version(role, room, seed)
        if saved.get("model_version") and missing is None:
            return str(saved["model_version"])
        if missing is not None:
            # trained on another machine (results/state is committed, the model store is not): the
            # cells already played name that version; new ones would play other networks
            if not self.config.retrain:
                raise MissingModelVersion(self.missing_message([missing]))
            self.progress(
                f"{key}: version {missing[1]} is not in this model store; training it again (--retrain): "
                "the cells still to play get the new version, the finished ones keep the old"
            )
            saved = {}
        if key in self.failed:
            raise RunFailed(f"training {key} failed earlier in this run: {self.failed[key]}")
        try:
            return self._train(role, room, seed, key, saved)
        except Exception as exc:
            self.failed[key] = f"{type(exc).__name__}: {exc}"
            raise

    def missing_version(self, role: str, room: str, seed: int) -> tuple[str, str] | None:
        """(training key, version) when the state names a trained version of this role that the model
        store does not hold; None when it holds it, or nothing was trained yet, or the role is not
        trained here (given with --version, or --no-train)."""
        if role in self.config.versions or not self.config.train or role not in ROLE_RUNS:
            return None
        key = self.key(role, room, seed)
        version = self.state.get(key).get("model_version")
        if not version or self._stored(str(version)):
            return None
        return key, str(version)

    def missing_message(self, missing: list[tuple[str, str]]) -> str:
        listed = "; ".join(f"{key}: {version}" for key, version in missing)
        return (
            f"model versions that {self.state.path} names and cells still to play need are not in the model "
            f"store ({listed}). Retraining would play the remaining cells on other networks than the finished "
            "ones. Make the model service's store hold those versions, or pass --retrain to train them again "
            "(the finished cells keep the versions they name), or start a fresh --out directory."
        )

    def _stored(self, version: str) -> bool:
        try:
            self.model.model(version)
        except ApiError as exc:
            if exc.status == 404:
                return False
            raise
        return True

    def _train(self, role: str, room: str, seed: int, key: str, saved: dict[str, Any]) -> str:
        spec = RunSpec(
            room_type=room,
            seed=seed,
            preset=self.config.preset,
            loops=self.config.preset_value("loops"),
            interactions_per_loop=self.config.preset_value("interactions_per_loop"),
            **ROLE_RUNS[role],
        )
        self.progress(f"training {role} on {room} (seed {seed}) through the orchestrator: {spec.body()}")
        outcome = train_through_orchestrator(
            self.orchestrator_url,
            self.token,
            spec,
            run_id=saved.get("run_id"),
            on_submitted=lambda run_id: self.state.put(key, run_id=run_id, spec=spec.body()),
            progress=self.progress,
        )
        self.state.put(
            key, run_id=outcome.run_id, model_version=outcome.model_version, replay_stream=outcome.replay_stream
        )
        return outcome.model_version

    # --- Interaction-Exploration -----------------------------------------------------------------
    def ie_path(self, room: str, seed: int) -> Path:
        return (
            self.config.out
            / "state"
            / "interaction_exploration"
            / f"{room}-seed{seed}-{self.config.preset}.safetensors"
        )

    def ie_version(self, room: str, seed: int) -> str:
        """A name for the Interaction-Exploration network a cell plays: its file and the start of
        its SHA-256 (it lives in ``<out>/state``, not in the model store)."""
        path = self.ie_path(room, seed)
        return f"interaction-exploration:{path.name}@{hashlib.sha256(path.read_bytes()).hexdigest()[:12]}"

    def interaction_exploration(self, room: str, seed: int) -> ie.InteractionExplorationNet:
        path = self.ie_path(room, seed)
        if path.exists():
            return ie.load(path)
        stream = self.state.get(self.key("final", room, seed)).get("replay_stream") or self.explore_randomly(room, seed)
        records = list(self.env.iter_replay(stream))  # through env's replay API: never Redis itself
        self.progress(f"interaction-exploration on {room}: {len(records)} replay records of stream {stream}")
        scenes = ie.training_scenes(records, self.env)
        net, losses = ie.train(
            scenes, ie.IEConfig(epochs=self.config.preset_value("ie_epochs"), seed=seed), progress=self.progress
        )
        ie.save(net, ie.IEConfig(epochs=len(losses), seed=seed), path)
        self.state.put(
            self.key("interaction_exploration", room, seed),
            replay_stream=stream,
            losses=losses,
            path=str(path),
        )
        return net

    def explore_randomly(self, room: str, seed: int) -> str:
        """No run named its replay: explore the training scenes at random with the runs' interaction
        budget (loops x interactions per loop), through env episodes that write a replay stream."""
        stream = f"eval-ie-{room.replace('_', '-')}-s{seed}-{self.config.preset}"
        key = f"explore/{stream}"
        if self.state.get(key).get("done"):
            return stream
        scenes = sorted(self.env.iter_scenes(split="train", room_type=room), key=lambda s: s.scene_id)
        scenes = scenes[: self.config.max_train_scenes] if self.config.max_train_scenes else scenes
        total = self.config.preset_value("loops") * self.config.preset_value("interactions_per_loop")
        per_scene = max(1, math.ceil(total / max(1, len(scenes))))
        rng = np.random.default_rng(seed)
        self.progress(f"exploring {len(scenes)} {room} training scenes at random ({per_scene} each) -> {stream}")
        for summary in scenes:
            chosen = rng.choice(summary.num_objects, size=min(per_scene, summary.num_objects), replace=False)
            with SyncEpisodeSession.open(self.env, summary.scene_id, budget=per_scene, replay_stream=stream) as episode:
                play_sync(episode, _in_order(chosen.tolist()))
        self.state.put(key, done=True)
        return stream


def _in_order(objects: list[int]) -> SyncPicker:
    """A picker acting on ``objects`` one after another."""
    left = iter(objects)
    return lambda _: next(left)
