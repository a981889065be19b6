"""Offline tracing: the Contour-Net controller driving probes in the planar world.

The loop here is the closed loop of figure 1: the contact sensed after step k-1 goes into
controller step k, whose velocity command moves the probe in world step k. The same loop
serves a single trace (figure 2B), the robustness sweep (figure 3B) and, batched, the 2D
datasets.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from sim_bridge.planar_world import PlanarWorld
from sim_bridge.shapes2d import Contour, base_shape, place

from .controller import ContourNetController
from .params import ContourNetParams

NORMAL_SOURCES = ('subsample', 'ray')


@dataclass
class ContactEvents:
    """Contact events of a batch, in the order they happened."""

    step: list = field(default_factory=list)        # controller step of the event
    antenna: list = field(default_factory=list)     # which probe
    point: list = field(default_factory=list)       # (2,) contact point, scene-local
    derivative: list = field(default_factory=list)  # (2,) oscillator (x', y') at the event

    def for_antenna(self, i: int):
        mask = np.asarray(self.antenna) == i
        if not mask.any():
            return np.zeros(0, int), np.zeros((0, 2)), np.zeros((0, 2))
        return (np.asarray(self.step)[mask], np.asarray(self.point)[mask],
                np.asarray(self.derivative)[mask])

    def counts(self, n: int) -> np.ndarray:
        return np.bincount(np.asarray(self.antenna, dtype=np.int64), minlength=n)


@dataclass
class PlanarRun:
    """Everything a planar run recorded."""

    events: ContactEvents
    contact: np.ndarray                 # (steps, N) contact flags sensed after each step
    path: np.ndarray | None             # (steps + 1, N, 2) probe positions, if recorded
    steps: int
    wall_s: float


def run_planar(controller: ContourNetController, world: PlanarWorld, steps: int, *,
               normal_source: str = 'subsample', record_path: bool = True,
               done=None, progress=None) -> PlanarRun:
    """Close the loop for ``steps`` control periods.

    done: optional callable(position (N, 2)) -> (N,) bool; a probe that is done is held
        still (zero velocity, no ray cast) for the rest of the run.
    progress: optional callable(n_steps) called after each step (e.g. a tqdm update).
    """
    if normal_source not in NORMAL_SOURCES:
        raise ValueError(f'normal_source must be one of {NORMAL_SOURCES}, got {normal_source!r}')
    if controller.n != world.n:
        raise ValueError(f'controller has {controller.n} antennas, world {world.n}')
    n = world.n
    want_normals = controller.params.normal_phase
    events = ContactEvents()
    contact_log = np.zeros((steps, n), dtype=bool)
    path = np.empty((steps + 1, n, 2)) if record_path else None
    if record_path:
        path[0] = world.position
    contact = np.zeros(n, dtype=bool)
    point = np.full((n, 2), np.nan)
    normal = np.full((n, 2), np.nan)
    finished = np.zeros(n, dtype=bool)
    t0 = time.perf_counter()
    for k in range(steps):
        out = controller.step(contact, normal if want_normals else None)
        if out.event.any():
            for i in np.flatnonzero(out.event):
                events.step.append(k)
                events.antenna.append(int(i))
                events.point.append(point[i].copy())
                events.derivative.append(out.state_derivative[i].copy())
        velocity = out.velocity
        if finished.any():
            velocity = np.where(finished[:, None], 0.0, velocity)
        result = world.step(velocity)
        contact, point = result.contact, result.point
        if want_normals and contact.any():
            normal = np.full((n, 2), np.nan)
            idx = np.flatnonzero(contact)
            if normal_source == 'ray':
                normal[idx] = result.normal[idx]
            else:
                normal[idx] = world.estimate_normals(idx, result.position[idx])
        contact_log[k] = contact
        if record_path:
            path[k + 1] = result.position
        if done is not None:
            finished |= np.asarray(done(result.position), dtype=bool)
            if finished.all():
                contact_log = contact_log[:k + 1]
                if record_path:
                    path = path[:k + 2]
                steps = k + 1
                if progress is not None:
                    progress(1)
                break
        if progress is not None:
            progress(1)
    return PlanarRun(events=events, contact=contact_log, path=path, steps=steps,
                     wall_s=time.perf_counter() - t0)


def count_rising_edges(contact: np.ndarray) -> np.ndarray:
    """Contact events per probe counted from the flags alone (independent of the controller)."""
    contact = np.asarray(contact, dtype=bool)
    previous = np.vstack([np.zeros((1, contact.shape[1]), bool), contact[:-1]])
    return (contact & ~previous).sum(axis=0)


def perimeter_coverage(contour: Contour, contact_points: np.ndarray, tolerance: float,
                       spacing: float = 0.005) -> float:
    """Share of the contour's length lying within ``tolerance`` of some contact point."""
    samples = contour.perimeter_samples(spacing)
    points = np.asarray(contact_points, float).reshape(-1, 2)
    points = points[np.isfinite(points).all(axis=1)]
    if len(points) == 0:
        return 0.0
    nearest = np.full(len(samples), np.inf)
    for lo in range(0, len(points), 256):
        d = np.linalg.norm(samples[:, None, :] - points[None, lo:lo + 256, :], axis=2)
        nearest = np.minimum(nearest, d.min(axis=1))
    return float(np.mean(nearest <= tolerance))


