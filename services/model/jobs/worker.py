"""``python -m services.model.jobs.worker``: one training job in its own process, off the service's
event loop. Reads its task (JSON) on stdin, writes JSON events on stdout, one per line:

    {"event": "log", "line": ...}          {"event": "epoch", <EpochProgress>}
    {"event": "done", "version": ...}      {"event": "stopped"}      {"event": "failed", "message": ...}

The runner turns these into the job record; the worker never writes the record itself, so a worker
whose service died cannot leave a job RUNNING. SIGTERM means "stop after the current batch".
"""

from __future__ import annotations

import asyncio
import json
import signal
import sys
import time
import traceback
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch

from services.common.redis_client import open_redis
from services.common.replay import ReplayRecord, group_trajectories
from services.common.schemas.models import JobRequest
from services.model.bundle import ModelBundle
from services.model.datasets import NeighbourhoodFiles, TrainingData, Trajectory
from services.model.jobs import replay_source
from services.model.jobs.replay_source import ReplaySnapshot
from services.model.parallel import train_br_parallel
from services.model.scene_source import EnvScenes
from services.model.serving import SceneArrays
from services.model.store import ModelStore, VersionMeta, new_version_name, requested_net_config
from services.model.training import EpochReport, resolve_precision, train_br, train_sr
from services.nets.fast import tune_allocator

NEIGHBOURHOODS_DIR = "cache/neighbourhoods"
"""Under the store: neighbourhoods of every cloud a job has trained on, reused by the next loop's job."""


@dataclass
class WorkerTask:
    job_id: str
    request: dict[str, Any]
    base: str | None
    store: str
    redis_url: str
    env_url: str
    auth_secret: str
    threads: int | None


class SetupError(Exception):
    """A job that cannot start; the message is what the job record will say."""


_stop = False


def _emit(event: str, **fields: Any) -> None:
    print(json.dumps({"event": event, **fields}), flush=True)


def _log(line: str) -> None:
    _emit("log", line=line)


def _on_sigterm(*_: object) -> None:
    global _stop
    _stop = True


async def claim_replay(task: WorkerTask, stream: str) -> ReplaySnapshot:
    """All replay so far, new entries delivered to this job through the consumer group."""
    redis = open_redis(task.redis_url)
    try:
        snapshot = await replay_source.claim(redis, stream, consumer=task.job_id)
    finally:
        await redis.aclose()
    if not snapshot.records:
        raise SetupError(f"replay stream {stream!r} is empty or does not exist")
    _log(f"replay up to {snapshot.upto}: {len(snapshot.records)} records, {snapshot.delivered} new to the group")
    return snapshot


async def acknowledge_replay(task: WorkerTask, snapshot: ReplaySnapshot) -> int:
    redis = open_redis(task.redis_url)
    try:
        return await replay_source.acknowledge(redis, snapshot)
    finally:
        await redis.aclose()


async def load_trajectories(task: WorkerTask, records: list[ReplayRecord]) -> list[Trajectory]:
    """The records' episodes with their scenes' clouds from the env service."""
    groups = group_trajectories(records)
    env = EnvScenes(task.env_url, task.auth_secret)
    scenes: dict[str, SceneArrays] = {}
    try:
        for scene_id in sorted({scene for scene, _ in groups}):
            scenes[scene_id] = await env.fetch(scene_id)
    except Exception as exc:
        raise SetupError(f"could not fetch scene clouds from the env service: {exc}") from None
    finally:
        await env.aclose()
    _log(f"read {len(records)} records, {len(groups)} episodes over {len(scenes)} scenes")
    return [_trajectory(scene_id, episode, steps, scenes[scene_id]) for (scene_id, episode), steps in groups.items()]


def _trajectory(scene_id: str, episode: str, steps: list[ReplayRecord], scene: SceneArrays) -> Trajectory:
    n = scene.points.shape[0]
    if any(r.num_objects != n for r in steps):
        raise SetupError(f"episode {episode}: records say {steps[0].num_objects} objects, scene {scene_id} has {n}")
    return Trajectory(
        scene_key=f"{scene_id}/{episode}",
        points=scene.points,
        centres=scene.centres,
        scales=scene.scales,
        steps=[(r.object_id, r.row()) for r in steps],
    )


def starting_bundle(task: WorkerTask, request: JobRequest, store: ModelStore) -> ModelBundle:
    if request.net_config is not None:
        try:
            config = requested_net_config(request.net_config)
        except (TypeError, ValueError) as exc:
            raise SetupError(f"net_config: {exc}") from None
        return ModelBundle.random_init(config, seed=request.seed)
    if task.base is None:
        raise SetupError("no base version: promote one or give net_config")
    return store.load(task.base)


