"""The paper's 2D simulation: point probes moved by velocity commands among planar contours.

Every contour is extruded into vertical walls (z in [-1, 1]) of a static PyBullet triangle
mesh; the probes move in the z = 0 plane and each step's motion is a ray cast. N scenes
(one probe each, any number of contours) are stacked along z in one PyBullet client and
stepped together with batched ray tests (sim_bridge.pybullet_scene.ShardedScenes).

Contact policy: a step whose segment crosses a contour is cut short and the probe rests
``margin`` short of the surface, measured along the surface normal, so it never ends a
step on or inside a contour. That step reports contact, the hit point and the normal.
A probe pushing into the surface from rest stays where it is and keeps reporting contact.

Only in-plane rays are cast, so the extruded walls need no caps.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from contour_net.model.actuation import checked_velocity

from sim_bridge.pybullet_scene import OwnsScenes, ShardedScenes
from sim_bridge.shapes2d import Contour, base_shape, place

NORMAL_SOURCES = ('subsample', 'ray')
WALL_HALF_HEIGHT = 1.0
# Scenes are stacked along z, SCENE_SPACING apart (more than a wall's height), each probe's rays
# in its own scene's plane: a scene's x and y are never offset, so where it sits rounds nothing,
# and one PyBullet client holds every scene of a batch (a sweep's step casts a few rays, and a
# call per client cost more than the rays; docs/BENCHMARKS.md).
SCENE_SPACING = 4.0 * WALL_HALF_HEIGHT
SCENES_PER_CLIENT = 1 << 16
# Cosine floor for the margin pull-back: at grazing incidence the probe stops at most
# margin / 0.05 before the hit point along its path.
_MIN_COS = 0.05


@dataclass
class PlanarStep:
    """Result of one world step, per probe."""

    contact: np.ndarray   # (N,) bool
    point: np.ndarray     # (N, 2) contact point on the surface, NaN where no contact
    normal: np.ndarray    # (N, 2) outward unit normal at the contact, NaN where none
    position: np.ndarray  # (N, 2) probe positions after the step


def wall_mesh(contour: Contour, half_height: float = WALL_HALF_HEIGHT):
    """Vertices and triangles of the contour's edges extruded into vertical quads."""
    starts, ends = contour.segments()
    count = len(starts)
    vertices = np.empty((4 * count, 3))
    vertices[0::4, :2] = starts
    vertices[1::4, :2] = ends
    vertices[2::4, :2] = ends
    vertices[3::4, :2] = starts
    vertices[0::4, 2] = vertices[1::4, 2] = -half_height
    vertices[2::4, 2] = vertices[3::4, 2] = half_height
    base = 4 * np.arange(count)[:, None]
    triangles = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]])
    return vertices, triangles


