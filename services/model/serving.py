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

from services.common.calibration import Calibration
from services.common.errors import ApiError
from services.common.schemas.models import EdgeInit
from services.model.predictor import Predictor
from services.model.store import ModelStore, UnknownVersion
from services.nets.config import NetConfig


@dataclass(frozen=True)
class LoadedModel:
    version: str
    trained: bool
    config: NetConfig
    predictor: Predictor
    prior_map: Calibration = Calibration()  # the version's calibration of R^s (identity: none fitted)
    posterior_map: Calibration = Calibration()
    rule: str = "uncertainty"  # the picking rule its card chose on validation scenes (the paper's if none)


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
        self.current: LoadedModel | None = None  # the default: answers scenes without a specialist
        self.routes: dict[str, LoadedModel] = {}  # room type -> its specialist
        self._loaded: OrderedDict[str, LoadedModel] = OrderedDict()
        self._load_lock = threading.Lock()
        # Fixed native threads for torch: the encoder's heavy passes on their own, warmed up where they
        # will run; graphs (priors, posteriors) run on each predictor's single-threaded worker, so a
        # posterior never queues behind an encode.
        self._encoders = ThreadPoolExecutor(concurrency, thread_name_prefix="ifr-encode")

    def load_blocking(self, version: str) -> LoadedModel:
        """The version from memory or from the store (UnknownVersion if the store lacks it)."""
        with self._load_lock:
            model = self._loaded.get(version)
            if model is None:
                bundle = self.store.load(version)
                predictor = Predictor(bundle, threads=self.threads)
                self._encoders.submit(warm_up, predictor).result()
                card = self.store.meta(version).card or {}
                calibration = card.get("calibration") or {}
                model = LoadedModel(
                    version,
                    bool(bundle.trained),
                    bundle.config,
                    predictor,
                    Calibration.from_dict(calibration.get("prior")),
                    Calibration.from_dict(calibration.get("posterior")),
                    str((card.get("validation") or {}).get("rule") or "uncertainty"),
                )
                self._loaded[version] = model
            self._loaded.move_to_end(version)
            while len(self._loaded) > self.max_loaded:
                # never evict a served version; pinned sessions reload theirs on demand
                served = {m.version for m in [self.current, *self.routes.values()] if m is not None}
                oldest = next((v for v in self._loaded if v not in served), None)
                if oldest is None:
                    break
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
                404,
                "unknown_model_version",
                "model_version",
                f"no model version {version!r} in the store",
                detail="not in the store",
            ) from None

    async def routed(self, version: str | None, room_type: str | None) -> tuple[LoadedModel, str]:
        """The model that answers a request, and the route that chose it: ``pinned`` (the request named
        a version), the room type (its specialist), or ``default``."""
        if version is not None:
            return await self.model(version), "pinned"
        if room_type is not None and room_type in self.routes:
            return self.routes[room_type], room_type
        return await self.model(None), "default"

    def load_served(self) -> None:
        """This replica serves what the store says: the default and every room type's specialist."""
        default = self.store.promoted()
        self.current = self.load_blocking(default) if default is not None else None
        self.routes = {room: self.load_blocking(v) for room, v in self.store.routes().items()}

    async def promote(
        self, version: str, *, room_type: str | None = None, by: str = "system", why: str = ""
    ) -> LoadedModel:
        """Load first, then point the store and this replica at it: requests never see a gap."""
        model = await self.model(version)
        await anyio.to_thread.run_sync(lambda: self.store.promote(version, room_type=room_type, by=by, why=why))
        self._serve(model, room_type)
        return model

    async def rollback(self, *, room_type: str | None = None, by: str = "system", why: str = "") -> LoadedModel:
        promotion = await anyio.to_thread.run_sync(lambda: self.store.rollback(room_type=room_type, by=by, why=why))
        model = await self.model(promotion.version)
        self._serve(model, room_type)
        return model

    def _serve(self, model: LoadedModel, room_type: str | None) -> None:
        if room_type is None:
            self.current = model
        else:
            self.routes = {**self.routes, room_type: model}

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
        self, model: LoadedModel, scene: EncodedScene, edge_init: EdgeInit | None = None, *, raw: bool = False
    ) -> np.ndarray:
        """R^s, calibrated by the version's prior map unless ``raw``."""
        config = edge_config(model.config, edge_init)
        args = (scene.feats, scene.centres, scene.scales, scene.binary_prior)
        prior = await asyncio.wrap_future(model.predictor.submit_scene_prior(*args, config))
        return prior if raw else model.prior_map.apply(prior)

    async def posterior(
        self,
        model: LoadedModel,
        scene: EncodedScene,
        observed: dict[int, np.ndarray],
        edge_init: EdgeInit | None = None,
        *,
        raw: bool = False,
    ) -> np.ndarray:
        """The posterior given ``observed`` (the prior, with none), calibrated unless ``raw``: with no
        row observed yet it is the prior, and takes the prior's map."""
        if not observed:
            return await self.scene_prior(model, scene, edge_init, raw=raw)
        config = edge_config(model.config, edge_init)
        args = (scene.feats, scene.centres, scene.scales, scene.binary_prior)
        # awaited on the predictor's own worker: no thread of this service waits while it runs
        posterior = await asyncio.wrap_future(model.predictor.submit_posterior(*args, observed, config))
        return posterior if raw else model.posterior_map.apply(posterior)

    def forget(self, version: str) -> None:
        """Drop ``version`` from memory (its card changed): the next use loads it again, and a served
        one is reloaded at once."""
        with self._load_lock:
            self._loaded.pop(version, None)  # encodings stay cached: calibration maps only R^s and posteriors
        if self.current is not None and self.current.version == version:
            self.current = self.load_blocking(version)
        for room, model in list(self.routes.items()):
            if model.version == version:
                self.routes = {**self.routes, room: self.load_blocking(version)}

    def close(self) -> None:
        self._encoders.shutdown(wait=False, cancel_futures=True)
