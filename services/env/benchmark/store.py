"""The on-disk benchmark: a catalogue of scene ids, per-variant point clouds, per-scene files.

Layout under the data dir: `variants/<version>/<Category>/<NN>.safetensors` (one unit cloud per
geometry variant, for the gallery) and `scenes/<version>-seed<seed>/<scene_id>.safetensors` (arrays, with the
rest of the scene as JSON in the file's metadata). No pickle, ever. Scenes keep named tensors rather
than the wire codec's document form (``services.common.codec.pack``) so that statistics can read a
scene's metadata and centres from the memory-mapped file without loading its point clouds. Every write
goes to a temporary file first and is moved into place with os.replace, so a crash never leaves half a
scene.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import cast

import numpy as np
from safetensors.numpy import load_file, save

from services.env.benchmark.catalogue import shipped_counts
from services.env.benchmark.generate import generate_scene
from services.env.benchmark.pointcloud import sample_variant
from services.env.benchmark.scene import ROOM_TYPES, Relation, Scene, SceneObject, scene_id_for
from services.env.benchmark.stats import SceneFigures, group_of

# Bump whenever generation changes (pools, layout, families, sampling): caches of other versions
# live in other directories and are never mixed with this one.
BENCHMARK_VERSION = "v2"
SPLIT_SIZES = {"train": 210, "test": 90}
OOD_PER_ROOM = 15  # 60 out-of-distribution scenes spread over the four room types
_META = "ifr.scene"
_ID = re.compile(r"^(kitchen|bathroom|bedroom|living_room)-(train|test|ood)-(\d{4})(?:-s(\d+))?$")


def default_data_dir() -> Path:
    return Path(os.environ.get("IFR_DATA_DIR", "var/data"))


@dataclass(frozen=True)
class SceneSummary:
    scene_id: str
    room_type: str
    split: str
    num_objects: int


def benchmark_definition() -> Iterator[tuple[str, str, int]]:
    """(room_type, split, index) of every scene: 4 x (210 train + 90 test) + 60 OOD."""
    for room_type in ROOM_TYPES:
        for split, size in SPLIT_SIZES.items():
            for index in range(size):
                yield room_type, split, index
        for index in range(OOD_PER_ROOM):
            yield room_type, "ood", index


def atomic_write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def scene_to_bytes(scene: Scene) -> bytes:
    meta = {
        "scene_id": scene.scene_id,
        "room_type": scene.room_type,
        "split": scene.split,
        "index": scene.index,
        "seed": scene.seed,
        "room_size": list(scene.room_size),
        "style": scene.style,
        "objects": [asdict(o) for o in scene.objects],
        "relations": [[r.trigger, r.responder, r.type] for r in scene.relations],
    }
    arrays = {
        "points": scene.points,
        "centres": scene.centres,
        "scales": scene.scales,
        "extents": scene.extents,
    }
    return save(
        {k: np.ascontiguousarray(v) for k, v in arrays.items()},
        metadata={_META: json.dumps(meta, sort_keys=True, separators=(",", ":"))},
    )


def scene_from_file(path: Path) -> Scene:
    from safetensors import safe_open

    with safe_open(str(path), framework="numpy") as f:
        meta = json.loads(f.metadata()[_META])
        arrays = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118 (safe_open has no __iter__)
    return Scene(
        scene_id=meta["scene_id"],
        room_type=meta["room_type"],
        split=meta["split"],
        index=meta["index"],
        seed=meta["seed"],
        objects=tuple(SceneObject(**o) for o in meta["objects"]),
        points=arrays["points"],
        centres=arrays["centres"],
        scales=arrays["scales"],
        relations=tuple(Relation(t, r, ty) for t, r, ty in meta["relations"]),
        extents=arrays["extents"],
        room_size=tuple(meta["room_size"]),
        style=meta["style"],
    )


class BenchmarkStore:
    """The benchmark of one seed, cached under data_dir; scenes are built on first use."""

    def __init__(self, data_dir: str | Path, seed: int = 0):
        self.data_dir = Path(data_dir)
        self.seed = seed
        self._points: dict[str, np.ndarray] = {}

    # -- catalogue --------------------------------------------------------------------------
    def list_scenes(self, room_type: str | None = None, split: str | None = None) -> list[SceneSummary]:
        counts = self._counts()
        out = []
        for rt, sp, index in benchmark_definition():
            if (room_type is None or rt == room_type) and (split is None or sp == split):
                sid = scene_id_for(rt, sp, index, self.seed)
                n = counts.get(sid)
                out.append(SceneSummary(sid, rt, sp, n if n is not None else self._count_by_layout(rt, sp, index)))
        return sorted(out, key=lambda s: s.scene_id)

    def _counts(self) -> dict[str, int]:
        counts = dict(shipped_counts()) if self.seed == 0 else {}
        path = self._catalogue_path()
        if path.exists():
            counts.update(json.loads(path.read_text()))
        return counts

    def _count_by_layout(self, room_type: str, split: str, index: int) -> int:
        """Objects in a scene without its geometry: the layout alone (meshes' boxes, no points)."""
        from services.env.benchmark.compose import compose

        return len(compose(room_type, split, index, self.seed)[0].items)

    def _catalogue_path(self) -> Path:
        return self.data_dir / "scenes" / f"{BENCHMARK_VERSION}-seed{self.seed}" / "catalogue.json"

    def _record(self, built: dict[str, int]) -> None:
        path = self._catalogue_path()
        current = json.loads(path.read_text()) if path.exists() else {}
        current.update(built)
        atomic_write(path, json.dumps(current, sort_keys=True, indent=0).encode())

    # -- scenes -----------------------------------------------------------------------------
    def scene_path(self, scene_id: str) -> Path:
        return self.data_dir / "scenes" / f"{BENCHMARK_VERSION}-seed{self.seed}" / f"{scene_id}.safetensors"

    def parse(self, scene_id: str) -> tuple[str, str, int]:
        m = _ID.match(scene_id)
        seed = int(m.group(4)) if m and m.group(4) else 0
        if m is None or seed != self.seed:
            raise KeyError(scene_id)
        room_type, split, index = m.group(1), m.group(2), int(m.group(3))
        limit = OOD_PER_ROOM if split == "ood" else SPLIT_SIZES[split]
        if index >= limit or scene_id_for(room_type, split, index, self.seed) != scene_id:
            raise KeyError(scene_id)
        return room_type, split, index

    def load(self, scene_id: str) -> Scene:
        """From the cache; built and cached on first use. KeyError for an id outside the benchmark."""
        room_type, split, index = self.parse(scene_id)
        path = self.scene_path(scene_id)
        if not path.exists():
            scene = self.build(room_type, split, index)
            self._record({scene.scene_id: scene.num_objects})
            return scene
        return scene_from_file(path)

    def build(self, room_type: str, split: str, index: int) -> Scene:
        scene = generate_scene(room_type, split, index, self.seed)
        atomic_write(self.scene_path(scene.scene_id), scene_to_bytes(scene))
        return scene

    def missing(self, scene_ids: Iterable[str] | None = None) -> list[str]:
        """Ids of the selection (default: the whole benchmark) not in the cache yet."""
        ids = scene_ids if scene_ids is not None else (s.scene_id for s in self.list_scenes())
        return [sid for sid in ids if not self.scene_path(sid).exists()]

    def generate(
        self,
        room_type: str | None = None,
        split: str | None = None,
        progress: bool = False,
        workers: int = 1,
        only: set[str] | None = None,
    ) -> int:
        """Build every missing scene of the selection; returns how many were built (with workers > 1,
        in worker processes; each caches the variant meshes it meets)."""
        todo = [
            (rt, sp, i)
            for rt, sp, i in benchmark_definition()
            if (room_type is None or rt == room_type)
            and (split is None or sp == split)
            and (only is None or scene_id_for(rt, sp, i, self.seed) in only)
            and not self.scene_path(scene_id_for(rt, sp, i, self.seed)).exists()
        ]
        built = dict(_run_parallel(self, "scene", todo, workers, progress, "scenes"))
        if built:
            self._record(built)
        return len(built)

    def figures(self, scene_id: str) -> SceneFigures:
        """What the statistics need, read from the cache without the point clouds."""
        path = self.scene_path(scene_id)
        if not path.exists():
            self.load(scene_id)
        from safetensors import safe_open

        with safe_open(str(path), framework="numpy") as f:
            meta = json.loads(f.metadata()[_META])
            centres, scales = f.get_tensor("centres"), f.get_tensor("scales")
        return SceneFigures(
            group_of(meta["split"], meta["room_type"]),
            tuple(o["category"] for o in meta["objects"]),
            tuple((t, r, ty) for t, r, ty in meta["relations"]),
            centres,
            meta["split"],
            meta["room_type"],
            tuple(o["variant"] for o in meta["objects"]),
            scales,
        )

    # -- variants ---------------------------------------------------------------------------
    def variant_points(self, variant: str) -> np.ndarray:
        """A variant's FPS-refined unit cloud for the gallery, sampled once and cached on disk (scenes
        sample their own cloud per object instead)."""
        if variant in self._points:
            return self._points[variant]
        path = self._variant_path(variant)
        if path.exists():
            pts = load_file(str(path))["points"]
        else:
            pts = sample_variant(variant)
            atomic_write(path, save({"points": pts}))
        self._points[variant] = pts
        return pts

    def _variant_path(self, variant: str) -> Path:
        return self.data_dir / "variants" / BENCHMARK_VERSION / f"{variant}.safetensors"


_WORKER: BenchmarkStore | None = None


def _init_worker(data_dir: str, seed: int) -> None:
    global _WORKER
    _WORKER = BenchmarkStore(data_dir, seed)


def _work(job: tuple[str, object]) -> tuple[str, int]:
    _, arg = job
    assert _WORKER is not None
    rt, sp, i = cast(tuple[str, str, int], arg)
    scene = _WORKER.build(rt, sp, i)
    return scene.scene_id, scene.num_objects


def _run_parallel(
    store: BenchmarkStore, kind: str, jobs: list, workers: int, progress: bool, desc: str
) -> list[tuple[str, int]]:
    """Run jobs in this process (workers == 1) or in a pool; results in completion order."""
    from tqdm import tqdm

    bar = tqdm(total=len(jobs), desc=desc, unit=desc[:-1], disable=not progress or not jobs)
    out: list[tuple[str, int]] = []
    if workers <= 1:
        global _WORKER
        _WORKER = store
        for job in jobs:
            out.append(_work((kind, job)))
            bar.update()
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        ctx = mp.get_context("fork")
        with ProcessPoolExecutor(
            workers, mp_context=ctx, initializer=_init_worker, initargs=(str(store.data_dir), store.seed)
        ) as pool:
            for result in pool.map(_work, [(kind, j) for j in jobs], chunksize=4):
                out.append(result)
                bar.update()
    bar.close()
    return out