class SurfaceClearance:
    """How far each probe is from every contour of its scene, kept as a lower bound so most
    steps need no ray test (numpy, all probes at once).

    A step of length L from a point at distance D > L from every segment cannot cross one, so
    its ray test is skipped; the bound is lowered by each step's length and measured again
    (exactly, against the scene's segments) only when a step might reach. The answer is
    unchanged (a test compares runs with and without it); about 94 % of a rough-surface
    sweep's rays go (docs/BENCHMARKS.md).
    """

    # Far above PyBullet's rounding (its hits agree with exact geometry to ~1e-9 here) and
    # far below a step (5e-3), so only steps that could touch are ray-tested.
    MARGIN = 1e-3

    def __init__(self, contours_per_scene):
        segments = [[c.segments() for c in contours] for contours in contours_per_scene]
        width = max(sum(len(a) for a, _ in scene) for scene in segments)
        n = len(segments)
        # Per scene and segment, in rows: start x, start y, edge x, edge y, 1 / |edge|^2. One
        # array, so a measurement gathers its scenes in one go (padding: far beyond any probe).
        self.segments = np.zeros((n, 5, width))
        self.segments[:, :2] = 1e12
        for i, scene in enumerate(segments):
            if scene:
                starts = np.concatenate([a for a, _ in scene])
                edges = np.concatenate([b for _, b in scene]) - starts
                self.segments[i, :2, :len(starts)] = starts.T
                self.segments[i, 2:4, :len(starts)] = edges.T
        self.segments[:, 4] = 1.0 / np.maximum(self.segments[:, 2] ** 2 + self.segments[:, 3] ** 2, 1e-300)
        self.bound = np.zeros(n)                       # 0: measure before the first step

    def distance(self, rows: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Exact distance from ``points`` (R, 2) to the nearest segment of scenes ``rows``
        (a lower bound is all ``may_reach`` needs; this is the exact one, to rounding)."""
        sx, sy, ex, ey, inverse_sq = self.segments[rows].transpose(1, 0, 2)
        rx = points[:, :1] - sx
        ry = points[:, 1:] - sy
        t = (rx * ex + ry * ey) * inverse_sq
        np.minimum(np.maximum(t, 0.0, out=t), 1.0, out=t)      # np.clip, without its wrapper's cost
        rx -= t * ex
        ry -= t * ey
        return np.sqrt(np.minimum.reduce(rx * rx + ry * ry, axis=1))

    def may_reach(self, moving: np.ndarray, position: np.ndarray, length: np.ndarray) -> np.ndarray:
        """The rows, of those ``moving`` (an (N,) mask), whose step of ``length`` could reach a surface."""
        reach = length + self.MARGIN
        rows = ((reach >= self.bound) & moving).nonzero()[0]
        if len(rows):
            self.bound[rows] = self.distance(rows, position[rows])
            rows = rows[reach[rows] >= self.bound[rows]]
        return rows

    def moved(self, travelled: np.ndarray) -> None:
        """Every probe moved at most ``travelled`` (N,) (0 for those at rest)."""
        self.bound -= travelled

    def keep(self, rows: np.ndarray) -> None:
        self.segments, self.bound = self.segments[rows], self.bound[rows]


class PlanarWorld(OwnsScenes):
    """N independent planar scenes, each with one point probe, in one PyBullet world.

    slots: the scenes' indices in a bigger batch this world is a part of (see ShardedScenes),
    so that splitting a batch over processes changes no result.
    """

    PER_ANTENNA = ('position', 'scene_ids')
    PER_ANTENNA_LISTS = ('contours',)
    PER_ANTENNA_PARTS = ('clearance',)

    def __init__(self, scenes: Sequence[Sequence[Contour]], probe_positions, dt: float,
                 margin: float = 1e-4, ray_batch: int = 256, normal_source: str = 'subsample',
                 normal_samples: int = 72, normal_radius: float = 0.05, slots=None):
        if dt <= 0 or not np.isfinite(dt):
            raise ValueError(f'dt must be > 0, got {dt!r}')
        if margin <= 0:
            raise ValueError(f'margin must be > 0, got {margin!r}')
        if normal_source not in NORMAL_SOURCES:
            raise ValueError(f'normal_source must be one of {NORMAL_SOURCES}, got {normal_source!r}')
        self.normal_source = normal_source
        self.n = len(scenes)
        self.dt = float(dt)
        self.margin = float(margin)
        self.normal_samples = int(normal_samples)
        self.normal_radius = float(normal_radius)
        self.contours = [list(scene) for scene in scenes]
        self.position = np.array(probe_positions, dtype=float).reshape(self.n, 2)
        self.scenes = ShardedScenes(self.n, SCENE_SPACING, per_client=SCENES_PER_CLIENT, ray_batch=ray_batch,
                                    slots=slots, axis=2)
        self.scene_ids = np.arange(self.n)        # probe row -> its scene (rows go as probes finish)
        for i, contours in enumerate(self.contours):
            for contour in contours:
                self.scenes.add_mesh(i, *wall_mesh(contour))
        self.scenes.prepare()
        self.clearance = SurfaceClearance(self.contours)

    def cast(self, index: np.ndarray, starts: np.ndarray, ends: np.ndarray):
        """Ray casts in scene-local 2D coordinates for the scenes ``index``.

        Returns (hit, fraction, point, normal) with points and normals in local 2D.
        """
        starts, ends = np.asarray(starts, float), np.asarray(ends, float)
        lifted = np.zeros((2, len(starts), 3))          # the rays in the z = 0 plane
        lifted[0, :, :2], lifted[1, :, :2] = starts, ends
        hits = self.scenes.cast(self.scene_ids[np.asarray(index)], lifted[0], lifted[1])
        normal = hits.normal[:, :2]
        if np.count_nonzero(hits.hit):
            with np.errstate(invalid='ignore'):
                normal = normal / np.sqrt(np.add.reduce(normal * normal, axis=1, keepdims=True))
        return hits.hit, hits.fraction, hits.point[:, :2], normal

    def step(self, velocity) -> PlanarStep:
        """Move every probe by dt * velocity, stopping at the first surface crossed."""
        move = self.dt * checked_velocity(velocity, self.n)
        length = np.sqrt(np.add.reduce(move * move, axis=1))       # np.linalg.norm's sum, minus its overhead
        moving = length > 0
        contact = np.zeros(self.n, dtype=bool)
        point = np.empty((self.n, 2))
        point.fill(np.nan)
        normal = point.copy()
        new_position = self.position + move         # where nothing is in the way (at rest: + 0)
        if np.count_nonzero(moving):
            tested = self.clearance.may_reach(moving, self.position, length)
            if len(tested):
                hit, fraction, hit_point, hit_normal = self.cast(tested, self.position[tested], new_position[tested])
                rows = hit.nonzero()[0]
                if len(rows):
                    idx = tested[rows]
                    direction = move[idx] / length[idx, None]
                    cos = np.abs(np.einsum('ij,ij->i', direction, hit_normal[rows]))
                    pull_back = self.margin / np.maximum(cos, _MIN_COS)
                    travel = np.maximum(fraction[rows] * length[idx] - pull_back, 0.0)
                    new_position[idx] = self.position[idx] + direction * travel[:, None]
                    contact[idx] = True
                    point[idx] = hit_point[rows]
                    normal[idx] = hit_normal[rows]
            self.clearance.moved(length)      # a bound: a stopped step went less far
        self.position = new_position
        return PlanarStep(contact=contact, point=point, normal=normal, position=new_position.copy())

    def state(self) -> np.ndarray:
        """(N, 2) probe positions."""
        return self.position.copy()

    def control_normals(self, result: PlanarStep) -> np.ndarray:
        """Normals at this step's contacts for the surface-normal phase (command space =
        the plane): the 360 degree sub-sampling estimate, or the ray's face normal."""
        normal = np.full((self.n, 2), np.nan)
        idx = np.flatnonzero(result.contact)
        if self.normal_source == 'ray':
            normal[idx] = result.normal[idx]
        else:
            normal[idx] = self.estimate_normals(idx, result.position[idx])
        return normal

    def estimate_normals(self, index, centers) -> np.ndarray:
        """Surface normals by the paper's local 360 degree sub-sampling (footnote 1).

        From each centre (a probe resting at the surface), ``normal_samples`` rays of length
        ``normal_radius`` fan out over the full circle; the directions that run into the
        surface are averaged like a mean resultant vector, and the normal is its opposite.
        Rows with no ray hitting anything are NaN.
        """
        index = np.asarray(index)
        centers = np.asarray(centers, dtype=float).reshape(len(index), 2)
        k = self.normal_samples
        angles = 2 * np.pi * np.arange(k) / k
        fan = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        starts = np.repeat(centers, k, axis=0)
        ends = starts + self.normal_radius * np.tile(fan, (len(index), 1))
        hit, _, _, _ = self.cast(np.repeat(index, k), starts, ends)
        blocked = hit.reshape(len(index), k)
        resultant = blocked.astype(float) @ fan
        norm = np.linalg.norm(resultant, axis=1)
        with np.errstate(invalid='ignore', divide='ignore'):
            estimate = -resultant / norm[:, None]
        estimate[norm < 1e-12] = np.nan
        return estimate


