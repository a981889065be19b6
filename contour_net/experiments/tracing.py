"""Offline tracing: the Contour-Net controller driving probes in the planar world.

The loop here is the closed loop of figure 1: the contact sensed after step k-1 goes into
controller step k, whose velocity command moves the antenna in world step k. The same loop
serves the planar world and the 3D antenna world, a single trace (figures 2B, 4) and, batched,
the robustness sweep (figure 3B) and the datasets.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from sim_bridge.planar_world import PlanarWorld, random_planar_start
from sim_bridge.shapes2d import Contour

from contour_net.model.controller import ContourNetController
from contour_net.model.params import ContourNetParams
from contour_net.model.shapes import WORLD_SHAPES

# The step budgets, in one place with why they differ. A single trace runs the paper's figure
# 2B length (TRACE_STEPS, 80 s). A dataset scan may take SCAN_STEP_BUDGET steps for its
# SCAN_CONTACTS contacts (they take ~3000-3500: docs/MODEL.md), so nearly every scan is full. The
# recovery study asks whether the 35th contact comes within the figure's length in 2D, where a
# star that loses its surface shows as one that does not, and gives 3D the scans' budget.
TRACE_STEPS = 4000
SCAN_STEP_BUDGET = {2: 6000, 3: 6000}
RECOVERY_STEP_BUDGET = {2: TRACE_STEPS, 3: SCAN_STEP_BUDGET[3]}


@dataclass
class ContactEvents:
    """Contact events of a batch, in the order they happened."""

    step: list = field(default_factory=list)        # controller step of the event
    antenna: list = field(default_factory=list)     # which antenna / probe
    point: list = field(default_factory=list)       # contact point, scene frame
    derivative: list = field(default_factory=list)  # (2,) oscillator (x', y') at the event
    distance: list = field(default_factory=list)    # contact distance along the antenna (3D), NaN in 2D

    def _columns(self):
        """(antenna, step, point, derivative, distance) as arrays, correctly shaped when empty."""
        if not self.antenna:
            return (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 2)),
                    np.zeros(0))
        return (np.asarray(self.antenna, dtype=np.int64), np.asarray(self.step), np.asarray(self.point),
                np.asarray(self.derivative), np.asarray(self.distance))

    def for_antenna(self, i: int):
        """(steps, points, derivatives, distances) of antenna i's events."""
        antenna, *columns = self._columns()
        mask = antenna == i
        return tuple(column[mask] for column in columns)

    def per_antenna(self, n: int):
        """``for_antenna(i)`` for every i in one pass (for batches of thousands)."""
        antenna, *columns = self._columns()
        order = np.argsort(antenna, kind='stable')          # keeps time order within an antenna
        bounds = np.searchsorted(antenna[order], np.arange(n + 1))
        for lo, hi in zip(bounds[:-1], bounds[1:]):
            rows = order[lo:hi]
            yield tuple(column[rows] for column in columns)


@dataclass
class ClosedLoopRun:
    """Everything a closed-loop run recorded."""

    events: ContactEvents
    contact: np.ndarray                 # (steps, N) contact flags sensed after each step
    path: np.ndarray | None             # (steps + 1, N, 2) world state (probe position or joints)
    steps: int
    wall_s: float


