"""In-memory training data of the model service: explored trajectories as ready tensors.

Each distinct object cloud is stored, sampled and grouped once (`CloudPool`): a scene's episodes of
every loop share its clouds, and benchmark scenes share many shapes (bathroom train: 7,507 objects,
1,653 distinct clouds). BR learns from rows, which are a function of the scene, so all episodes of
one scene merge into one `SceneRows`; SR learns from the order of each episode (`Episode`).
Neighbourhoods can persist across jobs in a `NeighbourhoodFiles` directory (the same cloud gets the
same neighbourhoods in the next loop's job). Nothing here touches Redis or HTTP.
"""

from __future__ import annotations

import hashlib
import json
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file
from torch import Tensor

from services.nets.config import NetConfig
from services.nets.pointnet2 import Neighbourhoods, build_neighbourhoods


@dataclass
class Trajectory:
    """One explored episode of one scene; ``scene_key`` is ``<scene_id>`` or ``<scene_id>/<episode>``."""

    scene_key: str
    points: np.ndarray  # [N, n_points, 3] float32, zero-centred unit-sized clouds
    centres: np.ndarray  # [N, 3] metres
    scales: np.ndarray  # [N]
    steps: list[tuple[int, np.ndarray]]  # (object index acted on, observed row bool [N]) in order

    @property
    def scene_id(self) -> str:
        return self.scene_key.split("/", 1)[0]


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


def sampling_key(config: NetConfig) -> str:
    """What neighbourhoods depend on besides the cloud: the sampling fields of the config."""
    geom = [config.n_points, list(config.sa_npoints), list(config.sa_radii), config.sa_nsample]
    return hashlib.blake2b(json.dumps(geom).encode(), digest_size=8).hexdigest()


def cloud_key(cloud: np.ndarray) -> str:
    return hashlib.blake2b(np.ascontiguousarray(cloud, dtype=np.float32).tobytes(), digest_size=16).hexdigest()


class NeighbourhoodFiles:
    """Neighbourhoods on disk, one safetensors file per (sampling config, cloud), int16 indices
    (clouds have < 32,768 points). A miss is computed and written; files are never invalidated
    because their name is a hash of everything they depend on."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)

    def get(self, xyz: Tensor, keys: list[str], config: NetConfig) -> Neighbourhoods:
        """xyz [U, P, 3] with one key per cloud -> Neighbourhoods [U, ...] (int32)."""
        folder = self.root / sampling_key(config)
        folder.mkdir(parents=True, exist_ok=True)
        found: list[dict[str, Tensor] | None] = []
        for key in keys:
            try:
                found.append(load_file(str(folder / f"{key}.safetensors")))
            except (FileNotFoundError, OSError, ValueError):
                found.append(None)
        missing = [i for i, f in enumerate(found) if f is None]
        if missing:
            built = build_neighbourhoods(xyz[missing], config)
            for row, i in enumerate(missing):
                tensors = {f"c{lv}": c[row].short().contiguous() for lv, c in enumerate(built.centres)}
                tensors.update({f"g{lv}": g[row].short().contiguous() for lv, g in enumerate(built.groups)})
                tmp = folder / f".{keys[i]}.{np.random.default_rng().integers(1 << 30)}.tmp"
                save_file(tensors, str(tmp))
                tmp.replace(folder / f"{keys[i]}.safetensors")
                found[i] = tensors
        levels = range(len(config.sa_npoints))
        return Neighbourhoods(
            [torch.stack([f[f"c{lv}"] for f in found if f is not None]).int() for lv in levels],
            [torch.stack([f[f"g{lv}"] for f in found if f is not None]).int() for lv in levels],
        )


@dataclass
class CloudPool:
    """The distinct clouds of a training set: xyz [U, P, 3] and their Neighbourhoods [U, ...]."""

    xyz: Tensor
    nbhd: Neighbourhoods

    @property
    def size(self) -> int:
        return int(self.xyz.shape[0])


@dataclass
class SceneRows:
    """BR data of one scene: every object row observed in any of its episodes.

    clouds [N] long (rows of the pool), rows [m] distinct objects acted on, obs [m, N] 0/1."""

    scene_id: str
    clouds: Tensor
    rows: Tensor
    obs: Tensor

    @property
    def n(self) -> int:
        return int(self.clouds.shape[0])


@dataclass
class Episode(SceneRows):
    """SR data of one trajectory: rows in the order acted on (repeats kept); its scene's geometry."""

    centres: Tensor  # [N, 3]
    scales: Tensor  # [N]


