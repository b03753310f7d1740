"""Point clouds of geometry variants: area-uniform sampling, FPS refinement, normalisation.

Normalisation (the convention the whole system uses): a cloud is translated so that the centre of
the mesh's axis-aligned bounding box is the origin, and divided by the length of that box's
diagonal, so the normalised box has diagonal exactly 1 (the sampled points' own box is within 1% of
it). The object's scale s_i is that diagonal in metres and its centre c_i the box centre in the
room, so `points * s_i + c_i` is the surface in the room frame.

Scenes never share clouds: every object draws its own stratified area-uniform sample from its
variant's mesh (cached per process), seeded by scene and object, turned into room axes by the
object's yaw (`instance_points`). The FPS-refined per-variant cloud is only for the gallery.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import cache, lru_cache

import numpy as np
import trimesh

from services.env.benchmark.categories import by_name
from services.env.benchmark.families import build_mesh

NUM_POINTS = 2048
OVERSAMPLE = 2  # FPS picks NUM_POINTS among OVERSAMPLE * NUM_POINTS area-uniform samples


def stable_seed(*parts: object) -> int:
    """A seed from a stable hash (Python's hash() is salted per process)."""
    digest = hashlib.blake2b("|".join(map(str, parts)).encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little")


def sample_surface(mesh: trimesh.Trimesh, count: int, rng: np.random.Generator) -> np.ndarray:
    """[count, 3] points uniform by area: pick faces by area, then uniform barycentric coordinates."""
    tris = mesh.vertices[mesh.faces]
    areas = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    cdf = np.cumsum(areas)
    faces = np.searchsorted(cdf, rng.random(count) * cdf[-1], side="right").clip(0, len(areas) - 1)
    u, v = rng.random(count), rng.random(count)
    flip = u + v > 1  # reflect into the triangle instead of rejecting
    u, v = np.where(flip, 1 - u, u), np.where(flip, 1 - v, v)
    t = tris[faces]
    return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])


def farthest_point_sample(points: np.ndarray, count: int) -> np.ndarray:
    """Indices of `count` points by farthest point sampling, starting from point 0 (deterministic).

    Per-axis float32 buffers with in-place updates: this loop is the cost of building a variant.
    """
    x, y, z = (np.ascontiguousarray(points[:, k], dtype=np.float32) for k in range(3))
    dist = np.full(len(points), np.inf, dtype=np.float32)
    d, tmp = np.empty_like(dist), np.empty_like(dist)
    chosen = np.empty(count, dtype=np.int64)
    idx = 0
    for k in range(count):
        chosen[k] = idx
        np.subtract(x, x[idx], out=d)
        np.multiply(d, d, out=d)
        np.subtract(y, y[idx], out=tmp)
        d += tmp * tmp
        np.subtract(z, z[idx], out=tmp)
        d += tmp * tmp
        np.minimum(dist, d, out=dist)
        idx = int(dist.argmax())
    return chosen


