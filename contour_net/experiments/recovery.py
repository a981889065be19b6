"""search_recovery measured: the paper's controller and the one that turns its lost circles, side by side.

Issue 15's table: 2D star traces (does each reach 35 contacts, and a perimeter coverage of
0.95, within 4000 steps) and 3D trials of every object (does each reach 35 contacts within
6000 steps, and at which step), each start traced once with search_recovery off and once on.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from contour_net.model.params import default_params
from contour_net.model.shapes import WORLD_SHAPES
from contour_net.recognition.scans import SCAN_CONTACTS
from contour_net.experiments.tracing import RECOVERY_STEP_BUDGET, antenna_world_for, perimeter_coverage, planar_world_for, run_batch

CONTACTS = SCAN_CONTACTS
STEPS = RECOVERY_STEP_BUDGET          # its reason: experiments.tracing
COVERAGE = 0.95


def _event_steps(run, n):
    """Each antenna's event steps (time order)."""
    return [steps for steps, *_ in run.events.per_antenna(n)]


def _step_curve(nth_steps, budget, points=41):
    """Share of runs whose CONTACTS-th contact came by each of ``points`` steps (for the figure)."""
    grid = np.linspace(0, budget, points)
    reached = np.array([s for s in nth_steps if s is not None])
    return {'step': grid.tolist(),
            'share': [float(np.sum(reached <= g) / max(1, len(nth_steps))) for g in grid]}


def _summary(nth_steps):
    reached = [s for s in nth_steps if s is not None]
    return {'reached_35': float(len(reached) / len(nth_steps)),
            'median_step_35': float(np.median(reached)) if reached else None}


def planar_star(seeds, recover: bool, progress=None) -> dict:
    """2D star traces from ``random_planar_start('star', default_rng(seed))``, as `contour-net trace` draws them."""
    from sim_bridge.planar_world import random_planar_start
    params = dataclasses.replace(default_params(2), search_recovery=recover)
    starts = [random_planar_start('star', np.random.default_rng(seed)) for seed in seeds]
    run, _ = run_batch(planar_world_for, starts, params, STEPS[2], progress=progress)
    nth, covered = [], []
    for start, (steps, points, _, _) in zip(starts, run.events.per_antenna(len(starts))):
        nth.append(int(steps[CONTACTS - 1]) if len(steps) >= CONTACTS else None)
        covered.append(perimeter_coverage(start.contour, points, params.sampling_radius))
    result = _summary(nth)
    result.update({'coverage_095': float(np.mean(np.asarray(covered) >= COVERAGE)),
                   'median_coverage': float(np.median(covered)),
                   'curve': _step_curve(nth, STEPS[2])})
    return result


def antenna_objects(trials: int, seed: int, recover: bool, progress=None) -> dict:
    """3D trials of every object: scene t of an object is ``random_scene(shape, default_rng([seed, t]))``."""
    from sim_bridge.world3d import random_scene
    params = dataclasses.replace(default_params(3), search_recovery=recover)
    shapes = WORLD_SHAPES[3]
    scenes = [random_scene(shape, np.random.default_rng([seed, t])) for shape in shapes for t in range(trials)]
    run, _ = run_batch(antenna_world_for, scenes, params, STEPS[3], progress=progress,
                       enough_events=CONTACTS)
    steps = _event_steps(run, len(scenes))
    result = {}
    for k, shape in enumerate(shapes):
        nth = [int(s[CONTACTS - 1]) if len(s) >= CONTACTS else None for s in steps[k * trials:(k + 1) * trials]]
        result[shape] = dict(_summary(nth), curve=_step_curve(nth, STEPS[3]))
    return result


def recovery_table(seeds_2d: int = 200, trials_3d: int = 100, seed: int = 0, progress=None) -> dict:
    """Off and on for the same starts: 2D seeds ``seed .. seed + seeds_2d - 1``, 3D ``trials_3d`` per object."""
    seeds = range(seed, seed + seeds_2d)
    return {
        'experiment': 'recovery',
        'seeds_2d': seeds_2d, 'trials_3d': trials_3d, 'seed': seed,
        'steps': {str(d): s for d, s in STEPS.items()},
        'planar_star': {label: planar_star(seeds, on, progress) for label, on in (('off', False), ('on', True))},
        'antenna': {label: antenna_objects(trials_3d, seed, on, progress) for label, on in (('off', False), ('on', True))},
    }
