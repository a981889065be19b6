"""3D objects of the paper (figures 4 and 9), as triangle meshes made in code.

Torus and octahedron (figure 4); soccer ball (truncated icosahedron), cube and tetrahedron
(figure 9). Every mesh is centred on the origin with circumradius 1 (the torus: outer
radius 1), triangles wound counter-clockwise seen from outside. ``place_mesh`` applies
scale, a full 3D rotation and a position.
"""
from __future__ import annotations

import functools
import itertools

import numpy as np
from scipy.spatial import ConvexHull

from contour_net.model.shapes import WORLD_SHAPES

GOLDEN = (1 + 5 ** 0.5) / 2


def _hull(points: np.ndarray):
    """Outward-wound triangles of a convex point set, vertices scaled to circumradius 1."""
    points = np.asarray(points, float)
    points = points / np.linalg.norm(points, axis=1).max()
    hull = ConvexHull(points)
    triangles = hull.simplices.copy()
    centroid = points.mean(axis=0)
    for k, tri in enumerate(triangles):
        a, b, c = points[tri]
        if np.dot(np.cross(b - a, c - a), a - centroid) < 0:
            triangles[k] = tri[[0, 2, 1]]
    return points, triangles


def _even_permutations(v):
    x, y, z = v
    return [(x, y, z), (y, z, x), (z, x, y)]


def truncated_icosahedron_vertices() -> np.ndarray:
    """The 60 vertices of the soccer ball: even permutations of (0, ±1, ±3φ),
    (±1, ±(2+φ), ±2φ) and (±φ, ±2, ±(2φ+1))."""
    base = [(0.0, 1.0, 3 * GOLDEN), (1.0, 2 + GOLDEN, 2 * GOLDEN), (GOLDEN, 2.0, 2 * GOLDEN + 1)]
    out = set()
    for b in base:
        for signs in itertools.product((1, -1), repeat=3):
            signed = tuple(s * c for s, c in zip(signs, b))
            for perm in _even_permutations(signed):
                out.add(tuple(round(c, 12) + 0.0 for c in perm))
    return np.array(sorted(out))


def torus_mesh(major: int = 32, minor: int = 16, tube_ratio: float = 0.35):
    """A torus in the xy plane with outer radius 1 and tube radius tube_ratio."""
    tube = tube_ratio
    centre = 1.0 - tube
    u = 2 * np.pi * np.arange(major) / major
    v = 2 * np.pi * np.arange(minor) / minor
    uu, vv = np.meshgrid(u, v, indexing='ij')
    ring = centre + tube * np.cos(vv)
    vertices = np.stack([ring * np.cos(uu), ring * np.sin(uu), tube * np.sin(vv)], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(major), np.arange(minor), indexing='ij')
    a = i * minor + j
    b = ((i + 1) % major) * minor + j
    c = ((i + 1) % major) * minor + (j + 1) % minor
    d = i * minor + (j + 1) % minor
    triangles = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                                np.stack([a, c, d], -1).reshape(-1, 3)])
    return vertices, triangles


def base_mesh(name: str):
    """(vertices (V, 3), triangles (T, 3)) of the named object at unit size, read-only.

    Made once per process and shared: a dataset places thousands of copies, and building the
    hull each time cost more than tracing them."""
    return _base_mesh(name)


@functools.lru_cache(maxsize=None)
def _base_mesh(name: str):
    vertices, triangles = _make_base_mesh(name)
    for array in (vertices, triangles):
        array.flags.writeable = False
    return vertices, triangles


def _make_base_mesh(name: str):
    if name == 'torus':
        return torus_mesh()
    if name == 'octahedron':
        return _hull(np.concatenate([np.eye(3), -np.eye(3)]))
    if name == 'cube':
        return _hull(np.array(list(itertools.product((-1.0, 1.0), repeat=3))))
    if name == 'tetrahedron':
        return _hull(np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float))
    if name == 'soccer_ball':
        return _hull(truncated_icosahedron_vertices())
    raise ValueError(f'unknown 3D shape {name!r}; choose one of {", ".join(WORLD_SHAPES[3])}')


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A rotation matrix drawn uniformly from SO(3) (Shoemake's uniform unit quaternion)."""
    u1, u2, u3 = rng.random(3)
    q = np.array([np.sqrt(1 - u1) * np.sin(2 * np.pi * u2), np.sqrt(1 - u1) * np.cos(2 * np.pi * u2),
                  np.sqrt(u1) * np.sin(2 * np.pi * u3), np.sqrt(u1) * np.cos(2 * np.pi * u3)])
    return quaternion_to_matrix(q)


def quaternion_to_matrix(q) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def place_mesh(vertices: np.ndarray, scale: float, rotation: np.ndarray, position) -> np.ndarray:
    return (np.asarray(vertices, float) * scale) @ np.asarray(rotation).T + np.asarray(position, float)