def run_closed_loop(controller: ContourNetController, world, steps: int, *,
                    record_path: bool = True, done=None, progress=None,
                    enough_events: int | None = None, record_events: bool = True) -> ClosedLoopRun:
    """Close the loop of figure 1 for ``steps`` control periods.

    world: a PlanarWorld or an AntennaWorld (anything with ``n``, ``state()``,
        ``step(velocity)`` returning contact flags and points, and
        ``control_normals(result)`` giving surface normals in command space).
    done: optional callable(state (N, 2)) -> (N,) bool; an antenna that is done leaves the
        run (from then on it is held still: no contact, no event, its path constant), and
        the run ends when all are.
    progress: optional callable(n_steps) called after each step (e.g. a tqdm update).
    enough_events: an antenna with this many contact events on the object is done too (a dataset
        needs its 35 contacts and no more); its events up to then are those of a full-length run.
    record_events: False keeps neither the events nor the contact flags (a sweep that only
        asks ``done`` of 2000 probes over 100 000 steps would hold a gigabyte of them).

    Antennas that are done are dropped from the batch (``world.keep``, ``controller.take``)
    once they are a sizeable share of it, so later steps cost only the live ones; the
    controller's rows get each antenna's state from when it was dropped. A world without
    ``keep`` holds them still instead; the recorded run is the same either way.
    """
    if controller.n != world.n:
        raise ValueError(f'controller has {controller.n} antennas, world {world.n}')
    n = world.n
    want_normals = controller.params.normal_phase
    events = ContactEvents()
    contact_log = np.zeros((steps if record_events else 0, n), dtype=bool)
    path = np.empty((steps + 1, n, 2)) if record_path else None
    state_all = world.state()
    if record_path:
        path[0] = state_all
    can_drop = hasattr(world, 'keep')
    live = np.arange(n)                     # global id of each row of ``working`` and the world
    working = controller
    contact = np.zeros(n, dtype=bool)
    point = distance = None
    normal = None
    finished = np.zeros(n, dtype=bool)      # global: done, out of the run
    event_count = np.zeros(n, dtype=np.int64)
    watching = done is not None or enough_events is not None
    needs_pose = getattr(controller, 'needs_pose', False)   # a pair's coupling works on joints and contact points
    held = finished[live]                   # the rows done but not yet dropped (each step's ``leaving``)
    any_held = 0                            # count_nonzero(held): cheaper than .any() on small arrays
    t0 = time.perf_counter()
    for k in range(steps):
        if any_held:
            contact = contact & ~held       # a held antenna senses nothing new
        out = working.step(contact, normal, joints=state_all[live], points=point) if needs_pose else \
            working.step(contact, normal)
        if (record_events or enough_events is not None) and np.count_nonzero(out.event):
            fresh = out.event & ~held
            # a contact without a point (the other shaft of a pair, shafts='obstacles') is an event
            # of the CPG but no object contact: it does not count towards enough_events
            event_count[live] += fresh if point is None else fresh & ~np.isnan(point[:, 0])
            for i in np.flatnonzero(fresh) if record_events else ():
                events.step.append(k)
                events.antenna.append(int(live[i]))
                events.point.append(point[i].copy())
                events.derivative.append(out.state_derivative[i].copy())
                events.distance.append(float(distance[i]) if distance is not None else np.nan)
        velocity = out.velocity
        if any_held:
            velocity = np.where(held[:, None], 0.0, velocity)
        result = world.step(velocity)
        contact, point = result.contact, result.point
        distance = getattr(result, 'distance', None)
        normal = world.control_normals(result) if want_normals and np.count_nonzero(contact) else None
        if record_events:
            contact_log[k, live] = contact
        state = result.position if hasattr(result, 'position') else result.joints
        state_all[live] = state
        if record_path:
            path[k + 1] = state_all
        if progress is not None:
            progress(1)
        if watching:
            if done is not None:
                finished |= np.asarray(done(state_all), dtype=bool)
            if enough_events is not None:
                finished |= event_count >= enough_events
            if np.count_nonzero(finished) == n:
                steps = k + 1
                contact_log = contact_log[:steps]
                if record_path:
                    path = path[:steps + 1]
                break
            held = finished[live]
            any_held = np.count_nonzero(held)
            if can_drop and any_held * 8 >= len(live):      # drop them once they are 1/8 of the batch
                stay = np.flatnonzero(~held)
                gone = np.flatnonzero(held)
                if working is not controller:
                    controller.put(live[gone], working.take(gone))
                working = working.take(stay)
                world.keep(stay)
                live = live[stay]
                contact = contact[stay]
                point = point[stay]
                distance = distance[stay] if distance is not None else None
                normal = normal[stay] if normal is not None else None
                held, any_held = held[stay], 0
    if working is not controller:
        controller.put(live, working)
    return ClosedLoopRun(events=events, contact=contact_log, path=path, steps=steps,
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


def start_controller(params: ContourNetParams, starts) -> ContourNetController:
    """Controllers in searching mode whose first searching circle passes through each
    start's ``aim`` point (in command space: the plane, or joint angles).

    The searching circle turns counter-clockwise with radius R = s mu / omega, so to pass
    through a point at chord length c the heading must be turned clockwise from the chord
    by the tangent-chord angle asin(c / 2R). With s1 != s2 the path is an ellipse and only
    the heading is aimed.
    """
    origin = np.array([s.origin for s in starts], dtype=float)
    chord = np.array([s.aim for s in starts], dtype=float) - origin
    heading = np.arctan2(chord[:, 1], chord[:, 0])
    if params.s1 == params.s2:
        radius = params.s1 * params.mu_searching / params.omega_searching
        heading -= np.arcsin(np.minimum(1.0, np.linalg.norm(chord, axis=1) / (2 * radius)))
    # The state must point along (cos, sin) / s for the velocity (s1 x, s2 y) to point there.
    direction = np.stack([np.cos(heading) / params.s1, np.sin(heading) / params.s2], axis=1)
    return ContourNetController(params, n=len(starts),
                                phase=np.arctan2(direction[:, 1], direction[:, 0]))


def trace_planar_shape(shape: str, params: ContourNetParams, seed: int = 0, steps: int = TRACE_STEPS,
                       scale=None, normal_source: str = 'subsample'):
    """One trace of figure 2B; returns (summary dict, start, run)."""
    rng = np.random.default_rng(seed)
    start = random_planar_start(shape, rng, scale)
    contour = start.contour
    t0 = time.perf_counter()
    controller = start_controller(params, [start])
    with PlanarWorld([[contour]], [start.probe], dt=params.dt, normal_source=normal_source) as world:
        run = run_closed_loop(controller, world, steps)
    _, points, _, _ = run.events.for_antenna(0)
    summary = _trace_summary(2, shape, seed, start.scale, params, controller, run, t0)
    summary.update({
        'rotation_deg': float(np.degrees(start.rotation)),
        'perimeter_coverage': perimeter_coverage(contour, points, params.sampling_radius),
        'coverage_tolerance': params.sampling_radius,
    })
    return summary, start, run


def _trace_summary(dims, shape, seed, scale, params, controller, run, t0) -> dict:
    """The keys every single-trace summary has (`contour-net trace --json`)."""
    return {
        'dims': dims,
        'shape': shape,
        'seed': seed,
        'scale': scale,
        'normal_phase': params.normal_phase,
        'steps': run.steps,
        'contacts': int(count_rising_edges(run.contact[:-1])[0]),  # the events the controller sensed
        'phase_forwards': int(controller.phase_forwards[0]),
        'search_recovery': params.search_recovery,
        'recovery_forwards': int(controller.recovery_forwards[0]),
        'stride_forwards': int(controller.stride_forwards[0]),
        'sim_time_s': run.steps * params.dt,
        'wall_s': time.perf_counter() - t0,
    }


def trace_antenna_shape(shape: str, params: ContourNetParams, seed: int = 0, steps: int = TRACE_STEPS,
                        scale=None, antenna=None):
    """One 3D trace of figure 4; returns (summary dict, scene, run)."""
    from sim_bridge.world3d import AntennaWorld, random_scene

    rng = np.random.default_rng(seed)
    scene = random_scene(shape, rng, antenna, scale)
    t0 = time.perf_counter()
    controller = start_controller(params, [scene])
    with AntennaWorld([scene], dt=params.dt, antenna=antenna) as world:
        run = run_closed_loop(controller, world, steps)
    _, _, _, distances = run.events.for_antenna(0)
    summary = _trace_summary(3, shape, seed, scene.scale, params, controller, run, t0)
    summary.update({
        'position': list(scene.position),
        'contact_distance': {
            'min': float(distances.min()) if len(distances) else None,
            'mean': float(distances.mean()) if len(distances) else None,
            'max': float(distances.max()) if len(distances) else None,
        },
    })
    return summary, scene, run


SCALE_RANGE_3D = (1.0, 1.5)      # section 3.3: 3D objects are scaled within this



def trace_shape(dims: int, shape: str, params: ContourNetParams, seed: int = 0, steps: int = TRACE_STEPS, scale=None,
                normal_source: str = 'subsample', png=None) -> dict:
    """One trace in the 2D or 3D world (figure 2B or 4), its summary (`contour-net trace --json`)
    and, with ``png``, its figure. ValueError names what cannot be traced."""
    if shape not in WORLD_SHAPES.get(dims, ()):
        raise ValueError(f'{dims}D shapes are {", ".join(WORLD_SHAPES.get(dims, ()))}; got {shape!r}')
    if dims == 3 and scale is not None and not SCALE_RANGE_3D[0] <= scale <= SCALE_RANGE_3D[1]:
        raise ValueError(f'a 3D scale must be in [{SCALE_RANGE_3D[0]:g}, {SCALE_RANGE_3D[1]:g}] (section 3.3), '
                         f'got {scale}')
    if dims == 2:
        summary, scene, run = trace_planar_shape(shape, params, seed=seed, steps=steps, scale=scale,
                                                 normal_source=normal_source)
    else:
        summary, scene, run = trace_antenna_shape(shape, params, seed=seed, steps=steps, scale=scale)
    if png:
        from contour_net.experiments import plotting
        _, points, _, distances = run.events.for_antenna(0)
        title = f'{shape}, scale {scene.scale:.2f}, seed {seed}, {params.forward_rule}: {summary["contacts"]} contacts'
        if dims == 2:
            summary['png'] = plotting.plot_planar_trace(png, [scene.contour], run.path[:, 0], points, title)
        else:
            summary['png'] = plotting.plot_antenna_scan(png, scene, run.path[:, 0], points, distances, title)
    return summary


# -- batches over processes ------------------------------------------------------------------

def planar_world_for(starts, params: ContourNetParams, normal_source: str = 'subsample'):
    """World factory for ``run_batch``: one planar scene per start."""
    return PlanarWorld([[s.contour] for s in starts], [s.probe for s in starts], dt=params.dt,
                       normal_source=normal_source)


def antenna_world_for(scenes, params: ContourNetParams, antenna=None):
    """World factory for ``run_batch``: one antenna-object pair per scene (``antenna``: an
    AntennaModel other than the default)."""
    from sim_bridge.world3d import AntennaWorld
    return AntennaWorld(scenes, dt=params.dt, antenna=antenna)


def contact_history_normals(make_world, starts, params: ContourNetParams):
    """World factory for ``run_batch`` (with functools.partial): ``make_world``'s worlds with
    their surface normals estimated from the contact history, as on hardware."""
    from contour_net.model.surface_normal import EstimatedNormals
    return EstimatedNormals(make_world(starts, params))


def _run_chunk(make_world, starts, params, steps, record_path, enough_events=None):
    controller = start_controller(params, starts)
    world = make_world(starts, params)
    try:
        run = run_closed_loop(controller, world, steps, record_path=record_path, enough_events=enough_events)
    finally:
        world.close()
    return run, controller.phase_forwards


def _merge(parts, offsets) -> tuple[ClosedLoopRun, np.ndarray]:
    events = ContactEvents()
    rows = []
    for (run, _), offset in zip(parts, offsets):
        ev = run.events
        rows += [(s, a + offset, p, d, dist) for s, a, p, d, dist in
                 zip(ev.step, ev.antenna, ev.point, ev.derivative, ev.distance)]
    rows.sort(key=lambda r: (r[0], r[1]))   # the order one big batch would have recorded
    for s, a, p, d, dist in rows:
        events.step.append(s)
        events.antenna.append(a)
        events.point.append(p)
        events.derivative.append(d)
        events.distance.append(dist)
    runs = [run for run, _ in parts]
    steps = max(r.steps for r in runs)          # chunks that ended early are padded: no contact, held still
    merged = ClosedLoopRun(
        events=events,
        contact=np.concatenate([np.pad(r.contact, ((0, steps - r.steps), (0, 0))) for r in runs], axis=1),
        path=np.concatenate([np.pad(r.path, ((0, steps - r.steps), (0, 0), (0, 0)), mode='edge') for r in runs],
                            axis=1) if runs[0].path is not None else None,
        steps=steps,
        wall_s=max(r.wall_s for r in runs))
    return merged, np.concatenate([forwards for _, forwards in parts])


def run_batch(make_world, starts, params: ContourNetParams, steps: int, *, workers: int | None = None,
              record_path: bool = False, chunk_size: int | None = None, progress=None,
              enough_events: int | None = None):
    """Trace every start for ``steps`` steps, in chunks run as tasks (contour_net.experiments.parallel)
    on ``workers`` local processes (None, the default: wherever an enclosing ``compute_on`` says).

    Antennas are independent, so splitting the batch changes nothing but the speed: the
    result equals one batch of all starts. ``chunk_size`` splits the work finer than one
    chunk per worker, so ``progress(n_antennas_done)`` can report as chunks finish.
    Returns (run, phase_forwards per antenna).
    """
    from contour_net.experiments.parallel import capacity, on_workers, run_tasks
    starts = list(starts)
    with on_workers(workers):
        chunk_size = chunk_size or -(-len(starts) // min(capacity(), len(starts)))
        bounds = list(range(0, len(starts), chunk_size)) + [len(starts)]
        chunks = list(zip(bounds[:-1], bounds[1:]))
        parts = run_tasks(_run_chunk, [(make_world, starts[lo:hi], params, steps, record_path, enough_events)
                                       for lo, hi in chunks], progress=progress, sizes=[hi - lo for lo, hi in chunks])
    return _merge(parts, [lo for lo, _ in chunks])
