"""The paper's 3D simulation (section 2.4): antennas probing objects, batched in PyBullet.

Each of N scenes holds one head with its two-joint antenna and one object. The whole shaft
from head to tip is the sensor: each step it is ray-cast against the scene, and the first
hit gives the contact flag, the contact distance along the antenna, the contact point and
the surface normal.

Contact policy (the antenna never passes through an object): the joints move by
dt * joint velocity, clamped to the joint limits; if the shaft at the new angles would hit
the object, the step is not taken, the joints stay, and the step reports contact with that
hit's distance, point and normal. The shaft at every accepted pose is therefore clear of
the object, so a ray never starts inside a shape (PyBullet would report no hit for a
convex one); the head itself is kept outside every object by the placement rules
(``random_scene``). A contact lasts several steps while the command keeps pushing in.

Objects are static triangle meshes (GEOM_FORCE_CONCAVE_TRIMESH: exact hits for the
non-convex torus, and hits from either side), each a placed copy of its shape's unit mesh:
PyBullet holds one body per shape, and a shaft is ray-cast in its object's own frame
(sim_bridge.pybullet_scene.PlacedCopies), so a scene costs nothing to set up.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from contour_net.model.actuation import checked_velocity
from contour_net.model.antenna import AntennaModel

from sim_bridge.bending_rod import HeldRods, RodStiffness
from sim_bridge.pybullet_scene import OwnsScenes, PlacedCopies, RayHits
from sim_bridge.shapes3d import base_mesh, place_mesh, random_rotation

# Base circumradius of every object at 100 % (section 3.3 scales 100-150 %). With the head at
# the origin and objects 20-30 units ahead an object subtends 0.12-0.27 rad, comparable to the
# searching circle (0.25 rad with Table 1's 3D column), which then rarely encloses an object
# without touching it, while 35 contacts (sampling circles of 0.035 rad) still encircle its
# silhouette about twice (docs/MODEL.md).
OBJECT_SIZE = 3.5


@dataclass(frozen=True)
class Scene3D:
    """One object's placement, the antenna's starting angles and the angles it first aims at."""

    shape: str
    scale: float
    rotation: tuple          # 3x3 rotation matrix, row-major, as nested tuples
    position: tuple          # (x, y, z) of the object's centre, head frame = world frame
    joints: tuple            # (alpha, beta) at the start [rad]
    aim: tuple               # (alpha, beta) the first searching circle passes through [rad]

    @property
    def origin(self):
        return self.joints

    def mesh(self):
        vertices, triangles = base_mesh(self.shape)
        return place_mesh(vertices, OBJECT_SIZE * self.scale, np.array(self.rotation),
                          self.position), triangles

    @property
    def radius(self) -> float:
        return OBJECT_SIZE * self.scale


def placed_objects(scenes: Sequence[Scene3D]) -> PlacedCopies:
    """The scenes' objects as placed copies of their unit meshes, ready for ray casts."""
    return PlacedCopies([s.shape for s in scenes], [s.radius for s in scenes],
                        [s.rotation for s in scenes], [s.position for s in scenes], base_mesh)


def joints_towards(point) -> np.ndarray:
    """Joint angles that point the antenna (head at the origin, identity head) at a point,
    or (N, 2) of them for points (N, 3)."""
    point = np.asarray(point, dtype=float)
    x, y, z = point[..., 0], point[..., 1], point[..., 2]
    return np.stack([np.arctan2(y, x), np.arctan2(z, np.hypot(x, y))], axis=-1)


def random_scene(shape: str, rng: np.random.Generator, antenna: AntennaModel = None,
                 scale=None, bearing=None) -> Scene3D:
    """Section 3.3 randomisation: scale 100-150 %, position x in [20, 30], y, z in [-5, 5],
    a uniformly random rotation, and a random initial antenna location around the object.

    The start is drawn near a random point inside the object (a random face's centroid moved
    INSIDE_DEPTH inwards): the antenna points START_GAP (random, radians of joint angle) beside
    that direction, clear of the object, and its first searching circle passes through it
    (contour_net.experiments.tracing.start_controller), so the first contact comes at once and at a random
    place on the silhouette (aiming at the centre would miss through the torus's hole; aiming
    at a vertex can graze past it).

    bearing: None draws the side of the start at random (the datasets); a fixed angle puts
    the start on that side of the aimed point. A CPG that starts at phase 0 heads along
    +alpha, so ``bearing=pi`` makes its first searching circle run into the object without
    being aimed (sim_node: the CPG node is not told the scene).
    """
    antenna = antenna or AntennaModel()
    for _draw in range(SCENE_DRAWS):
        spec = random_object(shape, rng, scale)
        start = aimed_start(spec, rng, antenna, bearing)
        if start is not None:
            return Scene3D(joints=start[0], aim=start[1], **spec)
    raise RuntimeError(f'no clear start found for {shape} in {SCENE_DRAWS} placements (bearing {bearing})')


