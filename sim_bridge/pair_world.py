"""A head with two antennae against one object per scene, batched over heads (beyond the paper).

Each antenna is stepped by an ``AntennaWorld`` of its own in which the head's objects are seen
from that antenna's base (moved by ``-base``) and the antenna has its mount's yaw and mirroring
(contour_net.model.pair): the same ray casts, culling and batching as one antenna, so an
antenna-step costs what it costs alone. Contact points and normals come back in the head frame.
Row 2h is head h's left antenna, 2h + 1 its right.

By default (``shafts='pass_through'``, for studies) the shafts are not obstacles to each other (a
shaft touching the other antenna is no object contact); the world measures their closest distance
every step (segment to segment) and counts a **crossing** each time a head's distance falls below
``clearance``, and keeps each head's smallest distance. With ``shafts='obstacles'`` (rigid shafts)
a step that would bring a head's shafts within ``clearance`` is undone for both antennae, as an
object stops a shaft, and both feel it: a **partner contact** (``PairStep.partner``, counted per
head in ``partner_contacts``), never an object contact, so the shafts never cross.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from contour_net.model.antenna import DEFAULT_LENGTH
from contour_net.model.pair import (HEAD_PAIR, SHAFT_CLEARANCE, SHAFT_RULES, shaft_distance, shaft_distance_along,
                                    territory_walls)

from sim_bridge.world3d import AntennaStep, AntennaWorld, Scene3D, _shaft_blocked, aimed_start, placed_objects, \
    random_object

SECOND_START_ATTEMPTS = 200
# The antenna that does not touch first starts from rest (joints 0: along its mount's yaw) or, where
# that shaft meets the object, from a random pose this far around rest.
SECOND_START_SPREAD = 0.5
# Aimed, the two start on their own sides of a vertical plane through the head's centre, each shaft
# this far from it (the head faces the object, left antenna left): so far that the shafts start
# SHAFT_CLEARANCE apart with room to spare, and a territory (contour_net.model.pair) holds from the start.
START_ROOM = SHAFT_CLEARANCE


@dataclass(frozen=True)
class PairScene:
    """One object (head frame) and where each antenna starts: ``joints[side]`` and, for the one
    that touches first (``first``), the point its first circle is aimed through (``aim``)."""

    shape: str
    scale: float
    rotation: tuple
    position: tuple
    joints: tuple            # ((alpha, beta) left, (alpha, beta) right), each in its own mount's convention
    aim: tuple               # per antenna, the point its first circle passes through (its start: unaimed)
    first: int = 0           # 0: the left antenna is the one a single antenna's run is compared with

    def seen_by(self, side: int, mounts=HEAD_PAIR) -> Scene3D:
        """The scene as antenna ``side``'s own world has it: the object from its base."""
        position = tuple(np.subtract(self.position, mounts[side].base))
        return Scene3D(self.shape, self.scale, self.rotation, position, tuple(self.joints[side]),
                       tuple(self.aim[side]))

    def mesh(self):
        """The object's (vertices, triangles) in the head frame."""
        return Scene3D(self.shape, self.scale, self.rotation, self.position, (0.0, 0.0), (0.0, 0.0)).mesh()

    def mirrored(self) -> 'PairScene':
        """The scene mirrored in the head's mid-plane (y -> -y): left and right swap roles. Only for
        objects whose unit mesh is its own mirror image (the cube, the soccer ball)."""
        m = np.diag([1.0, -1.0, 1.0])
        rotation = tuple(map(tuple, m @ np.array(self.rotation) @ m))
        return PairScene(self.shape, self.scale, rotation, tuple(m @ np.array(self.position)),
                         (self.joints[1], self.joints[0]), (self.aim[1], self.aim[0]), 1 - self.first)


