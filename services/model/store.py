"""The model store: a directory of versioned checkpoints and a pointer to the promoted one.

    <root>/versions/<version>/bundle/     save_bundle's files (safetensors + json, never pickle)
    <root>/versions/<version>/meta.json   who made it, from what, with which held-out figures
    <root>/promoted.json                  {"version": default, "promoted_at": ..., "routes": {room type: version}}
    <root>/promotions.jsonl               every promotion, appended: when, what, the one it replaced, who, why

A scene of a routed room type is answered by its specialist, every other scene by the default version.

Every write lands in a temporary sibling first and is renamed into place, so a reader (another
replica, a crash, a worker process) never sees half a version or half a pointer.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import time
import uuid
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from services.model.bundle import ModelBundle, load_bundle, save_bundle
from services.nets.config import DEFAULT_PRESET, SIZE_FIELDS, NetConfig

Versions = list[str]  # aliases: the class below has a method named list
Promotions = list["Promotion"]
_VERSION = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$")


def net_config_from(preset: str, overrides: dict[str, Any]) -> NetConfig:
    """A preset (``cpu`` | ``paper`` | ``tiny``) with ``overrides``; ValueError for an unknown preset
    or field (a typo must not pass silently)."""
    return NetConfig.preset(preset, **overrides)


def requested_net_config(spec: dict[str, Any]) -> NetConfig:
    """A client's {"preset": ..., field: value} as a NetConfig, for a service that will build it:
    only the fields that tune a preset's networks, each of its field's type, never the sizes (a
    request must not choose what the service allocates). ValueError naming the field otherwise."""
    spec = dict(spec)
    sizes = sorted(set(spec) & SIZE_FIELDS)
    if sizes:
        raise ValueError(f"{sizes} size the networks; name a preset instead")
    preset = str(spec.pop("preset", DEFAULT_PRESET))
    defaults = NetConfig().to_dict()
    for key, value in spec.items():
        if key not in defaults:
            continue  # net_config_from names unknown fields
        kind = type(defaults[key])
        numeric = kind is float and isinstance(value, int) and not isinstance(value, bool)
        if not (numeric or (isinstance(value, kind) and (kind is bool) == isinstance(value, bool))):
            raise ValueError(f"{key} must be a {kind.__name__}")
    config = net_config_from(preset, spec)
    if not 128 <= config.n_points <= 8192:
        raise ValueError("n_points must be within 128-8192")
    return config


def random_init_version(store: ModelStore, config: NetConfig, seed: int = 0) -> tuple[VersionMeta, bool]:
    """The store's version of ModelBundle.random_init(config, seed), made if missing -> (meta, made).

    Named by a hash of config and seed, so everyone asking for the same init (the service at start,
    a run from scratch) gets the same version, and a training job from that net_config and seed starts
    from exactly its weights."""
    digest = hashlib.sha256(json.dumps([config.to_dict(), seed], sort_keys=True).encode()).hexdigest()[:12]
    version = f"init-{digest}"
    if store.exists(version):
        return store.meta(version), False
    meta = VersionMeta(version=version, trained=False, created_at=time.time(), config=config.to_dict())
    try:
        return store.add(ModelBundle.random_init(config, seed=seed), meta), True
    except OSError:  # a concurrent request made it first (the final rename found the directory)
        if store.exists(version):
            return store.meta(version), False
        raise


class UnknownVersion(KeyError):
    """No such version in the store."""


@dataclass
class VersionMeta:
    version: str
    trained: bool
    created_at: float
    parent: str | None = None
    job_id: str | None = None
    config: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, float] = field(default_factory=dict)
    card: dict[str, Any] | None = None
    """the model card (ModelCard's fields): how the version was made, on what, with which scores."""


@dataclass(frozen=True)
class Promotion:
    """One change of what is served: ``version`` now answers ``room_type`` (None: the default)."""

    at: float
    version: str
    room_type: str | None
    previous: str | None
    by: str
    why: str
    rollback: bool = False


class NothingToRollBack(ValueError):
    """The target has no earlier version in the promotion log."""


def new_version_name(prefix: str) -> str:
    """Sortable by time, unique without coordination: ``<prefix>-20261212T094700-1a2b3c``."""
    return f"{prefix}-{time.strftime('%Y%m%dT%H%M%S', time.gmtime())}-{uuid.uuid4().hex[:6]}"


def _write_json_atomic(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    with open(tmp, "w") as f:
        json.dump(data, f, indent=1)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class ModelStore:
    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.versions_dir = self.root / "versions"
        self.versions_dir.mkdir(parents=True, exist_ok=True)

    def _dir(self, version: str) -> Path:
        if not _VERSION.match(version):
            raise UnknownVersion(version)
        return self.versions_dir / version

    def add(self, bundle: ModelBundle, meta: VersionMeta) -> VersionMeta:
        """Write a new version atomically (temporary dir, then one rename). bundle.version is set."""
        target = self._dir(meta.version)
        if target.exists():
            raise FileExistsError(f"version {meta.version} already exists")
        bundle.version = meta.version
        bundle.trained = meta.trained
        tmp = self.versions_dir / f".tmp-{meta.version}-{uuid.uuid4().hex[:8]}"
        tmp.mkdir()
        try:
            save_bundle(bundle, tmp / "bundle")
            _write_json_atomic(tmp / "meta.json", asdict(meta))
            os.rename(tmp, target)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return meta

    def meta(self, version: str) -> VersionMeta:
        path = self._dir(version) / "meta.json"
        try:
            return VersionMeta(**json.loads(path.read_text()))
        except FileNotFoundError:
            raise UnknownVersion(version) from None

    def set_card(self, version: str, **fields: Any) -> VersionMeta:
        """``fields`` merged into the version's card (its meta.json rewritten atomically)."""
        meta = self.meta(version)
        meta.card = {**(meta.card or {}), **fields}
        _write_json_atomic(self._dir(version) / "meta.json", asdict(meta))
        return meta

    def exists(self, version: str) -> bool:
        try:
            return (self._dir(version) / "meta.json").exists()
        except UnknownVersion:
            return False

    def load(self, version: str) -> ModelBundle:
        if not self.exists(version):
            raise UnknownVersion(version)
        bundle = load_bundle(self._dir(version) / "bundle")
        # the directory name is the truth: a bundle copied between stores keeps answering as itself
        bundle.version = version
        return bundle

    def list(self) -> list[VersionMeta]:
        """Every complete version, oldest first (temporary dirs of unfinished writes are skipped)."""
        metas = []
        for path in self.versions_dir.iterdir():
            if path.name.startswith(".") or not (path / "meta.json").exists():
                continue
            metas.append(self.meta(path.name))
        return sorted(metas, key=lambda m: (m.created_at, m.version))

    def _pointer(self) -> dict[str, Any]:
        try:
            pointer = json.loads((self.root / "promoted.json").read_text())
        except (FileNotFoundError, ValueError):
            return {}
        return pointer if isinstance(pointer, dict) else {}

    def promoted(self) -> str | None:
        """The default version: what answers a scene whose room type has no specialist."""
        version = self._pointer().get("version")
        return version if isinstance(version, str) and self.exists(version) else None

    def routes(self) -> dict[str, str]:
        """Room type -> the specialist that answers its scenes (versions missing from the store dropped)."""
        routes = self._pointer().get("routes") or {}
        return {room: v for room, v in sorted(routes.items()) if isinstance(v, str) and self.exists(v)}

    def serving_for(self, room_type: str | None) -> str | None:
        return self.routes().get(room_type or "") or self.promoted()

    def promote(
        self, version: str, *, room_type: str | None = None, by: str = "system", why: str = "", rollback: bool = False
    ) -> Promotion:
        """Serve ``version`` by default, or for ``room_type``; logged with who and why."""
        if not self.exists(version):
            raise UnknownVersion(version)
        pointer = self._pointer()
        routes = dict(pointer.get("routes") or {})
        previous = routes.get(room_type) if room_type else pointer.get("version")
        if room_type:
            routes[room_type] = version
        else:
            pointer["version"] = version
        promotion = Promotion(time.time(), version, room_type, previous, by, why, rollback)
        _write_json_atomic(self.root / "promoted.json", {**pointer, "routes": routes, "promoted_at": promotion.at})
        with open(self.root / "promotions.jsonl", "a") as log:  # one line, one write: appends never interleave
            log.write(json.dumps(asdict(promotion)) + "\n")
        return promotion

    def promotions(self) -> Promotions:
        """The promotion log, oldest first."""
        try:
            lines = (self.root / "promotions.jsonl").read_text().splitlines()
        except FileNotFoundError:
            return []
        return [Promotion(**json.loads(line)) for line in lines if line.strip()]

    def history(self, room_type: str | None = None) -> Versions:
        """The versions served for the target, oldest first, each rollback undoing the promotion before it."""
        served: Versions = []
        for promotion in self.promotions():
            if promotion.room_type != room_type:
                continue
            if promotion.rollback:
                served = served[:-1]
            else:
                served.append(promotion.version)
        return served

    def rollback(self, *, room_type: str | None = None, by: str = "system", why: str = "") -> Promotion:
        """Serve again the version the current one replaced (for ``room_type``, or the default); a second
        rollback goes one further back."""
        served = [v for v in self.history(room_type) if self.exists(v)]
        if len(served) < 2:
            target = f"room type {room_type}" if room_type else "the default"
            raise NothingToRollBack(f"{target} has no earlier version to return to")
        return self.promote(served[-2], room_type=room_type, by=by, why=why or "rollback", rollback=True)