def random_object(shape: str, rng: np.random.Generator, scale=None) -> dict:
    """Section 3.3's placement of one object (scale, rotation, position in the head frame), as
    Scene3D's fields."""
    scale = float(rng.uniform(1.0, 1.5)) if scale is None else float(scale)
    rotation = random_rotation(rng)
    position = np.array([rng.uniform(20, 30), rng.uniform(-5, 5), rng.uniform(-5, 5)])
    return dict(shape=shape, scale=scale, rotation=tuple(map(tuple, rotation)), position=tuple(position))


def aimed_start(spec: dict, rng: np.random.Generator, antenna: AntennaModel, bearing=None):
    """(joints, aim) of a start beside a random point inside the object ``spec`` (given from the
    antenna's base) whose shaft is clear of it (``random_scene``), or None if none was found."""
    unplaced = Scene3D(joints=(0.0, 0.0), aim=(0.0, 0.0), **spec)
    vertices, triangles = unplaced.mesh()
    objects = placed_objects([unplaced])
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    outward = np.cross(b - a, c - a)
    outward /= np.linalg.norm(outward, axis=1, keepdims=True)
    inside = (a + b + c) / 3 - INSIDE_DEPTH * outward
    for _attempt in range(START_ATTEMPTS):
        target = antenna.pointing_at(inside[rng.integers(len(inside))])
        side = rng.uniform(0, 2 * np.pi) if bearing is None else float(bearing)
        joints = antenna.clamp(target + rng.uniform(*START_GAP) * np.array([np.cos(side), np.sin(side)]))
        if not _shaft_blocked(objects, antenna, joints):
            return tuple(joints), tuple(target)
    return None


START_GAP = (0.03, 0.12)
# Start poses tried per placement; a placement with none clear (seen for about 1 seed in 700: a
# near, large tetrahedron with the start's side fixed by ``bearing``) is drawn again from the same
# generator, so every seed has a scene and the scenes that had one are unchanged.
START_ATTEMPTS = 1000
SCENE_DRAWS = 20
INSIDE_DEPTH = 0.3   # well inside the thinnest part (the torus tube, radius 0.35 * 3.5 = 1.2)


def _shaft_blocked(objects: PlacedCopies, antenna: AntennaModel, joints) -> bool:
    """Whether the shaft at ``joints`` (head at the origin) meets the one object of ``objects``."""
    return objects.meets(0, (0.0, 0.0, 0.0), antenna.tip(np.zeros(3), np.asarray(joints, float)[None])[0])