def normalise(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Unit points: centre of the box [lo, hi] to the origin, box diagonal to 1 (module docstring)."""
    return ((points - (lo + hi) / 2) / np.linalg.norm(hi - lo)).astype(np.float32)


@dataclass(frozen=True)
class VariantShape:
    """What the layout needs of a variant (no point cloud). Metres, canonical frame (front = +y)."""

    variant: str
    extents: np.ndarray  # float32 [3], size of the mesh's bounding box
    offset: np.ndarray  # float32 [3], box centre relative to the mesh origin (base centre)
    scale: float  # box diagonal
    levels: np.ndarray  # float32 [L], heights of support faces above the box bottom
    vertices: np.ndarray  # float32 [V, 3], mesh vertices relative to the box centre (for turned boxes)


@lru_cache(maxsize=4096)
def _mesh(variant: str) -> tuple[trimesh.Trimesh, list[float] | None]:
    category = by_name()[variant.split("/")[0]]
    rng = np.random.default_rng(stable_seed("variant", variant))
    size = tuple(float(rng.uniform(lo, hi)) for lo, hi in category.size)
    return build_mesh(category.family, rng, size)  # type: ignore[arg-type]


@cache
def variant_shape(variant: str) -> VariantShape:
    """Cheap (mesh only, ~2 ms): cached per process, so layouts never sample points."""
    mesh, own_levels = _mesh(variant)
    lo, hi = mesh.bounds
    extents = hi - lo
    category = by_name()[variant.split("/")[0]]
    heights = own_levels if own_levels is not None else [f * extents[2] + lo[2] for f in category.levels]
    return VariantShape(
        variant,
        extents.astype(np.float32),
        ((lo + hi) / 2).astype(np.float32),
        float(np.linalg.norm(extents)),
        np.array([z - lo[2] for z in heights], dtype=np.float32),
        (mesh.vertices - (lo + hi) / 2).astype(np.float32),
    )


def rotation_z(angle: float) -> np.ndarray:
    """[3, 3] rotation about z; exact for multiples of a quarter turn (no 1e-17 residues)."""
    quarter = angle / (np.pi / 2)
    if abs(quarter - round(quarter)) < 1e-12:
        c, s = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)][int(round(quarter)) % 4]
    else:
        c, s = float(np.cos(angle)), float(np.sin(angle))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@lru_cache(maxsize=65536)
def turned_box(variant: str, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """(offset, extents) in metres of the axis-aligned box of the variant turned by `angle` about z:
    offset is that box's centre relative to the turned canonical box centre."""
    pts = variant_shape(variant).vertices.astype(np.float64) @ rotation_z(angle).T
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return (lo + hi) / 2, hi - lo


@lru_cache(maxsize=4096)
def _faces(variant: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(triangles relative to the box centre [F, 3, 3], area cdf [F]) of a variant, per process."""
    mesh, _ = _mesh(variant)
    lo, hi = mesh.bounds
    tris = mesh.vertices[mesh.faces] - (lo + hi) / 2
    areas = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    return tris, np.cumsum(areas), (lo + hi) / 2


def instance_points(variant: str, angle: float, seed: int) -> np.ndarray:
    """float32 [2048, 3] unit cloud of one object: its own area-uniform sample, in room axes.

    Uniformity refinement at no cost: face choice is stratified (point k takes the face at area
    quantile (k + u_k) / 2048), so every face gets its area's share of points to within one, then
    the order is shuffled. Normalised by the turned mesh's box (module docstring)."""
    tris, cdf, _ = _faces(variant)
    rng = np.random.default_rng(seed)
    quantiles = (np.arange(NUM_POINTS) + rng.random(NUM_POINTS)) / NUM_POINTS * cdf[-1]
    faces = np.searchsorted(cdf, quantiles, side="right").clip(0, len(cdf) - 1)
    u, v = rng.random(NUM_POINTS), rng.random(NUM_POINTS)
    flip = u + v > 1
    u, v = np.where(flip, 1 - u, u), np.where(flip, 1 - v, v)
    t = tris[faces[rng.permutation(NUM_POINTS)]]
    pts = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
    offset, extents = turned_box(variant, angle)
    return ((pts @ rotation_z(angle).T - offset) / np.linalg.norm(extents)).astype(np.float32)


def sample_variant(variant: str, refine: bool = True) -> np.ndarray:
    """float32 [2048, 3] unit point cloud of a variant, deterministic from its id."""
    mesh, _ = _mesh(variant)
    rng = np.random.default_rng(stable_seed("points", variant))
    if refine:
        dense = sample_surface(mesh, OVERSAMPLE * NUM_POINTS, rng)
        pts = dense[farthest_point_sample(dense, NUM_POINTS)]
    else:
        pts = sample_surface(mesh, NUM_POINTS, rng)
    lo, hi = mesh.bounds
    return normalise(pts, lo, hi)
