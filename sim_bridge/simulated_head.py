"""A head of two simulated antennae, as a driver of two antennae would present it (beyond the paper).

The ROS-free core of sim_node's ``head: pair``, as ``SimulatedAntenna`` is of its single
antenna: one ``PairWorld`` scene, each antenna (``SIDES``: left, right) sensing its own
``SensorFrame`` per control period. The scene is placed so that both CPGs, each starting at
``HEAD_PLACED_FOR_PHASE``, run into the object on their first searching circle without being
aimed. Each antenna starts on the outer side of the point its circle passes through
(``HEAD_START_BEARING``: +alpha, outward for both mounts), so the two start on their own sides
of the head, as the offline pair scenes do (``START_ROOM``); a CPG at phase -pi heads along
-alpha, back into the object. Contact points are in the head frame.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from contour_net.model.actuation import checked_velocity
from contour_net.model.pair import HEAD_PAIR, SHAFT_CLEARANCE, SIDES, shaft_distance
from contour_net.model.params import default_params
from contour_net.model.resources import ClosesOnExit

from sim_bridge.pair_world import PairScene, PairWorld, random_pair_scene
from sim_bridge.placement import HEAD_FREE_START_PHASE
from sim_bridge.simulated_antenna import SensorFrame, free_path, pick_shape, reaches_in

HEAD_START_BEARING = 0.0          # each start on the +alpha (outward) side of its aimed point


def head_scene_for(shape: str, seed: int, free_start_s: float = 0.0):
    """(shape, PairScene) that sim_node builds with ``head: pair`` for these parameters.

    free_start_s > 0: each antenna's start is moved back along the path its CPG (``head_placed_for``)
    takes in free space, so its first contact comes after about that long (as for one antenna,
    ``scene_for``): a contact sensor that learns the free-motion current needs it."""
    rng = np.random.default_rng(seed)
    shape = pick_shape(3, shape, rng)
    if free_start_s > 0:
        return shape, _free_start_head(shape, rng, free_start_s)
    return shape, random_pair_scene(shape, rng, bearing=HEAD_START_BEARING)


def _free_start_head(shape: str, rng: np.random.Generator, free_start_s: float, attempts: int = 200) -> PairScene:
    """A head scene whose two aimed points the free CPG paths reach after ``free_start_s``, each
    antenna's first contact on that path between 0.7 and 1.3 times it, the shafts apart at the start."""
    path = free_path(free_start_s, HEAD_FREE_START_PHASE)
    reach = path[int(round(free_start_s / default_params(3).dt))]
    for _attempt in range(attempts):
        scene = random_pair_scene(shape, rng, bearing=HEAD_START_BEARING)
        starts = tuple(tuple(np.asarray(aim) - reach) for aim in scene.aim)
        candidate = dataclasses.replace(scene, joints=starts)
        if shaft_distance(np.array(starts))[0] <= 2 * SHAFT_CLEARANCE:
            continue
        if all(reaches_in(candidate.seen_by(side), HEAD_PAIR[side].antenna(), path, free_start_s) for side in (0, 1)):
            return candidate
    raise RuntimeError(f'no {shape} head scene with {free_start_s} s of free motion found in {attempts} draws')


class SimulatedHead(ClosesOnExit):
    """Two antennae on one head against one 3D object, stepped by both antennae's joint velocities."""

    dims = 3
    sides = SIDES

    def __init__(self, shape: str, seed: int, dt: float, free_start_s: float = 0.0, rod=None,
                 shafts: str = 'pass_through'):
        """``rod``: flexible shafts' ``RodStiffness`` (sim_bridge.bending_rod); None: rigid ones.
        ``shafts``: PairWorld's rule (obstacles: a partner contact is a contact with no point)."""
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f'dt must be > 0, got {dt!r}')
        self.shape, self.scene = head_scene_for(shape, seed, free_start_s)
        self.dt = float(dt)
        self.flexible = rod is not None         # shafts that bend where they touch
        self.step_count = 0
        self.mounts = HEAD_PAIR
        self.world = PairWorld([self.scene], dt=self.dt, mounts=self.mounts, rod=rod, shafts=shafts)
        joints = self.world.state()
        self._frames = [SensorFrame(0, False, joints[side], np.zeros(2), np.nan, np.full(3, np.nan),
                                    np.full(2, np.nan)) for side in range(len(self.sides))]

    def stamp_ns(self, step: int) -> int:
        """Sim time of step k in nanoseconds, exact on the dt grid (k * dt)."""
        return int(round(step * self.dt * 1e9))

    @property
    def frames(self) -> list:
        """The latest frame of each antenna, in ``sides`` order (step 0: the start poses)."""
        return list(self._frames)

    def step_all(self, velocities) -> list:
        """Apply one period of joint velocity ((2, 2): a row per antenna) and sense; a bad command
        raises ValueError and moves neither antenna."""
        velocities = checked_velocity(np.asarray(velocities, float).reshape(len(self.sides), -1), len(self.sides),
                                      'joint velocity')
        result = self.world.step(velocities)
        self.step_count += 1
        normals = self.world.control_normals(result) if result.contact.any() else np.full((len(self.sides), 2), np.nan)
        joints = self.world.state()
        self._frames = [SensorFrame(self.step_count, bool(result.contact[side]), joints[side], velocities[side].copy(),
                                    float(result.distance[side]), result.point[side].copy(),
                                    np.asarray(normals[side], float).copy(),
                                    np.zeros(2) if result.torque is None else result.torque[side].copy())
                        for side in range(len(self.sides))]
        return self.frames

    @property
    def partner_contacts(self) -> int:
        """How often the shafts have stopped each other (onsets; shafts='obstacles')."""
        return int(self.world.partner_contacts[0])

    @property
    def shaft_distance(self) -> float:
        """The two shafts' closest distance now (the world counts crossings below its clearance)."""
        return float(self.world.distance[0])

    def close(self) -> None:
        self.world.close()
