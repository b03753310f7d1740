"""Placed trimesh primitives that the mesh families assemble (unions are concatenations).

Every helper returns a new mesh already positioned in the family's frame: x width, y depth
(front is +y), z up with the object's base at z = 0.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import trimesh

Vec = Sequence[float]


def box(centre: Vec, size: Vec) -> trimesh.Trimesh:
    mesh = trimesh.creation.box(extents=np.asarray(size, dtype=float))
    mesh.apply_translation(np.asarray(centre, dtype=float))
    return mesh


def box_on(x: float, y: float, z0: float, size: Vec) -> trimesh.Trimesh:
    """A box whose bottom face sits at height z0."""
    return box((x, y, z0 + size[2] / 2), size)


def cylinder(radius: float, height: float, centre: Vec, axis: str = "z", sections: int = 20) -> trimesh.Trimesh:
    mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
    _orient(mesh, axis)
    mesh.apply_translation(np.asarray(centre, dtype=float))
    return mesh


def frustum(
    r0: float, r1: float, height: float, z0: float, xy: Vec = (0.0, 0.0), sections: int = 20
) -> trimesh.Trimesh:
    """A cone frustum: radius r0 at the bottom (z0), r1 at the top."""
    mesh = trimesh.creation.cylinder(radius=1.0, height=height, sections=sections)
    verts = mesh.vertices.copy()
    top = verts[:, 2] > 0
    verts[:, :2] *= np.where(top, r1, r0)[:, None]
    verts[:, 2] += height / 2 + z0
    verts[:, :2] += np.asarray(xy, dtype=float)
    return trimesh.Trimesh(verts, mesh.faces, process=False)


def rod(p0: Vec, p1: Vec, radius: float, sections: int = 12) -> trimesh.Trimesh:
    """A cylinder between two points (bent spouts and arms are chains of these)."""
    return trimesh.creation.cylinder(radius=radius, segment=np.array([p0, p1], dtype=float), sections=sections)


def polyline(points: Sequence[Vec], radius: float) -> list[trimesh.Trimesh]:
    parts = [rod(a, b, radius) for a, b in zip(points[:-1], points[1:], strict=True)]
    parts += [sphere(radius, p, subdivisions=1) for p in points[1:-1]]
    return parts


def sphere(radius: float, centre: Vec, scale: Vec = (1.0, 1.0, 1.0), subdivisions: int = 2) -> trimesh.Trimesh:
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    if tuple(scale) != (1.0, 1.0, 1.0):
        mesh.apply_transform(np.diag([*scale, 1.0]))
    mesh.apply_translation(np.asarray(centre, dtype=float))
    return mesh


def torus(major: float, minor: float, centre: Vec, axis: str = "z") -> trimesh.Trimesh:
    mesh = trimesh.creation.torus(major_radius=major, minor_radius=minor, major_sections=24, minor_sections=10)
    _orient(mesh, axis)
    mesh.apply_translation(np.asarray(centre, dtype=float))
    return mesh


def capsule(radius: float, length: float, centre: Vec, axis: str = "z") -> trimesh.Trimesh:
    mesh = trimesh.creation.capsule(height=length, radius=radius, count=[12, 12])
    _orient(mesh, axis)
    mesh.apply_translation(np.asarray(centre, dtype=float))
    return mesh


def _orient(mesh: trimesh.Trimesh, axis: str) -> None:
    if axis == "x":
        mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    elif axis == "y":
        mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))


def grid(count: int, length: float, margin: float = 0.0) -> np.ndarray:
    """Centres of `count` equal cells along a segment [-length/2, length/2]."""
    usable = length - 2 * margin
    return -usable / 2 + usable * (np.arange(count) + 0.5) / count


def legs(w: float, d: float, h: float, thickness: float, inset: float, round_legs: bool) -> list[trimesh.Trimesh]:
    parts = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            x, y = sx * (w / 2 - inset), sy * (d / 2 - inset)
            if round_legs:
                parts.append(cylinder(thickness / 2, h, (x, y, h / 2)))
            else:
                parts.append(box_on(x, y, 0.0, (thickness, thickness, h)))
    return parts