def train(bundle: ModelBundle, data: TrainingData, request: JobRequest) -> list[EpochReport]:
    def on_epoch(report: EpochReport) -> None:
        _emit("epoch", **{k: float(v) if isinstance(v, np.floating) else v for k, v in vars(report).items()})
        _log(
            f"{report.stage} epoch {report.epoch}/{report.epochs}: loss {report.loss:.4f} "
            f"held-out P {report.heldout_precision:.3f} R {report.heldout_recall:.3f}"
        )

    common: dict[str, Any] = dict(
        epochs=request.epochs,
        seed=request.seed,
        lr=request.lr,
        weight_decay=request.weight_decay,
        on_epoch=on_epoch,
        should_stop=lambda: _stop,
    )
    reports: list[EpochReport] = []
    if request.kind in ("br", "both"):
        precision = resolve_precision(request.precision)
        where = "in this process" if request.train_workers == 1 else f"on {request.train_workers} Ray Train workers"
        _log(f"BR precision {precision} (asked: {request.precision}), {where}")
        fit = train_br if request.train_workers == 1 else partial(train_br_parallel, workers=request.train_workers)
        reports += fit(
            bundle,
            data,
            scenes_per_step=request.scenes_per_step,
            batch_size=request.batch_size,
            precision=precision,
            **common,
        )
    if request.kind in ("sr", "both") and not _stop:
        reports += train_sr(bundle, data, **common)
    return reports


def final_metrics(reports: list[EpochReport]) -> dict[str, float]:
    """The last epoch's loss and held-out figures, and each stage's last held-out F1."""
    if not reports:
        return {}
    last = reports[-1]
    metrics = {
        "loss": float(last.loss),
        "heldout_precision": float(last.heldout_precision),
        "heldout_recall": float(last.heldout_recall),
    }
    for report in reports:  # later epochs overwrite earlier ones
        metrics[f"{report.stage}_heldout_f1"] = float(report.heldout_f1)
    return metrics


def run(task: WorkerTask) -> None:
    request = JobRequest.model_validate(task.request)
    store = ModelStore(Path(task.store))
    try:
        bundle = starting_bundle(task, request, store)
        snapshot = asyncio.run(claim_replay(task, request.replay_stream))
        trajectories = asyncio.run(load_trajectories(task, snapshot.records))
        started = time.perf_counter()
        data = TrainingData.build(trajectories, bundle.config, NeighbourhoodFiles(store.root / NEIGHBOURHOODS_DIR))
        _log(f"{data.pool.size} distinct clouds sampled and grouped in {time.perf_counter() - started:.1f} s")
    except SetupError as exc:
        _emit("failed", message=f"setup failed: {exc}")
        return
    except Exception as exc:
        _emit("failed", message=f"setup failed: {exc.__class__.__name__}: {exc}")
        return
    reports = train(bundle, data, request)
    if _stop:
        _emit("stopped")
        return
    meta = VersionMeta(
        version=new_version_name("job"),
        trained=True,
        created_at=time.time(),
        parent=None if request.net_config is not None else task.base,
        job_id=task.job_id,
        config=bundle.config.to_dict(),
        metrics=(metrics := final_metrics(reports)),
        card={
            "heldout": {k: v for k, v in metrics.items() if k.startswith("heldout") or k.endswith("_f1")},
            "training_command": f"POST /v1/jobs {request.model_dump_json(exclude_none=True)}",
            # what "auto" meant on the machine that trained: results built on this version can say
            "br_precision": resolve_precision(request.precision) if request.kind in ("br", "both") else None,
            "replay": {"stream": snapshot.stream, "upto": snapshot.upto, "records": len(snapshot.records)},
        },
    )
    bundle.extra = {"job_id": task.job_id}
    store.add(bundle, meta)
    acked = asyncio.run(acknowledge_replay(task, snapshot))
    _log(f"acknowledged {acked} replay entries up to {snapshot.upto}")
    _emit("done", version=meta.version, replay_upto=snapshot.upto, replay_records=len(snapshot.records), acked=acked)


def main() -> None:
    signal.signal(signal.SIGTERM, _on_sigterm)
    task = WorkerTask(**json.loads(sys.stdin.readline()))
    # Every step allocates and frees MB-sized activations; glibc's default returns them to the OS
    # and the next step faults them back in (16k-28k page faults per step): x1.1 BR training
    # throughput with this (bench/bench_allocator.py prints the pair).
    tune_allocator()
    if task.threads:
        torch.set_num_threads(task.threads)
    try:
        run(task)
    except Exception as exc:
        traceback.print_exc()
        _emit("failed", message=f"{exc.__class__.__name__}: {exc}")
        sys.exit(1)


if __name__ == "__main__":
    main()
