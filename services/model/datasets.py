"""In-memory training data of the model service: explored trajectories as ready tensors.

Neighbourhoods (FPS + ball query) are computed once per cloud here, so no epoch pays for them.
Nothing in this file touches Redis or HTTP; the job runner decodes replay data into Trajectory.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from services.model.nets.config import NetConfig
from services.model.nets.pointnet2 import Neighbourhoods, build_neighbourhoods


@dataclass
class Trajectory:
    """One explored episode of one scene."""

    scene_key: str
    points: np.ndarray  # [N, n_points, 3] float32, zero-centred unit-sized clouds
    centres: np.ndarray  # [N, 3] metres
    scales: np.ndarray  # [N]
    steps: list[tuple[int, np.ndarray]]  # (object index acted on, observed row bool [N]) in order


@dataclass
class SceneTensors:
    """A trajectory as tensors. rows: [m] objects acted on, in order; obs: [m, N] their rows (0/1)."""

    xyz: Tensor  # [N, P, 3]
    centres: Tensor  # [N, 3]
    scales: Tensor  # [N]
    nbhd: Neighbourhoods
    rows: Tensor  # [m] long
    obs: Tensor  # [m, N] float32

    @property
    def n(self) -> int:
        return int(self.xyz.shape[0])


def check_trajectory(traj: Trajectory, config: NetConfig) -> None:
    """ValueError naming the field if a trajectory cannot be trained on."""
    n = len(traj.points)
    if np.shape(traj.points) != (n, config.n_points, 3):
        raise ValueError(f"{traj.scene_key}: points must be [N, {config.n_points}, 3], got {np.shape(traj.points)}")
    if np.shape(traj.centres) != (n, 3) or np.shape(traj.scales) != (n,):
        raise ValueError(f"{traj.scene_key}: centres [N, 3] and scales [N] must match {n} objects")
    if not (np.isfinite(traj.points).all() and np.isfinite(traj.centres).all() and np.isfinite(traj.scales).all()):
        raise ValueError(f"{traj.scene_key}: non-finite values")
    for i, row in traj.steps:
        if not 0 <= int(i) < n or np.shape(row) != (n,):
            raise ValueError(f"{traj.scene_key}: step on object {i} with a row of shape {np.shape(row)}")


def to_tensors(traj: Trajectory, config: NetConfig) -> SceneTensors:
    check_trajectory(traj, config)
    xyz = torch.from_numpy(np.ascontiguousarray(traj.points, dtype=np.float32))
    rows = torch.tensor([int(i) for i, _ in traj.steps], dtype=torch.long)
    n = xyz.shape[0]
    obs = (
        torch.from_numpy(np.stack([np.asarray(r, dtype=np.float32) for _, r in traj.steps]))
        if traj.steps
        else torch.zeros(0, n)
    )
    return SceneTensors(
        xyz=xyz,
        centres=torch.from_numpy(np.asarray(traj.centres, dtype=np.float32)),
        scales=torch.from_numpy(np.asarray(traj.scales, dtype=np.float32)),
        nbhd=build_neighbourhoods(xyz, config),
        rows=rows,
        obs=obs,
    )


def heldout_split(trajectories: list[Trajectory], fraction: float = 0.15) -> tuple[list[int], list[int]]:
    """Deterministic split -> (train indices, held-out indices), independent of the seed.

    Holds out round(fraction * n) trajectories (at least one when n >= 2) with the smallest CRC32
    of "scene_key#position", so BR and SR hold out the same ones. With one trajectory nothing is
    held out and the caller evaluates on the training rows.
    """
    n = len(trajectories)
    if n < 2:
        return list(range(n)), []
    n_hold = max(1, round(fraction * n))
    keys = [zlib.crc32(f"{t.scene_key}#{k}".encode()) for k, t in enumerate(trajectories)]
    held = sorted(sorted(range(n), key=lambda k: keys[k])[:n_hold])
    return [k for k in range(n) if k not in held], held


def br_batches(
    scenes: list[SceneTensors], batch_size: int, rng: np.random.Generator
) -> Iterator[tuple[SceneTensors, Tensor, Tensor, Tensor]]:
    """Shuffled minibatches of observed pairs, each from one scene so its objects are encoded once.

    Yields (scene, trigger idx [P], responder idx [P], target [P]) with P <= batch_size, split into
    near-equal chunks (never a 1-pair batch when avoidable: BatchNorm needs two).
    """
    for s in rng.permutation(len(scenes)):
        scene = scenes[int(s)]
        m, n = scene.obs.shape
        if m == 0:
            continue
        trig = scene.rows.repeat_interleave(n)
        resp = torch.arange(n).repeat(m)
        target = scene.obs.reshape(-1)
        order = torch.from_numpy(rng.permutation(m * n))
        n_chunks = max(1, -(-m * n // batch_size))
        for chunk in np.array_split(order.numpy(), n_chunks):
            idx = torch.from_numpy(chunk)
            yield scene, trig[idx], resp[idx], target[idx]


def sr_batch(scene: SceneTensors) -> tuple[Tensor, Tensor, Tensor]:
    """Prior and posterior targets of one trajectory as one batch of B = m graphs.

    Graph t (0 <= t < m) has the rows of the first t interactions written in and is supervised on
    the rows of interactions t+1..m; t = 0 is the SR-Prior target (no rows written).
    Returns written [m, N] bool, supervised [m, N] bool, rows_full [N, N] (observed rows, 0 elsewhere).
    """
    m, n = scene.obs.shape
    rows_full = torch.zeros(n, n)
    rows_full[scene.rows] = scene.obs
    written = torch.zeros(m, n, dtype=torch.bool)
    supervised = torch.zeros(m, n, dtype=torch.bool)
    for t in range(m):
        written[t, scene.rows[:t]] = True
        supervised[t, scene.rows[t:]] = True
    # A row acted on twice could be both written and supervised; then it is only written.
    supervised &= ~written
    return written, supervised, rows_full
