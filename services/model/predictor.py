"""Inference over a ModelBundle: numpy in, numpy out. Knows nothing about HTTP or Redis.

Shapes are checked here (ValueError naming the argument) so nothing reaches a network that it
cannot take; callers map ValueError to their own error responses. Thread-safe: no mutable state
after construction, every call runs under torch.inference_mode().
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

import numpy as np
import torch
from torch import Tensor

from services.model.bundle import ModelBundle
from services.nets.config import NetConfig
from services.nets.edges import edges_from_config, write_observed_rows
from services.nets.fast import FastEncoder, ObjectShards, bf16_supported, precision_dtypes, tune_allocator
from services.nets.pointnet2 import Neighbourhoods, build_neighbourhoods


def _array(name: str, value: np.ndarray, shape: tuple[int | None, ...]) -> Tensor:
    """float32 tensor of an array after checking its shape (None = any) and finiteness."""
    arr = np.asarray(value, dtype=np.float32)
    if arr.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, arr.shape, strict=True)):
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: contains NaN or infinite values")
    return torch.from_numpy(np.ascontiguousarray(arr))


class NeighbourhoodCache:
    """LRU of per-object neighbourhoods (FPS + ball query), keyed by a hash of the cloud's bytes.

    They depend only on the cloud and the sampling config, never on weights: one cache serves every
    model version (after a promotion only the MLPs rerun), and every scene that reuses a shape.
    About 130 kB per object at the paper's config. Thread-safe.
    """

    def __init__(self, max_objects: int = 1024) -> None:
        self.max_objects = max_objects
        self._lru: OrderedDict[tuple, list[tuple[Tensor, Tensor]]] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = self.misses = 0

    def get(self, xyz: Tensor, config: NetConfig) -> Neighbourhoods:
        """xyz: [N, P, 3] float32 -> Neighbourhoods of the N objects (computing only the missing)."""
        geom = (config.n_points, config.sa_npoints, config.sa_radii, config.sa_nsample)
        keys = [(geom, hashlib.blake2b(obj.numpy().tobytes(), digest_size=16).digest()) for obj in xyz]
        with self._lock:
            found = [self._lru.get(k) for k in keys]
        missing = [i for i, f in enumerate(found) if f is None]
        if missing:
            nb = build_neighbourhoods(xyz[missing], config)
            for row, i in enumerate(missing):
                found[i] = [(c[row], g[row]) for c, g in zip(nb.centres, nb.groups, strict=True)]
        with self._lock:
            self.hits += len(keys) - len(missing)
            self.misses += len(missing)
            for k, f in zip(keys, found, strict=True):
                self._lru[k] = f  # type: ignore[assignment]
                self._lru.move_to_end(k)
            while len(self._lru) > self.max_objects:
                self._lru.popitem(last=False)
        levels = range(len(config.sa_npoints))
        return Neighbourhoods(
            [torch.stack([f[lv][0] for f in found]) for lv in levels],  # type: ignore[index]
            [torch.stack([f[lv][1] for f in found]) for lv in levels],  # type: ignore[index]
        )


SHARED_NEIGHBOURHOODS = NeighbourhoodCache()
"""The process-wide cache Predictors use unless given another (or None to disable)."""


class Predictor:
    """Prior and posterior graphs of one model version.

    precision of the encoder's matmuls: "bfloat16" (default where the CPU has native bf16),
    "float32", or "mixed" (float32 for the first half of the levels, bfloat16 after); the pair
    head and SR-Net always run in float32 (they are cheap). bench/bench_model.py reports each one's
    accuracy against the float32 reference.
    neighbourhoods: the cache of per-cloud sampling and grouping (None: recompute every call).
    threads: CPU threads for encoding (default torch's); objects are sharded over that many
    single-threaded workers (services/nets/fast.py ObjectShards) rather than one call with intra-op threads.
    tune_malloc: let glibc keep freed memory for reuse (services/nets/fast.py tune_allocator; process-wide).
    The encoder's weights are folded into a snapshot here: after changing the bundle's weights,
    build a new Predictor.
    """

    def __init__(
        self,
        bundle: ModelBundle,
        threads: int | None = None,
        precision: str | None = None,
        neighbourhoods: NeighbourhoodCache | None = SHARED_NEIGHBOURHOODS,
        tune_malloc: bool = True,
    ):
        if precision is None:
            precision = "bfloat16" if bf16_supported() else "float32"
        self.precision = precision
        self.fast_encoder = FastEncoder(
            bundle.br.encoder, dtype=precision_dtypes(precision, len(bundle.config.sa_mlps))
        )
        self.bundle = bundle
        self.config = bundle.config
        bundle.br.eval()
        bundle.sr.eval()
        if tune_malloc:
            tune_allocator()
        self.neighbourhoods = neighbourhoods
        if threads is not None:
            torch.set_num_threads(threads)
        n_workers = threads if threads is not None else torch.get_num_threads()
        self.shards = ObjectShards(n_workers) if n_workers > 1 else None
        # Small calls get their own single-threaded worker, so a posterior never waits behind an encode.
        self.small_worker = ObjectShards(1)

    @property
    def version(self) -> str:
        return self.bundle.version

    @torch.inference_mode()
    def encode(self, points: np.ndarray) -> np.ndarray:
        """points: float32 [N, n_points, 3] (zero-centred, unit-sized) -> features float32 [N, feat_dim]."""
        xyz = _array("points", points, (None, self.config.n_points, 3))
        if xyz.shape[0] == 0:
            return np.zeros((0, self.config.feat_dim), dtype=np.float32)
        if self.shards is None or xyz.shape[0] < 2:
            return self._encode(xyz).numpy()
        return self.shards.map(self._encode, xyz).numpy()

    def _encode(self, xyz: Tensor) -> Tensor:
        """[n, P, 3] -> [n, F]: sampling and grouping (cached if enabled), then the fast encoder."""
        cache = self.neighbourhoods
        nbhd = build_neighbourhoods(xyz, self.config) if cache is None else cache.get(xyz, self.config)
        return self.fast_encoder(xyz, nbhd)

    def _feats(self, feats: np.ndarray) -> Tensor:
        return _array("feats", feats, (None, self.config.feat_dim))

    def _small(self, fn: Callable[..., np.ndarray], *args: Any) -> np.ndarray:
        """Run a small network call on the single-threaded worker: a few ms of tiny ops gain nothing
        from intra-op threads and, on a busy machine, lose tens of ms to their barriers."""
        return self._submit_small(fn, *args).result()

    def _submit_small(self, fn: Callable[..., np.ndarray], *args: Any) -> Future[np.ndarray]:
        def run() -> np.ndarray:
            with torch.inference_mode():
                return fn(*args)

        return self.small_worker.pool.submit(run)

    def binary_prior(self, feats: np.ndarray) -> np.ndarray:
        """feats [N, F] -> R^b float32 [N, N], entry (i, j): does acting on i change j."""
        return self._small(self._binary_prior, feats)

    def scene_prior(self, feats, centres, scales, rb, edges: NetConfig | None = None) -> np.ndarray:
        """feats [N, F], centres [N, 3], scales [N], rb [N, N] -> R^s float32 [N, N].
        edges: a config whose edge fields replace the version's (the edge-initialisation ablation)."""
        return self._small(self._scene_prior, feats, centres, scales, rb, edges or self.config)

    def posterior(
        self, feats, centres, scales, rb, observed: dict[int, np.ndarray], edges: NetConfig | None = None
    ) -> np.ndarray:
        """As scene_prior, with observed rows {i: e_i [N] (0/1 or bool)} written into the edges.

        Returns R^(t) float32 [N, N] whose observed rows equal the observations exactly.
        """
        return self._small(self._posterior, feats, centres, scales, rb, observed, edges or self.config)

    def submit_posterior(
        self, feats, centres, scales, rb, observed: dict[int, np.ndarray], edges: NetConfig | None = None
    ) -> Future[np.ndarray]:
        """``posterior`` on the single-threaded worker, not waited for: an event loop awaits it with
        ``asyncio.wrap_future`` instead of holding a thread of its own while it runs."""
        return self._submit_small(self._posterior, feats, centres, scales, rb, observed, edges or self.config)

    def submit_scene_prior(self, feats, centres, scales, rb, edges: NetConfig | None = None) -> Future[np.ndarray]:
        """``scene_prior`` on the single-threaded worker, not waited for."""
        return self._submit_small(self._scene_prior, feats, centres, scales, rb, edges or self.config)

    def _binary_prior(self, feats: np.ndarray) -> np.ndarray:
        f = self._feats(feats)
        return torch.sigmoid(self.bundle.br.pairs(f)).numpy()

    def _scene(self, feats, centres, scales, rb) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        f = self._feats(feats)
        n = f.shape[0]
        c = _array("centres", centres, (n, 3))
        s = _array("scales", scales, (n,))
        r = _array("rb", rb, (n, n))
        return f, c, s, r

    def _scene_prior(self, feats, centres, scales, rb, edge_config: NetConfig) -> np.ndarray:
        f, c, s, r = self._scene(feats, centres, scales, rb)
        edges = edges_from_config(r, c, edge_config)
        return torch.sigmoid(self.bundle.sr(f[None], c[None], s[None], edges[None]))[0].numpy()

    def _posterior(
        self, feats, centres, scales, rb, observed: dict[int, np.ndarray], edge_config: NetConfig
    ) -> np.ndarray:
        f, c, s, r = self._scene(feats, centres, scales, rb)
        n = f.shape[0]
        mask, rows = _observed_tensors(observed, n)
        edges = write_observed_rows(edges_from_config(r, c, edge_config), mask, rows)
        out = torch.sigmoid(self.bundle.sr(f[None], c[None], s[None], edges[None]))[0]
        return write_observed_rows(out, mask, rows).numpy()


def _observed_tensors(observed: dict[int, np.ndarray], n: int) -> tuple[Tensor, Tensor]:
    """Observed rows {i: e_i [N] 0/1} -> (row mask [N] bool, rows [N, N]), checked in one pass each
    (a session posts one row per step, so a late step carries dozens of them)."""
    mask = torch.zeros(n, dtype=torch.bool)
    rows = torch.zeros(n, n)
    if not observed:
        return mask, rows
    index = [int(i) for i in observed]
    bad = [i for i in index if not 0 <= i < n]
    if bad:
        raise ValueError(f"observed: object index {bad[0]} out of range for {n} objects")
    values = [np.asarray(row, dtype=np.float32) for row in observed.values()]
    for i, e in zip(index, values, strict=True):
        if e.shape != (n,):
            raise ValueError(f"observed[{i}]: expected shape ({n},), got {e.shape}")
    stacked = np.stack(values)
    if not bool(((stacked == 0) | (stacked == 1)).all()):
        first = index[int(np.flatnonzero(((stacked != 0) & (stacked != 1)).any(axis=1))[0])]
        raise ValueError(f"observed[{first}]: entries must be 0 or 1")
    mask[index] = True
    rows[index] = torch.from_numpy(stacked)
    return mask, rows
