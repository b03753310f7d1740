"""Loaded scenes for the service and the in-process Gymnasium env: an LRU over the BenchmarkStore, the
agent's view and the ground truth as wire models, and each object's observation computed once.

The observation of object i is a pure function of the scene (``dynamics.observe``), so it is cached per
scene as the JSON text the interaction route sends; nothing here knows about episodes or Redis.
"""

from __future__ import annotations

import json
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

from services.common.limits import RateLimit, TooManyRequests
from services.common.schemas.scenes import GroundTruth, ObjectTruth, RelationTruth, SceneView
from services.env.benchmark import dynamics
from services.env.benchmark.grammar import by_name
from services.env.benchmark.scene import Scene
from services.env.benchmark.store import BenchmarkStore, SceneSummary
from services.env.hidden import HiddenScenes


def observed_changes(scene: Scene, object_id: int) -> list[dict[str, Any]]:
    """Row ``object_id`` as the wire's ``changed`` list: ``[{object_id, states}]`` sorted by id, plain
    Python values only (no numpy scalars)."""
    row = dynamics.observe(scene, object_id)
    return [{"object_id": int(j), "states": {str(k): bool(v) for k, v in row[j].items()}} for j in sorted(row)]


def scene_view(scene: Scene) -> SceneView:
    return SceneView(
        scene_id=scene.scene_id,
        room_type=scene.room_type,
        split=scene.split,
        num_objects=scene.num_objects,
        object_ids=[o.id for o in scene.objects],
        points=scene.points,
        centres=scene.centres,
        scales=scene.scales,
    )


def ground_truth(scene: Scene) -> GroundTruth:
    grammar = by_name()
    return GroundTruth(
        scene_id=scene.scene_id,
        num_objects=scene.num_objects,
        objects=[
            ObjectTruth(
                id=o.id,
                category=o.category,
                variant=o.variant,
                initial_state=dict(o.initial_state),
                variant_seen=o.variant_seen,
            )
            for o in scene.objects
        ],
        # each relation's kind from the grammar row it instantiates: the evaluation's breakdown by kind
        # reads it from here, not from env's source
        relations=[
            RelationTruth(trigger=r.trigger, responder=r.responder, type=r.type, kind=grammar[r.type].kind)
            for r in scene.relations
        ],
        adjacency=scene.adjacency(),
    )


@dataclass
class LoadedScene:
    """A scene plus what the routes derive from it, each computed on first use."""

    scene: Scene
    _rows: dict[int, tuple[str, list[int]]] = field(default_factory=dict)
    _view: SceneView | None = None

    @property
    def num_objects(self) -> int:
        return self.scene.num_objects

    def row(self, object_id: int) -> tuple[str, list[int]]:
        """Row ``object_id``: the ``changed`` list as compact JSON text (the hot path sends it as is)
        and the ids of the objects that changed."""
        row = self._rows.get(object_id)
        if row is None:
            changes = observed_changes(self.scene, object_id)
            row = (json.dumps(changes, separators=(",", ":")), [c["object_id"] for c in changes])
            self._rows[object_id] = row
        return row

    def view(self) -> SceneView:
        if self._view is None:
            self._view = scene_view(self.scene)
        return self._view


class SceneCache:
    """At most ``capacity`` loaded scenes in process, least recently used evicted first.

    ``get`` never does I/O (the interaction route calls it on the event loop); ``load`` may read or
    generate a scene, so routes run it in a worker thread on a miss.
    """

    def __init__(
        self,
        store: BenchmarkStore,
        capacity: int = 32,
        build_limit: RateLimit | None = None,
        hidden: HiddenScenes | None = None,
    ) -> None:
        self.store = store
        self.hidden = hidden  # the hidden test phase's scenes: loadable by id, never listed
        self.capacity = capacity
        self.build_limit = build_limit  # None: build any missing scene of the benchmark on demand
        self._scenes: OrderedDict[str, LoadedScene] = OrderedDict()
        self._lock = threading.Lock()
        self._loading: dict[str, threading.Lock] = {}
        self._listings: dict[tuple[str | None, str | None], list[SceneSummary]] = {}

    def summaries(self, room_type: str | None = None, split: str | None = None) -> list[SceneSummary]:
        """The store's listing, sorted by id, computed once per filter: without the shipped catalogue
        the store counts objects by running each scene's layout, which takes seconds."""
        key = (room_type, split)
        listed = self._listings.get(key)
        if listed is None:
            listed = sorted(self.store.list_scenes(room_type=room_type, split=split), key=lambda s: s.scene_id)
            self._listings[key] = listed
        return listed

    def get(self, scene_id: str) -> LoadedScene | None:
        with self._lock:
            loaded = self._scenes.get(scene_id)
            if loaded is not None:
                self._scenes.move_to_end(scene_id)
            return loaded

    def load(self, scene_id: str, limited: bool = True) -> LoadedScene:
        """The scene, loading it on a miss; KeyError for an unknown id. Concurrent misses on one scene
        (a burst of requests on a cold replica) load it once: the others wait for that load. A build
        on behalf of a ``limited`` caller counts against the build limit."""
        loaded = self.get(scene_id)
        if loaded is not None:
            return loaded
        with self._lock:
            scene_lock = self._loading.setdefault(scene_id, threading.Lock())
        try:
            with scene_lock:
                loaded = self.get(scene_id)
                if loaded is None and self.is_hidden(scene_id):
                    # a fixed, small set the evaluator walks: not subject to the build limit
                    loaded = self._insert(scene_id, LoadedScene(self.hidden.load(scene_id)))  # type: ignore[union-attr]
                elif loaded is None:
                    self._may_build(scene_id, limited)
                    loaded = self._insert(scene_id, LoadedScene(self.store.load(scene_id)))
        finally:
            with self._lock:
                self._loading.pop(scene_id, None)
        return loaded

    def is_hidden(self, scene_id: str) -> bool:
        return self.hidden is not None and self.hidden.owns(scene_id)

    def _may_build(self, scene_id: str, limited: bool) -> None:
        """KeyError for an id outside the benchmark; TooManyRequests (429) when the scene is not built
        yet and the build limit is spent: a client walking the ids must not make the service build the
        whole benchmark (seconds of CPU and megabytes of disk each). `ifr data generate` builds ahead."""
        self.store.parse(scene_id)
        if not limited or self.build_limit is None or self.store.scene_path(scene_id).exists():
            return
        with self._lock:
            wait = self.build_limit.wait_s("builds")
        if wait > 0:
            raise TooManyRequests(
                f"scene {scene_id} is not built yet and this service builds at most "
                f"{self.build_limit.rate * 3600:g} scenes an hour on demand; run `ifr data generate` to build them",
                wait,
            )

    def _insert(self, scene_id: str, loaded: LoadedScene) -> LoadedScene:
        with self._lock:
            self._scenes[scene_id] = loaded
            while len(self._scenes) > self.capacity:
                self._scenes.popitem(last=False)
        return loaded
