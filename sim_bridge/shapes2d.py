"""Planar shapes of the paper's 2D simulation: triangle, square, star, circle, rough surface.

Shapes are closed polygons (counter-clockwise vertex arrays of shape (V, 2)); the rough
surface of section 2.3 is an open polyline. The paper gives no units; base sizes here
(circumradius 0.4, about four sampling-circle diameters of the 2D column of Table 1) are
chosen so that 35 contacts encircle every shape even at 200 %, as section 3.1 requires
(measured in docs/MODEL.md).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contour_net.model.shapes import WORLD_SHAPES


def regular_polygon(n_vertices: int, radius: float = 1.0, start_angle: float = np.pi / 2) -> np.ndarray:
    angles = start_angle + 2 * np.pi * np.arange(n_vertices) / n_vertices
    return radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)


def star_polygon(points: int = 5, outer: float = 1.0, inner: float = 0.5) -> np.ndarray:
    angles = np.pi / 2 + np.pi * np.arange(2 * points) / points
    radii = np.where(np.arange(2 * points) % 2 == 0, outer, inner)
    return np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)


def base_shape(name: str) -> np.ndarray:
    """The shape at 100 % scale, centred on the origin, unrotated."""
    if name == 'triangle':
        return regular_polygon(3, 0.4)
    if name == 'square':
        return regular_polygon(4, 0.4, start_angle=np.pi / 4)
    if name == 'star':
        return star_polygon(5, 0.4, 0.2)
    if name == 'circle':
        return regular_polygon(64, 0.35)
    raise ValueError(f'unknown 2D shape {name!r}; choose one of {", ".join(WORLD_SHAPES[2])}')


def place(points: np.ndarray, scale: float = 1.0, rotation: float = 0.0, position=(0.0, 0.0)) -> np.ndarray:
    """Scale, rotate (radians, counter-clockwise) and translate a vertex array."""
    c, s = np.cos(rotation), np.sin(rotation)
    rot = np.array([[c, -s], [s, c]])
    return (np.asarray(points, float) * scale) @ rot.T + np.asarray(position, float)


def rough_surface(noise: float, rng: np.random.Generator, length: float = 10.0,
                  segments: int = 40) -> np.ndarray:
    """The random contour of section 2.3: a straight line of ``segments`` uniform segments
    whose nodes are moved by x += 0.15 rand(-r, r), y += rand(-r, r)."""
    x = np.linspace(0.0, length, segments + 1)
    y = np.zeros_like(x)
    x = x + 0.15 * rng.uniform(-noise, noise, size=x.shape)
    y = y + rng.uniform(-noise, noise, size=y.shape)
    return np.stack([x, y], axis=1)


@dataclass(frozen=True)
class Contour:
    """A planar contour: vertices and whether the last vertex joins the first."""

    points: np.ndarray
    closed: bool = True

    def segments(self) -> tuple[np.ndarray, np.ndarray]:
        """(starts, ends) of every edge, each of shape (E, 2)."""
        pts = np.asarray(self.points, float)
        if self.closed:
            return pts, np.roll(pts, -1, axis=0)
        return pts[:-1], pts[1:]

    def perimeter_samples(self, spacing: float) -> np.ndarray:
        """Points along the contour at most ``spacing`` apart (for coverage measures)."""
        starts, ends = self.segments()
        out = []
        for a, b in zip(starts, ends):
            k = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
            t = np.arange(k) / k
            out.append(a + t[:, None] * (b - a))
        if not self.closed:
            out.append(np.asarray(self.points, float)[-1:])
        return np.concatenate(out)

    def contains(self, points) -> np.ndarray:
        """Even-odd point-in-polygon test for a closed contour; (P,) bool."""
        if not self.closed:
            raise ValueError('an open contour has no inside')
        pts = np.asarray(points, float).reshape(-1, 2)
        a, b = self.segments()
        px, py = pts[:, 0:1], pts[:, 1:2]
        straddles = (a[:, 1] > py) != (b[:, 1] > py)
        with np.errstate(divide='ignore', invalid='ignore'):
            x_cross = a[:, 0] + (py - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
        return (straddles & (px < x_cross)).sum(axis=1) % 2 == 1

    def point_at(self, arc_length: float):
        """Point at the given arc length from the first vertex, and the edge's unit direction."""
        starts, ends = self.segments()
        lengths = np.linalg.norm(ends - starts, axis=1)
        arc_length = float(arc_length) % lengths.sum() if self.closed else float(arc_length)
        edge = int(min(np.searchsorted(np.cumsum(lengths), arc_length, side='right'), len(lengths) - 1))
        before = float(np.sum(lengths[:edge]))
        direction = (ends[edge] - starts[edge]) / lengths[edge]
        return starts[edge] + (arc_length - before) * direction, direction

    @property
    def length(self) -> float:
        starts, ends = self.segments()
        return float(np.linalg.norm(ends - starts, axis=1).sum())