@dataclass
class TrainingData:
    """A job's data, built once and shared by BR and SR training; split by scene (never leaks)."""

    pool: CloudPool
    scenes: list[SceneRows]
    held_scenes: list[SceneRows]
    episodes: list[Episode]
    held_episodes: list[Episode]

    @classmethod
    def build(
        cls, trajectories: list[Trajectory], config: NetConfig, files: NeighbourhoodFiles | None = None
    ) -> TrainingData:
        if not trajectories:
            raise ValueError("no trajectories to train on")
        for traj in trajectories:
            check_trajectory(traj, config)
        pool, cloud_ids = _pool(trajectories, config, files)
        episodes = [_episode(t, ids) for t, ids in zip(trajectories, cloud_ids, strict=True)]
        scenes = _merge_rows(episodes)
        held_ids = set(heldout_scenes(sorted(scenes)))
        train_scenes = [s for k, s in sorted(scenes.items()) if k not in held_ids]
        if not any(s.rows.numel() and s.n >= 2 for s in train_scenes):
            raise ValueError("no observed rows of scenes with two or more objects to train on")
        held_scenes = [s for k, s in sorted(scenes.items()) if k in held_ids]
        train_eps = [e for e in episodes if e.scene_id not in held_ids and e.rows.numel()]
        held_eps = [e for e in episodes if e.scene_id in held_ids and e.rows.numel()]
        # one scene only: nothing is held out, the caller evaluates on the training data
        return cls(pool, train_scenes, held_scenes or train_scenes, train_eps, held_eps or train_eps)


def _pool(
    trajectories: list[Trajectory], config: NetConfig, files: NeighbourhoodFiles | None
) -> tuple[CloudPool, list[Tensor]]:
    index: dict[str, int] = {}
    clouds: list[np.ndarray] = []
    per_traj = []
    for traj in trajectories:
        ids = []
        for cloud in np.asarray(traj.points, dtype=np.float32):
            key = cloud_key(cloud)
            if key not in index:
                index[key] = len(clouds)
                clouds.append(cloud)
            ids.append(index[key])
        per_traj.append(torch.tensor(ids, dtype=torch.long))
    xyz = torch.from_numpy(np.ascontiguousarray(np.stack(clouds)))
    nbhd = files.get(xyz, list(index), config) if files is not None else build_neighbourhoods(xyz, config)
    return CloudPool(xyz, nbhd), per_traj


def _episode(traj: Trajectory, clouds: Tensor) -> Episode:
    n = clouds.shape[0]
    rows = torch.tensor([int(i) for i, _ in traj.steps], dtype=torch.long)
    obs = (
        torch.from_numpy(np.stack([np.asarray(r, dtype=np.float32) for _, r in traj.steps]))
        if traj.steps
        else torch.zeros(0, n)
    )
    centres = torch.from_numpy(np.asarray(traj.centres, dtype=np.float32))
    return Episode(traj.scene_id, clouds, rows, obs, centres, torch.from_numpy(np.asarray(traj.scales, np.float32)))


def _merge_rows(episodes: list[Episode]) -> dict[str, SceneRows]:
    """Scene id -> the union of its episodes' rows (a row acted on twice: its latest observation)."""
    by_scene: dict[str, tuple[Tensor, dict[int, Tensor]]] = {}
    for ep in episodes:
        clouds, rows = by_scene.setdefault(ep.scene_id, (ep.clouds, {}))
        if not torch.equal(clouds, ep.clouds):
            raise ValueError(f"{ep.scene_id}: episodes of one scene id have different clouds")
        for i, row in zip(ep.rows.tolist(), ep.obs, strict=True):
            rows[i] = row
    out = {}
    for scene_id, (clouds, rows) in by_scene.items():
        order = sorted(rows)
        obs = torch.stack([rows[i] for i in order]) if order else torch.zeros(0, clouds.shape[0])
        out[scene_id] = SceneRows(scene_id, clouds, torch.tensor(order, dtype=torch.long), obs)
    return out


def heldout_scenes(scene_ids: list[str], fraction: float = 0.15) -> list[str]:
    """Deterministic held-out scenes, independent of the seed: the round(fraction * n) (at least one
    when n >= 2) with the smallest CRC32 of their id, so BR and SR hold out the same ones and a
    scene's episodes of every loop stay on one side."""
    ids = sorted(set(scene_ids))
    if len(ids) < 2:
        return []
    n_hold = max(1, round(fraction * len(ids)))
    return sorted(sorted(ids, key=lambda s: zlib.crc32(s.encode()))[:n_hold])


def scene_steps(scenes: list[SceneRows], per_step: int, rng: np.random.Generator) -> list[list[SceneRows]]:
    """An epoch's optimiser steps: the scenes with rows, shuffled, in groups of ``per_step``."""
    order = [scenes[int(k)] for k in rng.permutation(len(scenes)) if scenes[int(k)].rows.numel()]
    return [order[k : k + per_step] for k in range(0, len(order), per_step)]


def sr_batch(episode: Episode) -> tuple[Tensor, Tensor, Tensor]:
    """Prior and posterior targets of one trajectory as one batch of B = m graphs.

    Graph t (0 <= t < m) has the rows of the first t interactions written in and is supervised on
    the rows of interactions t+1..m; t = 0 is the SR-Prior target (no rows written).
    Returns written [m, N] bool, supervised [m, N] bool, rows_full [N, N] (observed rows, 0 elsewhere).
    """
    m, n = episode.obs.shape
    rows_full = torch.zeros(n, n)
    rows_full[episode.rows] = episode.obs
    written = torch.zeros(m, n, dtype=torch.bool)
    supervised = torch.zeros(m, n, dtype=torch.bool)
    for t in range(m):
        written[t, episode.rows[:t]] = True
        supervised[t, episode.rows[t:]] = True
    # A row acted on twice could be both written and supervised; then it is only written.
    supervised &= ~written
    return written, supervised, rows_full