class SilhouetteCull:
    """Exact, conservative culling of shaft ray tests, in numpy for all antennas at once.

    Seen from the head, every object lies in front of the head (all vertices have positive
    depth along the direction to its centre), so its central (gnomonic) projection onto the
    plane at unit depth is a bounded set, contained in the convex hull of the projected
    vertices (equal to it for the convex objects; the torus's hole stays inside the hull).
    A shaft whose direction projects outside that hull, by more than MARGIN, cannot touch
    the object, and its PyBullet ray test is skipped. The answer is unchanged (a test
    compares culled and unculled runs); only pointless rays are saved.
    """

    # In the projection plane (tan of an angle, ~ radians here). PyBullet's hit points were
    # seen up to 6e-5 units outside the hull of the mesh it was given (scenes sit thousands of
    # units from the client's origin), i.e. ~3e-6 in this plane; 1e-3 is far above that and
    # still below one searching step (0.005 rad), so only a thin band around each
    # silhouette is ray-tested.
    MARGIN = 1e-3

    def __init__(self, head: np.ndarray, placed_vertices):
        from scipy.spatial import ConvexHull

        count = len(placed_vertices)
        self.basis = np.zeros((count, 3, 3))
        hulls = []
        for i, vertices in enumerate(placed_vertices):
            rel = np.asarray(vertices, float) - head
            axis = rel.mean(axis=0)
            axis /= np.linalg.norm(axis)
            e1 = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(axis, e1)
            self.basis[i] = np.stack([e1, e2, axis], axis=1)
            depth = rel @ axis
            if np.any(depth <= 0):
                raise ValueError(f'object {i} reaches behind the head; cannot cull its rays')
            plane = (rel @ self.basis[i][:, :2]) / depth[:, None]
            corners = plane[ConvexHull(plane).vertices]          # counter-clockwise
            edges = np.roll(corners, -1, axis=0) - corners
            normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
            normals /= np.linalg.norm(normals, axis=1, keepdims=True)
            hulls.append((normals, np.einsum('ij,ij->i', normals, corners), corners))
        width = max(len(n) for n, _, _ in hulls)
        self.normals = np.zeros((count, width, 2))
        self.offsets = np.full((count, width), np.inf)
        self.disc_centre = np.zeros((count, 2))
        self.disc_radius = np.zeros(count)
        for i, (normals, offsets, corners) in enumerate(hulls):
            self.normals[i, :len(normals)] = normals
            self.offsets[i, :len(offsets)] = offsets
            self.disc_centre[i] = corners.mean(axis=0)
            self.disc_radius[i] = np.linalg.norm(corners - self.disc_centre[i], axis=1).max() + self.MARGIN
        self.e1, self.e2, self.axis = (np.ascontiguousarray(self.basis[:, :, k]) for k in range(3))

    def keep(self, rows: np.ndarray) -> None:
        """Drop every object but ``rows`` (the batch's antennas that are still live)."""
        for name in ('basis', 'normals', 'offsets', 'disc_centre', 'disc_radius', 'e1', 'e2', 'axis'):
            setattr(self, name, getattr(self, name)[rows])

    def may_hit(self, index: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """(M,) bool: whether shafts along ``direction`` (M, 3) could touch objects ``index``.

        A disc around each hull screens all shafts cheaply; the hull's edges are tested only
        for the few inside their disc.
        """
        rows = slice(None) if len(index) == len(self.axis) else index
        depth = np.einsum('ij,ij->i', direction, self.axis[rows])
        with np.errstate(divide='ignore', invalid='ignore'):
            px = np.einsum('ij,ij->i', direction, self.e1[rows]) / depth
            py = np.einsum('ij,ij->i', direction, self.e2[rows]) / depth
        centre = self.disc_centre[rows]
        radius = self.disc_radius[rows]
        result = (depth > 0) & ((px - centre[:, 0]) ** 2 + (py - centre[:, 1]) ** 2 <= radius ** 2)
        close = np.flatnonzero(result)
        if len(close):
            scene = np.asarray(index)[close]
            outside = (self.normals[scene, :, 0] * px[close, None] + self.normals[scene, :, 1] * py[close, None]
                       - self.offsets[scene])
            result[close] = outside.max(axis=1) <= self.MARGIN
        return result


@dataclass
class AntennaStep:
    """Result of one world step, per antenna."""

    contact: np.ndarray        # (N,) bool
    distance: np.ndarray       # (N,) contact distance along the antenna from the head, NaN if none
    point: np.ndarray          # (N, 3) contact point (scene frame), NaN if none
    normal: np.ndarray         # (N, 3) unit surface normal facing the head, NaN if none
    joints: np.ndarray         # (N, 2) joint angles after the step
    torque: np.ndarray = None  # (N, 2) the joints' torque bending a flexible shaft [N m]; None: rigid


# Finding how deep a sliding flexible shaft is in its object (``AntennaWorld._hold_where_slid``):
# the first step back along the normal [rad of the shaft's direction], doublings of it at most,
# then bisections (a few milliradians to within a few microradians: well under a step's motion).
SLIDE_DEPTH_START = 1e-3
SLIDE_DOUBLINGS = 8
SLIDE_BISECTIONS = 5


def _where_hit(probe: RayHits, before: RayHits) -> RayHits:
    """``probe``'s hits where it hit, ``before``'s elsewhere."""
    keep = probe.hit
    pick = lambda new, old: np.where(keep.reshape((-1,) + (1,) * (new.ndim - 1)), new, old)   # noqa: E731
    return RayHits(hit=keep | before.hit, fraction=pick(probe.fraction, before.fraction), point=pick(probe.point, before.point),
                   normal=pick(probe.normal, before.normal), body=pick(probe.body, before.body))


class AntennaWorld(OwnsScenes):
    """N antenna-object pairs stepped together with batched ray casts."""

    PER_ANTENNA = ('joints', 'directions', 'scene_ids')
    PER_ANTENNA_LISTS = ('scenes_spec',)
    PER_ANTENNA_PARTS = ('cull',)

    def __init__(self, scenes: Sequence[Scene3D], dt: float, antenna: AntennaModel = None,
                 rod: RodStiffness | None = None):
        """``rod``: shafts that bend where they touch (sim_bridge.bending_rod), the motors turning
        on; None: rigid shafts, a move into the object is not taken."""
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f'dt must be > 0, got {dt!r}')
        self.scenes_spec = list(scenes)
        self.n = len(self.scenes_spec)
        self.dt = float(dt)
        self.antenna = antenna or AntennaModel()
        self.joints = np.array([s.joints for s in self.scenes_spec], dtype=float).reshape(self.n, 2)
        self.head = np.zeros(3)
        self.cull = SilhouetteCull(self.head, [s.mesh()[0] for s in self.scenes_spec])
        self.scenes = placed_objects(self.scenes_spec)
        self.scene_ids = np.arange(self.n)        # antenna row -> its scene (rows go as antennas finish)
        self.directions = self.antenna.direction(self.joints)    # (N, 3) each shaft's unit vector, kept current
        self.rods = None if rod is None else HeldRods(self.n, rod, self.antenna)
        if self.rods is not None:
            self.PER_ANTENNA_PARTS = (*type(self).PER_ANTENNA_PARTS, 'rods')
        blocked = self.shaft_hits(np.arange(self.n), self.joints, self.directions).hit
        if blocked.any():
            raise ValueError(f'antenna starts inside or through an object in scene(s) '
                             f'{np.flatnonzero(blocked).tolist()}')

    def shaft_hits(self, index: np.ndarray, joints: np.ndarray, direction=None) -> RayHits:
        """Ray casts of the antenna shafts (head to tip) of scenes ``index`` at ``joints`` (their
        unit ``direction``, when the caller has it)."""
        direction = self.antenna.direction(joints) if direction is None else direction
        near = np.flatnonzero(self.cull.may_hit(index, direction))
        hits = RayHits.empty(len(index))
        if len(near):
            tips = self.head + self.antenna.length * direction[near]
            found = self.scenes.cast(self.scene_ids[index[near]], np.broadcast_to(self.head, tips.shape), tips)
            for name in ('hit', 'fraction', 'point', 'normal', 'body'):
                getattr(hits, name)[near] = getattr(found, name)
        return hits

    def state(self) -> np.ndarray:
        """(N, 2) joint angles."""
        return self.joints.copy()

    def put_back(self, rows, joints) -> None:
        """Undo ``rows``' last move: rigid shafts back at ``joints``, stopped by something this
        world does not hold (the other antenna's shaft of a head, sim_bridge.pair_world)."""
        if self.rods is not None:
            raise ValueError('a flexible shaft stopped by another shaft is not modelled: rigid shafts only')
        self.joints[rows] = joints
        self.directions[rows] = self.antenna.direction(self.joints[rows])

    def control_normals(self, result: AntennaStep) -> np.ndarray:
        """Normals in command space for the surface-normal phase: J⁺n, the joint-space direction
        moving the antenna along the face normal (NaN without contact). Computed when asked,
        not every step: only the surface-normal phase needs it."""
        joint_normal = np.full((self.n, 2), np.nan)
        idx = np.flatnonzero(result.contact)
        if len(idx):
            joint_normal[idx] = self.antenna.normal_in_joint_space(result.joints[idx], result.normal[idx])
        return joint_normal

    def tip(self) -> np.ndarray:
        return self.antenna.tip(self.head, self.joints)

    def step(self, joint_velocity) -> AntennaStep:
        """Move every antenna by dt * joint velocity unless its shaft would enter its object (a
        flexible shaft is held where it touched instead, and bends as the motors turn on)."""
        velocity = checked_velocity(joint_velocity, self.n, 'joint velocity')
        target = self.antenna.moved(self.joints, velocity, self.dt)
        contact = np.zeros(self.n, dtype=bool)
        distance = np.full(self.n, np.nan)
        point = np.full((self.n, 3), np.nan)
        normal = np.full((self.n, 3), np.nan)
        torque = None
        held = None
        if self.rods is not None:
            torque = np.zeros((self.n, 2))
            held = np.flatnonzero(self.rods.held)
            if len(held):
                self._step_held(held, target[held], contact, distance, point, normal, torque)
        moving = np.flatnonzero(np.any(target != self.joints, axis=1))
        if held is not None and len(held):
            moving = moving[~np.isin(moving, held)]
        if len(moving):
            direction = self.antenna.direction(target[moving])
            hits = self.shaft_hits(moving, target[moving], direction)
            free = moving[~hits.hit]
            self.joints[free] = target[free]
            self.directions[free] = direction[~hits.hit]
            if hits.hit.any():
                idx = moving[hits.hit]
                contact[idx] = True
                distance[idx] = hits.fraction[hits.hit] * self.antenna.length
                point[idx] = hits.point[hits.hit]
                normal[idx] = hits.normal[hits.hit]
                if self.rods is not None:        # held from where the step began; the motors turn on
                    self.rods.hold(idx, self.joints[idx], self.directions[idx], distance[idx], point[idx], normal[idx])
                    self.joints[idx] = target[idx]
                    self.directions[idx] = direction[hits.hit]
                    torque[idx] = self.rods.torque(idx, self.joints[idx])
        return AntennaStep(contact=contact, distance=distance, point=point, normal=normal,
                           joints=self.joints.copy(), torque=torque)

    def _hold_where_slid(self, rows, joints, direction, hits: RayHits) -> None:
        """Hold ``rows``, whose undeformed shafts at ``joints`` enter their objects at ``hits``,
        bent as deep as they are in: back out along the surface normal (joint step p / |p|^2
        moves the shaft's normal part by one) to the angle where the shaft just meets the object,
        by doubling then bisection; the touch is where it meets it there."""
        way = self.rods.across_of(joints, direction, hits.normal)
        size = np.einsum('ij,ij->i', way, way)
        way = np.divide(way, size[:, None], out=np.zeros_like(way), where=size[:, None] > 1e-12)
        inside, outside = np.zeros(len(rows)), np.full(len(rows), SLIDE_DEPTH_START)
        touch = hits
        for _ in range(SLIDE_DOUBLINGS):
            probe = self.shaft_hits(rows, joints + outside[:, None] * way)
            if not probe.hit.any():
                break
            inside = np.where(probe.hit, outside, inside)
            touch = _where_hit(probe, touch)
            outside = np.where(probe.hit, 2 * outside, outside)
        for _ in range(SLIDE_BISECTIONS):
            middle = 0.5 * (inside + outside)
            probe = self.shaft_hits(rows, joints + middle[:, None] * way)
            inside, outside = np.where(probe.hit, middle, inside), np.where(probe.hit, outside, middle)
            touch = _where_hit(probe, touch)
        joints0 = joints + outside[:, None] * way
        self.rods.hold(rows, joints0, self.antenna.direction(joints0), touch.fraction * self.antenna.length,
                       touch.point, touch.normal)

    def _step_held(self, held, target, contact, distance, point, normal, torque) -> None:
        """Turn held shafts' motors on to ``target``: still held (the touch and its torque), or let go."""
        direction = self.antenna.direction(target)
        self.joints[held] = target
        self.directions[held] = direction
        hits = self.shaft_hits(held, target, direction)
        # slid off the face or back out: the undeformed shaft meets the object no more
        self.rods.release(held[~hits.hit])
        # back out at the hold but still in the object further on: slid along it, held anew there
        slid = self.rods.let_go(held, direction) & hits.hit
        if slid.any():
            self._hold_where_slid(held[slid], target[slid], direction[slid], hits.take(np.flatnonzero(slid)))
        still = held[hits.hit]
        contact[still] = True
        distance[still] = self.rods.distance[still]
        point[still] = self.rods.point[still]
        normal[still] = self.rods.normal[still]
        torque[still] = self.rods.torque(still, self.joints[still])
