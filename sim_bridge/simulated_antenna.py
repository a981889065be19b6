"""One simulated antenna, as a hardware driver would present it: the ROS-free core of sim_node.

A ``SimulatedAntenna`` wraps one scene of the batched worlds (``PlanarWorld`` for 2D,
``AntennaWorld`` for 3D) and turns each world step into a ``SensorFrame``: everything a real
antenna driver publishes for one control period. sim_node only moves frames onto topics, so
the offline equality test can run the very same object without ROS.

Scenes are drawn so that a CPG starting at phase 0 runs into the object on its first
searching circle (``random_scene(bearing=pi)`` / ``random_planar_start(heading=0)``): the CPG
node is not told where the object is, unlike the offline tracers, which aim the first circle.
That holds for the CPG ``placed_for`` names; ``contour-net up`` refuses a system whose cpg_node
runs with other values (contour_net.system.system_file).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from contour_net.model.actuation import checked_velocity
from contour_net.model.antenna import AntennaModel
from contour_net.model.controller import ContourNetController
from contour_net.model.params import default_params
from contour_net.model.resources import ClosesOnExit
from contour_net.model.shapes import RECOGNITION_SHAPES, WORLD_SHAPES, check_dims

from sim_bridge.placement import PLACED_FOR_PHASE
from sim_bridge.planar_world import random_planar_start
from sim_bridge.world3d import random_scene

UNAIMED_BEARING_3D = np.pi     # start beside the aimed point, opposite the phase-0 heading (+alpha)
UNAIMED_HEADING_2D = 0.0       # the phase-0 heading in the plane (+x)


@dataclass
class SensorFrame:
    """What the antenna senses at the end of one control period."""

    step: int                   # control step k; the frame is stamped k * dt
    contact: bool
    joints: np.ndarray          # (2,) joint angles [rad] (2D: probe position)
    velocity: np.ndarray        # (2,) joint velocity applied in the period that ended [rad/s]
    distance: float             # contact distance along the antenna from its base; NaN without contact or in 2D
    point: np.ndarray           # (3,) contact point in the antenna base frame; NaN without contact
    normal: np.ndarray          # (2,) surface normal in joint-velocity space; NaN without contact
    # (2,) the joints' torque bending a flexible shaft [N m] (sim_bridge.bending_rod); zero for a rigid one
    torque: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2))


# A calibration post: a small cube (half-size POST_HALF_SIZE) on the +alpha side of the start, its
# corner nearest the sweeping shaft at the distance asked for (within 0.1 units).
POST_HALF_SIZE = 0.3
POST_BEARING = 0.08           # rad of alpha from the start to the post's centre


def post_scene(distance: float, joints=(0.0, 0.0)):
    """A 3D scene with a calibration post: a shaft at ``joints`` turning alpha up touches its
    vertical edge at ``distance`` along the shaft (contour-net calibrate-contact)."""
    from sim_bridge.world3d import OBJECT_SIZE, Scene3D
    if not (np.isfinite(distance) and 2 * POST_HALF_SIZE < distance):
        raise ValueError(f'a post needs a distance beyond {2 * POST_HALF_SIZE} units, got {distance!r}')
    centre = distance - POST_HALF_SIZE
    alpha, beta = float(joints[0]) + POST_BEARING, float(joints[1])
    position = centre * np.array([np.cos(beta) * np.cos(alpha), np.cos(beta) * np.sin(alpha), np.sin(beta)])
    identity = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    return Scene3D('cube', POST_HALF_SIZE * np.sqrt(3) / OBJECT_SIZE, identity, tuple(position),
                   tuple(map(float, joints)), tuple(map(float, joints)))


def pick_shape(dims: int, shape: str, rng: np.random.Generator) -> str:
    """``shape`` itself, or for 'random' one of the recognition shapes of that dimension."""
    check_dims(dims)
    if shape == 'random':
        return str(RECOGNITION_SHAPES[dims][rng.integers(len(RECOGNITION_SHAPES[dims]))])
    if shape not in WORLD_SHAPES[dims]:
        raise ValueError(f'unknown {dims}D shape {shape!r}; known: random, {", ".join(WORLD_SHAPES[dims])}')
    return shape


def scene_for(dims: int, shape: str, seed: int, free_start_s: float = 0.0):
    """(shape, scene) that sim_node builds for these parameters: the paper's randomisation,
    with the start beside the object on the phase-0 heading (module docstring).

    free_start_s > 0 (3D): the start is moved back along the path the CPG of ``placed_for(3)``
    takes in free space, so the first contact comes after about that many seconds of
    free motion, as a real antenna started away from the object has (a contact sensor that
    learns the free-motion current needs them)."""
    rng = np.random.default_rng(seed)
    shape = pick_shape(dims, shape, rng)
    if dims == 2:
        return shape, random_planar_start(shape, rng, heading=UNAIMED_HEADING_2D)
    if free_start_s > 0:
        return shape, _free_start_scene(shape, rng, free_start_s)
    return shape, random_scene(shape, rng, bearing=UNAIMED_BEARING_3D)


def _free_start_scene(shape: str, rng: np.random.Generator, free_start_s: float, attempts: int = 200):
    """A paper scene whose aimed point the free CPG path (``placed_for(3)``) reaches after
    ``free_start_s``; drawn again until the first contact on that path comes between 0.7 and 1.3
    times that."""
    path = free_path(free_start_s, PLACED_FOR_PHASE)
    reach = path[int(round(free_start_s / default_params(3).dt))]
    for _attempt in range(attempts):
        scene = random_scene(shape, rng)
        start = np.asarray(scene.aim) - reach
        candidate = dataclasses.replace(scene, joints=tuple(start))
        if reaches_in(candidate, AntennaModel(), path, free_start_s):
            return candidate
    raise RuntimeError(f'no {shape} scene with {free_start_s} s of free motion found in {attempts} draws')


def free_path(free_start_s: float, phase: float) -> np.ndarray:
    """(K, 2) joint offsets from the start of a CPG of ``placed_for(3)``'s values at ``phase`` in free
    space, for 1.3 times ``free_start_s``."""
    params = default_params(3)
    steps = int(round(1.3 * free_start_s / params.dt))
    controller = ContourNetController(params, 1, phase=phase)
    path = [np.zeros(2)]
    for _ in range(steps):
        path.append(path[-1] + params.dt * controller.step(np.zeros(1, bool)).velocity[0])
    return np.array(path)


def reaches_in(scene, antenna: AntennaModel, path: np.ndarray, free_start_s: float) -> bool:
    """Whether ``antenna`` from ``scene.joints`` along ``path`` (free_path's) first meets the scene's
    object between 0.7 and 1.3 times ``free_start_s``, its start inside 90 % of the joint range and clear."""
    from sim_bridge.world3d import AntennaWorld
    start = np.asarray(scene.joints, float)
    if np.any(np.abs(start) > 0.9 * antenna.joint_limit):
        return False
    world = None
    try:
        world = AntennaWorld([scene], dt=default_params(3).dt, antenna=antenna)
        hits = world.shaft_hits(np.zeros(len(path), int), start + path)
    except ValueError:                          # the start itself is blocked
        return False
    finally:
        if world is not None:
            world.close()
    first = int(np.argmax(hits.hit)) if hits.hit.any() else None
    return first is not None and 0.7 * free_start_s <= first * default_params(3).dt


class SimulatedAntenna(ClosesOnExit):
    """One antenna against one object, stepped by joint velocity commands."""

    def __init__(self, dims: int, shape: str, seed: int, dt: float, free_start_s: float = 0.0, rod=None,
                 scene=None):
        """``rod``: a flexible shaft's ``RodStiffness`` (3D only); None: a rigid one. ``scene``: this
        3D scene (``post_scene``, say) instead of one drawn for shape and seed."""
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f'dt must be > 0, got {dt!r}')
        if rod is not None and dims != 3:
            raise ValueError('a flexible shaft is a 3D antenna\'s: the 2D probe has none')
        self.dims = dims
        self.flexible = rod is not None         # shafts that bend where they touch
        self.shape, self.scene = (scene.shape, scene) if scene is not None else scene_for(dims, shape, seed, free_start_s)
        self.dt = float(dt)
        self.step_count = 0
        if dims == 2:
            from sim_bridge.planar_world import PlanarWorld
            self.world = PlanarWorld([[self.scene.contour]], [self.scene.probe], dt=self.dt)
        else:
            from sim_bridge.world3d import AntennaWorld
            self.world = AntennaWorld([self.scene], dt=self.dt, rod=rod)
        self._frame = SensorFrame(0, False, self.world.state()[0], np.zeros(2), np.nan,
                                  np.full(3, np.nan), np.full(2, np.nan))

    def stamp_ns(self, step: int) -> int:
        """Sim time of step k in nanoseconds, exact on the dt grid (k * dt)."""
        return int(round(step * self.dt * 1e9))

    @property
    def frame(self) -> SensorFrame:
        """The latest frame (step 0: the start pose, no contact)."""
        return self._frame

    sides = ('',)          # one antenna, on the topics without a prefix (SimulatedHead has two)

    @property
    def frames(self) -> list:
        """[the latest frame]: the shape of SimulatedHead's frames, one per antenna."""
        return [self._frame]

    def step_all(self, velocities) -> list:
        """``step`` with the velocities of every antenna ((1, 2)), as SimulatedHead.step_all."""
        return [self.step(np.asarray(velocities, float).reshape(-1))]

    def step(self, velocity) -> SensorFrame:
        """Apply one period of joint velocity (2,) and sense; a bad command raises ValueError."""
        velocity = checked_velocity(np.asarray(velocity, float).reshape(1, -1), 1, 'joint velocity')[0]
        result = self.world.step(velocity[None])
        self.step_count += 1
        point = np.full(3, np.nan)
        contact = bool(result.contact[0])
        if contact:
            point[:result.point.shape[1]] = result.point[0]
            if self.dims == 2:
                point[2] = 0.0
        distance = float(result.distance[0]) if self.dims == 3 else np.nan
        normal = self.world.control_normals(result)[0] if contact else np.full(2, np.nan)
        torque = np.zeros(2) if getattr(result, 'torque', None) is None else result.torque[0].copy()
        self._frame = SensorFrame(self.step_count, contact, self.world.state()[0], velocity.copy(),
                                  distance, point, np.asarray(normal, float).copy(), torque)
        return self._frame

    def close(self) -> None:
        self.world.close()

