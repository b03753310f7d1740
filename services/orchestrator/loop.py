"""The explore-train run as a small state machine (docs/reference.md, Replay and loops):

    BASELINE -> [EXPLORE k -> TRAIN k -> PROMOTE k -> UPDATE_POLICY k -> EVALUATE k] x loops -> DONE

The state is the RunStatus in Redis, saved after every step; every step is idempotent, so a process
that dies anywhere (kill -9) is replaced by one that redoes at most the step in progress:
- EXPLORE resumes scene by scene (a finished scene is committed with its trajectory in one
  transaction; an unfinished one replays its env history, see rollout.py); replay records are
  written by env, once per granted interaction, atomically with the budget;
- TRAIN submits the model-service job under a deterministic id (a resubmission returns the same job);
- PROMOTE and EVALUATE are naturally repeatable; UPDATE_POLICY writes policy ``p{k+1}`` from ``p{k}``.
The training job reads the run's whole replay stream: every loop trains on all replay so far.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from services.common.clients.env import AsyncEnvClient
from services.common.clients.model import AsyncModelClient
from services.common.ray_runtime import connect
from services.common.replay import ReplayTags
from services.common.schemas.models import JobRequest
from services.common.schemas.runs import LoopSummary, RunStatus
from services.orchestrator.policy.actor_critic import ActorCritic, PolicyConfig
from services.orchestrator.policy.checkpoint import load_optimizer_state, load_policy, save_policy
from services.orchestrator.policy.ppo import PPOConfig, RolloutBuffer, make_optimizer, ppo_update
from services.orchestrator.rollout import RolloutContext, SceneTrajectory, play_scene
from services.orchestrator.rollout_workers import Played, RolloutPool, play_in_parallel
from services.orchestrator.runs import RunStore, SceneProgress
from services.orchestrator.validation import validation_scores

JOB_ATTEMPTS = 3  # a training job that FAILED (say, the model service restarted) is resubmitted this often


@dataclass(frozen=True)
class RunDeps:
    """What a run calls: the store, the env and model clients (evaluator), the admin client (promotion)."""

    store: RunStore
    env: AsyncEnvClient
    model: AsyncModelClient
    admin: AsyncModelClient
    policy_dir: Path
    poll_s: float = 1.0


class RunStopped(Exception):
    pass


def ppo_config(status: RunStatus) -> PPOConfig:
    request = status.request
    if request.policy == "random":
        return PPOConfig(random_action_prob=1.0)
    return PPOConfig.release() if request.ppo_setting == "release" else PPOConfig()


class ExploreTrainRun:
    def __init__(self, deps: RunDeps, status: RunStatus) -> None:
        self.deps = deps
        self.status = status
        self.scene_cache: tuple[list[tuple[str, int]], list[str]] | None = None

    async def log(self, line: str) -> None:
        await self.deps.store.log(self.status.run_id, line)

    async def save(self) -> None:
        self.status.eta_s = self._eta()
        await self.deps.store.save(self.status)

    async def drive(self) -> None:
        """Run the steps from the saved phase to DONE (raises RunStopped on a stop request)."""
        steps: dict[str, Callable[[], Awaitable[None]]] = {
            "BASELINE": self.baseline,
            "EXPLORE": self.explore,
            "TRAIN": self.train,
            "PROMOTE": self.promote,
            "UPDATE_POLICY": self.update_policy,
            "EVALUATE": self.evaluate,
        }
        while self.status.phase != "DONE":
            await self.check_stop()
            await steps[self.status.phase]()
            await self.save()

    async def check_stop(self) -> None:
        if await self.deps.store.stop_requested(self.status.run_id):
            raise RunStopped

    # --- the scenes -------------------------------------------------------------------------
    async def scenes(self) -> tuple[list[tuple[str, int]], list[str]]:
        """(training scenes with their object counts, validation scene ids): per room type, the last
        ``validation_scenes`` of the training split (by id) are held out."""
        if self.scene_cache is None:
            request = self.status.request
            train: list[tuple[str, int]] = []
            validation: list[str] = []
            for room_type in request.room_types:
                items = sorted(
                    [
                        (s.scene_id, s.num_objects)
                        async for s in self.deps.env.iter_scenes(split="train", room_type=room_type)
                    ]
                )
                held = items[-request.validation_scenes :]
                rest = items[: -request.validation_scenes][: request.max_train_scenes]
                train += rest
                validation += [s for s, _ in held]
            self.scene_cache = (train, validation)
        return self.scene_cache

    def policy_path(self, version: str) -> Path:
        return self.deps.policy_dir / self.status.run_id / f"{version}.safetensors"

    @property
    def policy_version(self) -> str:
        """The one name of the policy that explores this loop: ``p{loop}`` (PPO), or ``random``."""
        return f"p{self.status.loop}" if self.status.request.policy == "ppo" else "random"

    def policy(self, version: str) -> ActorCritic:
        path = self.policy_path(version)
        if path.exists():
            return load_policy(path)
        torch.manual_seed(self.status.request.seed)  # p0 is a function of the seed: a restart rebuilds it
        agent = ActorCritic(PolicyConfig())
        save_policy(agent, path, {"run_id": self.status.run_id, "version": version})
        return agent

    # --- the steps --------------------------------------------------------------------------
    async def baseline(self) -> None:
        _, validation = await self.scenes()
        if self.status.model_version is None:
            request = self.status.request
            pinned = request.base_version
            if pinned is None and request.net_preset is not None:
                # from scratch: explore loop 0 with the init its first job trains from, not a served
                # model that knows the rooms already
                init = await self.deps.model.random_init(self._net_config(), seed=request.seed)
                pinned = init.version
            answer = await self.deps.model.prior(scene_id=validation[0], model_version=pinned)
            self.status.model_version = answer.model_version
        self.status.policy_version = self.policy_version
        f1, mcc = await self._validate(self.status.model_version)
        self.status.baseline_f1 = f1
        await self.log(f"baseline: model {self.status.model_version} validation F1 {f1:.3f} MCC {mcc:.3f}")
        self.status.phase = "EXPLORE"

    async def explore(self) -> None:
        started = time.monotonic()
        status, store = self.status, self.deps.store
        budget = status.request.interactions_per_loop
        train, _ = await self.scenes()
        order = self._play_order(len(train))
        progress = await store.scenes(status.run_id, status.loop)
        ctx = self._rollout_context()
        workers, nodes = status.request.rollout_workers, []
        if workers > 1:
            nodes = await self._explore_on_actors(order, train, progress, ctx, budget, workers)
        else:
            for index in order:
                spent = sum(p.interactions for p in progress.values() if p.done)
                if spent >= budget:
                    break
                scene_id, num_objects = train[index]
                known = progress.get(scene_id)
                if known is not None and known.done:
                    continue
                await self.check_stop()
                if known is None:
                    episode = await self.deps.env.create_episode(
                        scene_id,
                        budget=min(num_objects, budget - spent),
                        replay_stream=status.replay_stream,
                        replay_tags=self._replay_tags(ctx),
                    )
                    known = SceneProgress(episode.episode_id)
                    await store.start_scene(status.run_id, status.loop, scene_id, known.episode_id)
                trajectory = await play_scene(ctx, scene_id, int(index), known.episode_id)
                done = SceneProgress(known.episode_id, True, trajectory.interactions)
                await store.commit_scene(status.run_id, status.loop, scene_id, done, trajectory.to_bytes())
                await self.deps.env.close_episode(known.episode_id)
                progress[scene_id] = done
                status.interactions_spent = spent + trajectory.interactions
                await self.save()
        trajectories = await self._trajectories()
        rewards = [t.reward for traj in trajectories for t in traj.transitions]
        status.interactions_spent = sum(t.interactions for t in trajectories)
        status.interactions_total = sum(s.interactions for s in status.loops) + status.interactions_spent
        summary = LoopSummary(
            loop=status.loop,
            interactions=status.interactions_spent,
            scenes=len(trajectories),
            mean_reward=float(np.mean(rewards)) if rewards else 0.0,
            explore_s=time.monotonic() - started,
            rollout_workers=workers,
            rollout_nodes=nodes,
        )
        status.loops = [s for s in status.loops if s.loop != status.loop] + [summary]
        status.mean_reward = summary.mean_reward
        await self.log(
            f"loop {status.loop}: explored {summary.interactions} interactions in {summary.scenes} scenes, "
            f"mean reward {summary.mean_reward:.3f} ({summary.explore_s:.1f} s)"
        )
        status.phase = "TRAIN" if status.request.train else "UPDATE_POLICY"

    async def _explore_on_actors(
        self,
        order: np.ndarray,
        train: list[tuple[str, int]],
        progress: dict[str, SceneProgress],
        ctx: RolloutContext,
        budget: int,
        workers: int,
    ) -> list[str]:
        """EXPLORE with ``workers`` scenes in flight on Ray actors (rollout_workers.py); -> the nodes."""
        status, store = self.status, self.deps.store
        ray = await asyncio.to_thread(connect)
        given: dict[str, int] = {}  # scene -> the budget its episode was opened with
        episodes: dict[str, str] = {}
        resumed = []
        for index in order:  # a crash left these started: they finish first, on their own episodes
            scene_id = train[index][0]
            known = progress.get(scene_id)
            if known is not None and not known.done:
                history = await self.deps.env.get_episode(known.episode_id)
                given[scene_id], episodes[scene_id] = history.budget, known.episode_id
                resumed.append((scene_id, int(index), known.episode_id))
        reserved = sum(p.interactions for p in progress.values() if p.done) + sum(given.values())
        fresh = iter(index for index in order if train[index][0] not in progress)

        async def next_scene() -> tuple[str, int, str] | None:
            nonlocal reserved
            await self.check_stop()
            index = next(fresh, None)
            if index is None or reserved >= budget:
                return None
            scene_id, num_objects = train[index]
            give = min(num_objects, budget - reserved)
            episode = await self.deps.env.create_episode(
                scene_id, budget=give, replay_stream=status.replay_stream, replay_tags=self._replay_tags(ctx)
            )
            await store.start_scene(status.run_id, status.loop, scene_id, episode.episode_id)
            reserved += give
            given[scene_id], episodes[scene_id] = give, episode.episode_id
            return scene_id, int(index), episode.episode_id

        nodes: set[str] = set()

        async def on_done(played: Played) -> None:
            nonlocal reserved
            scene_id, spent = played.scene_id, played.trajectory.interactions
            done = SceneProgress(episodes[scene_id], True, spent)
            await store.commit_scene(status.run_id, status.loop, scene_id, done, played.trajectory.to_bytes())
            await self.deps.env.close_episode(episodes[scene_id])
            progress[scene_id] = done
            reserved -= given[scene_id] - spent  # what the policy left unspent goes to later scenes
            nodes.add(played.node_id)
            status.interactions_spent = sum(p.interactions for p in progress.values() if p.done)
            await self.save()

        pool = await asyncio.to_thread(RolloutPool, ray, workers, self.deps.env, self.deps.model, ctx)
        try:
            await play_in_parallel(pool, resumed, next_scene, on_done, workers)
        finally:
            await asyncio.to_thread(pool.close)
        lost = f"; {pool.replaced} lost actor(s) replaced, their scenes played again" if pool.replaced else ""
        await self.log(f"loop {status.loop}: {workers} rollout workers on {len(nodes)} node(s){lost}")
        return sorted(nodes)

    def _replay_tags(self, ctx: RolloutContext) -> ReplayTags:
        status = self.status
        return ReplayTags(
            run_id=status.run_id, loop=status.loop, model_version=ctx.model_version, policy_version=self.policy_version
        )

    async def train(self) -> None:
        status = self.status
        started = time.monotonic()
        while True:
            job_id = f"{status.run_id}-l{status.loop}-a{status.job_attempt}"
            if status.job_id != job_id:
                status.job_id = job_id
                await self.save()
            job = await self.deps.model.submit_job(self._job_request(job_id))
            last_epoch = None
            while job.status not in {"SUCCEEDED", "FAILED", "STOPPED"}:
                await self.check_stop_job(job.job_id)
                await asyncio.sleep(self.deps.poll_s)
                job = await self.deps.model.job(job.job_id)
                if job.progress is not None and job.progress != last_epoch:
                    last_epoch = job.progress
                    await self.log(
                        f"loop {status.loop}: train {job.progress.stage} epoch {job.progress.epoch}/"
                        f"{job.progress.epochs} loss {job.progress.loss:.4f}"
                    )
            if job.status == "SUCCEEDED":
                break
            await self.log(f"loop {status.loop}: training job {job.job_id} {job.status}: {job.message}")
            if status.job_attempt + 1 >= JOB_ATTEMPTS:
                raise RuntimeError(f"training job {job.job_id} ended {job.status}: {job.message}")
            status.job_attempt += 1
        status.candidate_version = job.result_version
        summary = self._summary()
        summary.model_loss = job.progress.loss if job.progress else None
        summary.train_s = time.monotonic() - started
        await self.log(f"loop {status.loop}: trained version {job.result_version}")
        status.phase = "PROMOTE"

    async def check_stop_job(self, job_id: str) -> None:
        if await self.deps.store.stop_requested(self.status.run_id):
            await self.deps.model.stop_job(job_id)
            raise RunStopped

    async def promote(self) -> None:
        """The gate: the candidate is served only when it validates at least as well as what is served
        for the same room type(s), on the run's validation scenes and budget ('force': whatever it scores)."""
        status, summary = self.status, self._summary()
        candidate, mode = status.candidate_version, status.request.promote
        assert candidate is not None
        summary.validation_f1, summary.validation_mcc = await self._validate(candidate)
        if mode:
            room_types = status.request.room_types
            room_type = room_types[0] if len(room_types) == 1 else None  # one room type: its specialist
            page = await self.deps.model.models(limit=1)
            served = page.routes.get(room_type or "") or page.promoted
            if mode != "force" and served is not None and served != candidate:
                summary.served_f1 = (await self._validate(served))[0]
            summary.promoted = summary.served_f1 is None or summary.validation_f1 >= summary.served_f1
            compared = "not compared" if summary.served_f1 is None else f"{summary.served_f1:.3f}"
            figures = f"validation F1 {summary.validation_f1:.3f}, served {served}: {compared}"
            if summary.promoted:
                why = f"run {status.run_id} loop {status.loop}: {figures}"
                await self.deps.admin.promote(candidate, room_type=room_type, why=why)
                await self.log(f"loop {status.loop}: promoted {candidate} for {room_type or 'the default'} ({figures})")
            else:
                await self.log(f"loop {status.loop}: kept {served} for {room_type or 'the default'} ({figures})")
        else:
            await self.log(f"loop {status.loop}: explores with {candidate} (not promoted)")
        status.model_version = candidate
        summary.model_version = candidate
        status.phase = "UPDATE_POLICY"

    async def update_policy(self) -> None:
        status = self.status
        started = time.monotonic()
        if status.request.policy == "ppo":
            current = f"p{status.loop}"
            trajectories = await self._trajectories()
            agent, config = self.policy(current), ppo_config(status)
            optimizer = make_optimizer(agent, config)
            load_optimizer_state(self.policy_path(current), optimizer)  # the moments of earlier loops
            stats = await asyncio.to_thread(
                _update, agent, optimizer, trajectories, config, status.request.seed + status.loop
            )
            nxt = f"p{status.loop + 1}"
            info = {"run_id": status.run_id, "version": nxt, **stats}
            save_policy(agent, self.policy_path(nxt), info, optimizer)
            status.policy_version = nxt
            self._summary().policy = stats
            shown = ", ".join(f"{k.split('/')[-1]} {v:.4f}" for k, v in stats.items())
            await self.log(f"loop {status.loop}: policy {nxt}: {shown}")
        self._summary().update_s = time.monotonic() - started
        status.phase = "EVALUATE"

    async def evaluate(self) -> None:
        status = self.status
        assert status.model_version is not None
        summary = self._summary()
        if summary.validation_f1 is None or summary.validation_mcc is None:  # not trained this loop
            summary.validation_f1, summary.validation_mcc = await self._validate(status.model_version)
        f1, mcc = summary.validation_f1, summary.validation_mcc
        status.validation_f1 = f1
        await self.log(f"loop {status.loop}: validation F1 {f1:.3f} MCC {mcc:.3f} (baseline {status.baseline_f1:.3f})")
        await self.deps.store.drop_trajectories(status.run_id, status.loop)
        status.job_id, status.job_attempt, status.candidate_version = None, 0, None
        if status.loop + 1 >= status.request.loops:
            status.phase = "DONE"
        else:
            status.loop += 1
            status.interactions_spent = 0
            status.phase = "EXPLORE"

    # --- helpers ----------------------------------------------------------------------------
    def _rollout_context(self) -> RolloutContext:
        status = self.status
        assert status.model_version is not None
        # a random policy acts at random whatever the network (random_action_prob 1); it still needs
        # one for the values it logs, the seed's initial one
        policy = self.policy(self.policy_version if status.request.policy == "ppo" else "p0")
        return RolloutContext(
            env=self.deps.env,
            model=self.deps.model,
            loop=status.loop,
            seed=status.request.seed,
            policy=policy,
            model_version=status.model_version,
            random_action_prob=ppo_config(status).random_action_prob,
        )

    def _job_request(self, job_id: str) -> JobRequest:
        status = self.status
        request = status.request
        start: dict[str, object] = {"base_version": status.model_version}
        if status.loop == 0 and request.net_preset is not None:
            start = {"net_config": self._net_config()}
        return JobRequest(
            job_id=job_id,
            kind="both",
            replay_stream=status.replay_stream,
            epochs=request.epochs,
            precision=request.precision,
            train_workers=request.train_workers,
            seed=request.seed + status.loop,
            **start,  # type: ignore[arg-type]
        )

    def _net_config(self) -> dict[str, object]:
        request = self.status.request
        return {"preset": request.net_preset, **request.net_overrides}

    def _play_order(self, scenes: int) -> np.ndarray:
        """The order a loop plays its training scenes in (a function of the seed and the loop)."""
        return np.random.default_rng([self.status.request.seed, self.status.loop]).permutation(scenes)

    async def _trajectories(self) -> list[SceneTrajectory]:
        """The loop's trajectories in the order their scenes were played (GAE runs along it)."""
        raw = await self.deps.store.trajectories(self.status.run_id, self.status.loop)
        train, _ = await self.scenes()
        position = {train[index][0]: p for p, index in enumerate(self._play_order(len(train)))}
        return [SceneTrajectory.from_bytes(raw[k]) for k in sorted(raw, key=position.__getitem__)]

    async def _validate(self, version: str) -> tuple[float, float]:
        _, validation = await self.scenes()
        fraction = self.status.request.validation_budget_fraction
        return await validation_scores(self.deps.env, self.deps.model, validation, version, fraction)

    def _summary(self) -> LoopSummary:
        for summary in self.status.loops:
            if summary.loop == self.status.loop:
                return summary
        summary = LoopSummary(loop=self.status.loop, interactions=0, scenes=0, mean_reward=0.0)
        self.status.loops.append(summary)
        return summary

    def _eta(self) -> float | None:
        status = self.status
        finished = [s for s in status.loops if s.validation_f1 is not None]
        if not finished:
            return None
        per_loop = float(np.mean([s.explore_s + s.train_s + s.update_s for s in finished]))
        return max(0.0, per_loop * (status.request.loops - len(finished)))


def _update(
    agent: ActorCritic,
    optimizer: torch.optim.Optimizer,
    trajectories: list[SceneTrajectory],
    config: PPOConfig,
    seed: int,
) -> dict[str, float]:
    """One PPO update on a loop's trajectories, in play order (a worker thread runs it)."""
    transitions = [t for traj in trajectories for t in traj.transitions]
    buffer = RolloutBuffer(
        obs=[s for traj in trajectories for s in traj.states()],
        actions=[t.action for t in transitions],
        logprobs=torch.tensor([t.logprob for t in transitions]),
        rewards=torch.tensor([t.reward for t in transitions]),
        dones=torch.tensor([float(t.done) for t in transitions]),
        values=torch.tensor([t.value for t in transitions]),
    )
    return ppo_update(agent, optimizer, buffer, config, seed=seed)