def random_pair_scene(shape: str, rng: np.random.Generator, mounts=HEAD_PAIR, length: float = DEFAULT_LENGTH,
                      first: int | None = None, second: str = 'aimed', bearing=None) -> PairScene:
    """Section 3.3's object in the head frame; one antenna (left or right at random, or ``first``)
    starts aimed beside it as a single antenna does (``aimed_start``); the other (``second``)
    aimed beside it too (the head faces the object), or at rest (it has to find it).

    bearing: as for ``random_scene``, the side of each aimed start; ``pi`` places the object on
    the first searching circle of a CPG that starts at phase 0 (sim_node's head: pair)."""
    first = int(rng.integers(2)) if first is None else int(first)
    for _draw in range(20):
        spec = random_object(shape, rng)
        seen = dict(spec, position=tuple(np.subtract(spec['position'], mounts[first].base)))
        start = aimed_start(seen, rng, mounts[first].antenna(length), bearing)
        if start is None:
            continue
        other = 1 - first
        model = mounts[other].antenna(length)
        if second == 'aimed':
            seen_other = dict(spec, position=tuple(np.subtract(spec['position'], mounts[other].base)))
            for _attempt in range(SECOND_START_ATTEMPTS):
                other_start = aimed_start(seen_other, rng, model, bearing)
                if other_start is None:
                    break
                joints = [None, None]
                joints[first], joints[other] = start[0], other_start[0]
                aims = [None, None]
                aims[first], aims[other] = start[1], other_start[1]
                candidate = PairScene(aim=tuple(aims), joints=tuple(joints), first=first, **spec)
                if territory_walls(np.array(candidate.joints), mounts, length)[1][0] >= START_ROOM:
                    return candidate
            continue
        unplaced = Scene3D(**dict(spec, position=tuple(np.subtract(spec['position'], mounts[other].base))),
                           joints=(0.0, 0.0), aim=(0.0, 0.0))
        objects = placed_objects([unplaced])
        rest = np.zeros(2)
        for _attempt in range(SECOND_START_ATTEMPTS):
            if not _shaft_blocked(objects, model, rest):
                joints = [None, None]
                joints[first], joints[other] = start[0], tuple(rest)
                aims = [None, None]
                aims[first], aims[other] = start[1], tuple(rest)      # unaimed: a circle from rest
                candidate = PairScene(aim=tuple(aims), joints=tuple(joints), first=first, **spec)
                if shaft_distance(np.array(candidate.joints), mounts, length)[0] > 2 * SHAFT_CLEARANCE:
                    return candidate
            rest = rng.uniform(-SECOND_START_SPREAD, SECOND_START_SPREAD, 2)
    raise RuntimeError(f'no pair start found for {shape}')


@dataclass
class PairStep(AntennaStep):
    """An AntennaStep of 2H antennae (head frame) and each head's shaft distance after the step."""

    shaft_distance: np.ndarray = None      # (H,)
    partner: np.ndarray = None             # (2H,) bool: stopped by the other shaft of its head (shafts='obstacles')