# -- the scenes of section 3.1 (the 2D twin of world3d.random_scene) -------------------------------

@dataclass(frozen=True)
class PlanarStart:
    """A randomised 2D trial: object pose, the probe's start and the point it first aims at."""

    shape: str
    scale: float
    rotation: float
    probe: tuple[float, float]
    aim: tuple[float, float]

    @property
    def origin(self):
        return self.probe

    @property
    def contour(self) -> Contour:
        return Contour(place(base_shape(self.shape), self.scale, self.rotation))


START_GAP = 0.15  # distance of the probe's start from the contour, along the outward normal


VERTEX_CLEARANCE = 0.05


def sharp_corners(contour: Contour, min_turn_deg: float = 15.0) -> np.ndarray:
    """Vertices where the contour turns by more than ``min_turn_deg`` (not a circle's facets)."""
    pts = np.asarray(contour.points, float)
    incoming = pts - np.roll(pts, 1, axis=0)
    outgoing = np.roll(pts, -1, axis=0) - pts
    cross = incoming[:, 0] * outgoing[:, 1] - incoming[:, 1] * outgoing[:, 0]
    turn = np.abs(np.arctan2(cross, np.einsum('ij,ij->i', incoming, outgoing)))
    return pts[turn > np.radians(min_turn_deg)]


