"""What the routes infer with: the loaded model versions, the promoted one, and the encoder-feature
cache. Numpy in, numpy out; no HTTP types beyond ``ApiError``.

Hot swap: a request takes a reference to a ``LoadedModel`` once and uses it to the end, so a
promotion (which only rebinds ``current`` after the new version is fully loaded) never fails or
mixes versions in a request in flight. Network calls run in fixed worker threads, off the event loop.
"""

from __future__ import annotations

import asyncio
import dataclasses
import hashlib
import threading
from collections import OrderedDict
from collections.abc import Awaitable, Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import anyio
import numpy as np

from services.common.errors import ApiError
from services.common.schemas.models import EdgeInit
from services.model.nets.config import NetConfig
from services.model.nets.predictor import Predictor
from services.model.store import ModelStore, UnknownVersion


@dataclass(frozen=True)
class LoadedModel:
    version: str
    trained: bool
    config: NetConfig
    predictor: Predictor


@dataclass(frozen=True)
class SceneArrays:
    """A scene as the networks take it: points [N, P, 3], centres [N, 3], scales [N], float32."""

    points: np.ndarray
    centres: np.ndarray
    scales: np.ndarray


@dataclass(frozen=True)
class EncodedScene:
    """Everything inference needs after the encoder: feats [N, F], R^b [N, N], centres, scales."""

    feats: np.ndarray
    binary_prior: np.ndarray
    centres: np.ndarray
    scales: np.ndarray

    @property
    def num_objects(self) -> int:
        return int(self.feats.shape[0])


def content_key(points: np.ndarray) -> str:
    """Cache key of an inline scene: a hash of its clouds (the only input of the encoder and R^b)."""
    return "sha256:" + hashlib.sha256(np.ascontiguousarray(points, dtype=np.float32).data).hexdigest()


def _bad(field: str, message: str) -> ApiError:
    return ApiError.for_field(422, "validation_error", field, message)


def check_scene(scene: SceneArrays, config: NetConfig, max_objects: int, where: str) -> SceneArrays:
    """Shapes the network can take, or a 422 naming the field. Returns float32 copies."""
    points, centres, scales = scene.points, scene.centres, scene.scales
    for name, array in (("points", points), ("centres", centres), ("scales", scales)):
        if array.dtype.kind != "f":
            raise _bad(f"{where}.{name}", f"must be floating point (FP32), got {array.dtype}")
        if array.size and not np.isfinite(array).all():
            raise _bad(f"{where}.{name}", "holds NaN or infinite values")
    if points.ndim != 3 or points.shape[1:] != (config.n_points, 3):
        raise _bad(f"{where}.points", f"shape must be [N, {config.n_points}, 3], got {list(points.shape)}")
    n = points.shape[0]
    if n < 1:
        raise _bad(f"{where}.points", "a scene needs at least one object")
    if n > max_objects:
        raise _bad(f"{where}.points", f"{n} objects is more than the maximum of {max_objects}")
    if centres.shape != (n, 3):
        raise _bad(f"{where}.centres", f"shape must be [{n}, 3], got {list(centres.shape)}")
    if scales.shape != (n,):
        raise _bad(f"{where}.scales", f"shape must be [{n}], got {list(scales.shape)}")
    if (scales <= 0).any():
        raise _bad(f"{where}.scales", "scales must be positive")
    if np.abs(points).max() > 10.0:
        raise _bad(f"{where}.points", "clouds must be zero-centred and unit-sized (|x| <= 10)")
    return SceneArrays(points.astype(np.float32), centres.astype(np.float32), scales.astype(np.float32))


def edge_config(config: NetConfig, edge_init: EdgeInit | None) -> NetConfig | None:
    """The version's config with a request's edge initialisation (None: the version's own)."""
    if edge_init is None:
        return None
    return dataclasses.replace(config, edge_init=edge_init.mode, gamma=edge_init.gamma or config.gamma)


def warm_up(predictor: Predictor) -> None:
    """One pass on a dummy two-object scene, so the first real request does not pay for first-call
    allocations and kernel selection (readiness waits for this)."""
    n_points = predictor.config.n_points
    rng = np.random.default_rng(0)
    points = rng.uniform(-0.5, 0.5, (2, n_points, 3)).astype(np.float32)
    feats = predictor.encode(points)
    centres, scales = np.zeros((2, 3), np.float32), np.ones(2, np.float32)
    rb = predictor.binary_prior(feats)
    predictor.posterior(feats, centres, scales, rb, {0: np.array([0.0, 1.0], np.float32)})