class PairWorld:
    """H heads of two antennae, each head against its own object, stepped together."""

    def __init__(self, scenes, dt: float, mounts=HEAD_PAIR, length: float = DEFAULT_LENGTH,
                 clearance: float = SHAFT_CLEARANCE, rod=None, shafts: str = 'pass_through'):
        if shafts not in SHAFT_RULES:
            raise ValueError(f'shafts must be one of {", ".join(SHAFT_RULES)}, got {shafts!r}')
        if shafts == 'obstacles' and rod is not None:
            raise ValueError('shafts: obstacles is for rigid shafts: a flexible shaft stopped by another is not modelled')
        self.shafts = shafts
        self.scenes_spec = list(scenes)
        self.heads = len(self.scenes_spec)
        self.n = 2 * self.heads
        self.dt = float(dt)
        self.mounts, self.length, self.clearance = tuple(mounts), float(length), float(clearance)
        self.bases = np.array([m.base for m in self.mounts], float)
        self.sides = []
        try:
            for side in (0, 1):
                self.sides.append(AntennaWorld([s.seen_by(side, self.mounts) for s in self.scenes_spec], dt,
                                               self.mounts[side].antenna(self.length), rod=rod))
        except BaseException:
            self.close()
            raise
        self.distance = shaft_distance(self.state(), self.mounts, self.length)
        self.min_clearance = self.distance.copy()
        self.crossings = np.zeros(self.heads, dtype=np.int64)
        self.partner_contacts = np.zeros(self.heads, dtype=np.int64)    # onsets, per head
        self._touching = self.distance < self.clearance
        self._blocked = np.zeros(self.heads, bool)
        self._last = None

    def state(self) -> np.ndarray:
        """(2H, 2) joint angles, rows in head order (left, right, left, ...)."""
        joints = np.empty((self.n, 2))
        joints[0::2], joints[1::2] = self.sides[0].state(), self.sides[1].state()
        return joints

    def step(self, joint_velocity) -> PairStep:
        velocity = np.asarray(joint_velocity, float).reshape(self.n, 2)
        before = [world.state() for world in self.sides] if self.shafts == 'obstacles' else None
        results = [world.step(velocity[side::2]) for side, world in enumerate(self.sides)]
        self._last = results
        out = PairStep(contact=np.empty(self.n, bool), distance=np.empty(self.n), point=np.empty((self.n, 3)),
                       normal=np.empty((self.n, 3)), joints=np.empty((self.n, 2)),
                       torque=None if results[0].torque is None else np.empty((self.n, 2)))
        for side, result in enumerate(results):
            out.contact[side::2] = result.contact
            out.distance[side::2] = result.distance
            out.point[side::2] = result.point + self.bases[side]        # head frame (NaN stays NaN)
            out.normal[side::2] = result.normal
            out.joints[side::2] = result.joints
            if out.torque is not None:
                out.torque[side::2] = result.torque
        previous = self.distance
        self.distance = shaft_distance_along(self.sides[0].directions, self.sides[1].directions, self.mounts,
                                             self.length)
        out.partner = np.zeros(self.n, bool)
        if before is not None:
            self._stop_at_partner(before, previous, out)
        touching = self.distance < self.clearance
        if np.count_nonzero(touching):
            self.crossings += touching & ~self._touching
        self._touching = touching
        np.minimum(self.min_clearance, self.distance, out=self.min_clearance)
        out.shaft_distance = self.distance            # a fresh array each step: the step's own
        return out

    def _stop_at_partner(self, before, previous, out: PairStep) -> None:
        """Heads whose step brought the shafts closer, within the clearance (a step apart is
        free): both antennae back where the step began, each with a partner contact and no object
        contact this step."""
        blocked = (self.distance < self.clearance) & (self.distance < previous)
        heads = np.flatnonzero(blocked)
        if len(heads):
            for side, world in enumerate(self.sides):
                world.put_back(heads, before[side][heads])
                rows = 2 * heads + side
                out.joints[rows] = before[side][heads]
                out.contact[rows], out.partner[rows] = True, True
                out.distance[rows], out.point[rows], out.normal[rows] = np.nan, np.nan, np.nan
            self.distance[heads] = shaft_distance_along(self.sides[0].directions[heads],
                                                        self.sides[1].directions[heads], self.mounts, self.length)
        self.partner_contacts += blocked & ~self._blocked
        self._blocked = blocked

    def control_normals(self, result: PairStep) -> np.ndarray:
        """Surface normals in each antenna's own command space (its mount's kinematics)."""
        normals = np.full((self.n, 2), np.nan)
        for side, (world, own) in enumerate(zip(self.sides, self._last)):
            normals[side::2] = world.control_normals(own)
        if result.partner is not None:
            normals[result.partner] = np.nan                  # the other shaft is no surface to follow
        return normals

    def close(self) -> None:
        for world in self.sides:
            world.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def single_scene(scene: PairScene, mounts=HEAD_PAIR) -> Scene3D:
    """The scene of the antenna that touches first, alone on the head: a single antenna's run on
    it is what that antenna of the pair does in ``independent`` mode."""
    return scene.seen_by(scene.first, mounts)


def replace_joints(scene: PairScene, side: int, joints) -> PairScene:
    """``scene`` with antenna ``side`` starting at ``joints``, unaimed (its first circle from there)."""
    both, aims = list(scene.joints), list(scene.aim)
    both[side] = aims[side] = tuple(joints)
    return dataclasses.replace(scene, joints=tuple(both), aim=tuple(aims))