@dataclass(frozen=True)
class PlanarStart:
    """A randomised 2D trial: object pose and the probe's starting point and phase."""

    shape: str
    scale: float
    rotation: float
    probe: tuple[float, float]
    phase: float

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


def random_planar_start(shape: str, rng: np.random.Generator, scale=None) -> PlanarStart:
    """Section 3.1 randomisation: size 100-200 %, rotation 0-360 degrees, random first contact.

    A point is drawn uniformly along the placed contour (at least VERTEX_CLEARANCE from a
    vertex); the probe starts START_GAP outside it along the outward normal, its first
    search velocity aimed at that point, so the first contact lands there (the search
    circle bends the path by about 0.01 units on the way). Starts that would lie inside the
    shape (possible in the star's notches) are drawn again.
    """
    scale = float(rng.uniform(1.0, 2.0)) if scale is None else float(scale)
    rotation = float(rng.uniform(0.0, 2 * np.pi))
    contour = Contour(place(base_shape(shape), scale, rotation))
    starts, ends = contour.segments()
    corners = sharp_corners(contour)
    for _attempt in range(1000):
        target, edge = contour.point_at(rng.uniform(0.0, contour.length))
        outward = np.array([edge[1], -edge[0]])  # counter-clockwise polygons: outside is right
        probe = target + START_GAP * outward
        clear = len(corners) == 0 or np.linalg.norm(corners - target, axis=1).min() >= VERTEX_CLEARANCE
        if clear and not contour.contains(probe)[0] \
                and contour_distance(starts, ends, probe) >= 0.999 * START_GAP:
            break
    else:
        raise RuntimeError(f'no valid start found on {shape} at scale {scale:g}')
    return PlanarStart(shape, scale, rotation, (float(probe[0]), float(probe[1])),
                       float(np.arctan2(-outward[1], -outward[0])))


def start_controller(params: ContourNetParams, starts) -> ContourNetController:
    """Controllers whose first velocity points the way each start asks (s1, s2 respected)."""
    phases = np.array([s.phase for s in starts])
    # The state must point along (cos, sin) / s for the velocity (s1 x, s2 y) to point there.
    direction = np.stack([np.cos(phases) / params.s1, np.sin(phases) / params.s2], axis=1)
    return ContourNetController(params, n=len(starts),
                                phase=np.arctan2(direction[:, 1], direction[:, 0]))


def trace_planar_shape(shape: str, params: ContourNetParams, seed: int = 0, steps: int = 4000,
                       scale=None, normal_source: str = 'subsample'):
    """One trace of figure 2B; returns (summary dict, start, run)."""
    rng = np.random.default_rng(seed)
    start = random_planar_start(shape, rng, scale)
    contour = start.contour
    t0 = time.perf_counter()
    controller = start_controller(params, [start])
    with PlanarWorld([[contour]], [start.probe], dt=params.dt) as world:
        run = run_planar(controller, world, steps, normal_source=normal_source)
    _, points, _ = run.events.for_antenna(0)
    summary = {
        'dims': 2,
        'shape': shape,
        'seed': seed,
        'scale': start.scale,
        'rotation_deg': float(np.degrees(start.rotation)),
        'normal_phase': params.normal_phase,
        'steps': run.steps,
        'contacts': int(count_rising_edges(run.contact[:-1])[0]),  # the events the controller sensed
        'phase_forwards': int(controller.phase_forwards[0]),
        'sim_time_s': run.steps * params.dt,
        'perimeter_coverage': perimeter_coverage(contour, points, params.sampling_radius),
        'coverage_tolerance': params.sampling_radius,
        'wall_s': time.perf_counter() - t0,
    }
    return summary, start, run