class FeatureCache:
    """LRU of (model version, scene key) -> EncodedScene, shared by the worker threads."""

    def __init__(self, entries: int) -> None:
        self.entries = entries
        self._items: OrderedDict[tuple[str, str], EncodedScene] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: tuple[str, str]) -> EncodedScene | None:
        with self._lock:
            item = self._items.get(key)
            if item is not None:
                self._items.move_to_end(key)
            return item

    def put(self, key: tuple[str, str], value: EncodedScene) -> None:
        if self.entries <= 0:
            return
        with self._lock:
            self._items[key] = value
            self._items.move_to_end(key)
            while len(self._items) > self.entries:
                self._items.popitem(last=False)


class ModelServing:
    def __init__(
        self,
        store: ModelStore,
        *,
        threads: int | None,
        max_loaded: int,
        cache_entries: int,
        concurrency: int,
    ) -> None:
        self.store = store
        self.threads = threads
        self.max_loaded = max_loaded
        self.cache = FeatureCache(cache_entries)
        self.current: LoadedModel | None = None
        self._loaded: OrderedDict[str, LoadedModel] = OrderedDict()
        self._load_lock = threading.Lock()
        # Fixed native threads for torch: the encoder's heavy passes on their own (so a posterior never
        # queues behind one), graphs on another; each warmed up where it will run.
        self._encoders = ThreadPoolExecutor(concurrency, thread_name_prefix="ifr-encode")
        self._graphs = ThreadPoolExecutor(1, thread_name_prefix="ifr-graph")

    def load_blocking(self, version: str) -> LoadedModel:
        """The version from memory or from the store (UnknownVersion if the store lacks it)."""
        with self._load_lock:
            model = self._loaded.get(version)
            if model is None:
                bundle = self.store.load(version)
                predictor = Predictor(bundle, threads=self.threads)
                for pool in (self._encoders, self._graphs):
                    pool.submit(warm_up, predictor).result()
                model = LoadedModel(version, bool(bundle.trained), bundle.config, predictor)
                self._loaded[version] = model
            self._loaded.move_to_end(version)
            while len(self._loaded) > self.max_loaded:
                # never evict the served version; pinned sessions reload theirs on demand
                oldest = next(v for v in self._loaded if self.current is None or v != self.current.version)
                del self._loaded[oldest]
            return model

    async def model(self, version: str | None = None) -> LoadedModel:
        if version is None:
            current = self.current
            if current is None:
                raise ApiError(503, "model_not_loaded", "no model version is loaded yet; see /readyz")
            return current
        loaded = self._loaded.get(version)
        if loaded is not None:
            return loaded
        try:
            return await anyio.to_thread.run_sync(self.load_blocking, version)
        except UnknownVersion:
            raise ApiError.for_field(
                404, "unknown_model_version", "model_version", f"no model version {version!r} in the store",
                detail="not in the store",
            ) from None

    async def promote(self, version: str) -> LoadedModel:
        """Load first, then point the store and this replica at it: requests never see a gap."""
        model = await self.model(version)
        await anyio.to_thread.run_sync(self.store.promote, version)
        self.current = model
        return model

    async def encode(
        self, model: LoadedModel, scene_key: str, fetch: Callable[[], Awaitable[SceneArrays]]
    ) -> tuple[EncodedScene, bool]:
        """The scene's features and R^b, from the cache when this version saw it; else fetch + encode.
        Returns (encoded, reused)."""
        key = (model.version, scene_key)
        cached = self.cache.get(key)
        if cached is not None:
            return cached, True
        scene = await fetch()

        def run() -> EncodedScene:
            feats = model.predictor.encode(scene.points)
            return EncodedScene(feats, model.predictor.binary_prior(feats), scene.centres, scene.scales)

        encoded = await asyncio.get_running_loop().run_in_executor(self._encoders, run)
        self.cache.put(key, encoded)
        return encoded, False

    async def scene_prior(
        self, model: LoadedModel, scene: EncodedScene, edge_init: EdgeInit | None = None
    ) -> np.ndarray:
        config = edge_config(model.config, edge_init)
        return await asyncio.get_running_loop().run_in_executor(
            self._graphs,
            model.predictor.scene_prior, scene.feats, scene.centres, scene.scales, scene.binary_prior, config,
        )

    async def posterior(
        self,
        model: LoadedModel,
        scene: EncodedScene,
        observed: dict[int, np.ndarray],
        edge_init: EdgeInit | None = None,
    ) -> np.ndarray:
        config = edge_config(model.config, edge_init)

        def run() -> np.ndarray:
            args = (scene.feats, scene.centres, scene.scales, scene.binary_prior)
            if not observed:
                return model.predictor.scene_prior(*args, config)
            return model.predictor.posterior(*args, observed, config)

        return await asyncio.get_running_loop().run_in_executor(self._graphs, run)

    def close(self) -> None:
        self._encoders.shutdown(wait=False, cancel_futures=True)
        self._graphs.shutdown(wait=False, cancel_futures=True)