def contour_distance(starts: np.ndarray, ends: np.ndarray, point) -> float:
    """Distance from a point to the nearest of the given segments."""
    edge = ends - starts
    t = np.clip(np.einsum('ij,ij->i', point - starts, edge) / np.einsum('ij,ij->i', edge, edge), 0, 1)
    return float(np.linalg.norm(starts + t[:, None] * edge - point, axis=1).min())


def random_planar_start(shape: str, rng: np.random.Generator, scale=None, heading=None) -> PlanarStart:
    """Section 3.1 randomisation: size 100-200 %, rotation 0-360 degrees, random first contact.

    A point is drawn uniformly along the placed contour (at least VERTEX_CLEARANCE from a
    vertex); the probe starts START_GAP outside it along the outward normal and its first
    search circle passes through that point (``start_controller``), so the first contact
    lands there. Starts that would lie inside the shape (possible in the star's notches)
    are drawn again.

    heading: None starts along the outward normal (the datasets); a fixed angle starts the
    probe START_GAP behind the point along that heading (a CPG at phase 0 heads along +x,
    so ``heading=0`` runs its first searching circle into the contour without aiming it;
    sim_node), drawing again where that start would not approach from outside.
    """
    scale = float(rng.uniform(1.0, 2.0)) if scale is None else float(scale)
    rotation = float(rng.uniform(0.0, 2 * np.pi))
    contour = Contour(place(base_shape(shape), scale, rotation))
    starts, ends = contour.segments()
    corners = sharp_corners(contour)
    for _attempt in range(1000):
        target, edge = contour.point_at(rng.uniform(0.0, contour.length))
        outward = np.array([edge[1], -edge[0]])  # counter-clockwise polygons: outside is right
        if heading is None:
            back, gap_needed = outward, 0.999 * START_GAP
        else:
            back = -np.array([np.cos(heading), np.sin(heading)])
            gap_needed = 0.5 * START_GAP
        probe = target + START_GAP * back
        clear = len(corners) == 0 or np.linalg.norm(corners - target, axis=1).min() >= VERTEX_CLEARANCE
        if clear and back @ outward > 0.5 and not contour.contains(probe)[0] \
                and contour_distance(starts, ends, probe) >= gap_needed:
            break
    else:
        raise RuntimeError(f'no valid start found on {shape} at scale {scale:g}')
    return PlanarStart(shape, scale, rotation, (float(probe[0]), float(probe[1])),
                       (float(target[0]), float(target[1])))
