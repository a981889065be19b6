"""The robustness experiment of paper section 2.3 (figure 3): scanning rough surfaces.

For each noise level r, ``trials`` random surfaces (10 units, 40 segments, nodes moved by
x += 0.15 rand(-r, r), y += rand(-r, r)) are scanned by one probe each. The probe starts
START_ABOVE above the rightmost node in searching mode, heading left, so its
counter-clockwise search circle curves down onto the surface. A trial succeeds when
the probe passes the leftmost node (its x drops below the smallest node x) within the step
budget: a probe trapped in a cavity, or wandering off, does not.

All trials of all levels run as one batch in one PyBullet world.
"""
from __future__ import annotations

import time

import numpy as np

from sim_bridge.planar_world import PlanarWorld
from sim_bridge.shapes2d import Contour, rough_surface

from .controller import ContourNetController
from .params import ContourNetParams
from .tracing import run_closed_loop

START_ABOVE = 0.3


def parse_levels(text: str) -> list[float]:
    """'0.5:10:0.5' (start:stop:step, stop included) or '0.5,1,2' -> list of noise levels."""
    try:
        if ':' in text:
            start, stop, step = (float(v) for v in text.split(':'))
            if step <= 0 or stop < start:
                raise ValueError
            count = int(np.floor((stop - start) / step + 1e-9)) + 1
            levels = [round(start + i * step, 10) for i in range(count)]
        else:
            levels = [float(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise ValueError(f'--levels {text!r}: expected start:stop:step with step > 0, '
                         'or a comma-separated list') from None
    if not levels or any(not np.isfinite(v) or v < 0 for v in levels):
        raise ValueError(f'--levels {text!r}: noise levels must be finite and >= 0')
    return levels


def make_surfaces(levels, trials: int, seed: int):
    """One surface per (level, trial); each from its own seeded stream, so any subset of a
    sweep reproduces the same surfaces."""
    return [[rough_surface(level, np.random.default_rng([seed, li, t]))
             for t in range(trials)] for li, level in enumerate(levels)]


def robustness_sweep(params: ContourNetParams, levels, trials: int = 100, seed: int = 0,
                     budget_steps: int = 100000, progress=None) -> dict:
    """Run the sweep; returns levels, success rates and per-trial outcomes."""
    if trials < 1:
        raise ValueError(f'trials must be >= 1, got {trials}')
    if budget_steps < 1:
        raise ValueError(f'budget_steps must be >= 1, got {budget_steps}')
    surfaces = [s for per_level in make_surfaces(levels, trials, seed) for s in per_level]
    right = np.array([s[np.argmax(s[:, 0])] for s in surfaces])
    left_x = np.array([s[:, 0].min() for s in surfaces])
    starts = right + [0.0, START_ABOVE]
    t0 = time.perf_counter()
    controller = ContourNetController(params, n=len(surfaces), phase=np.pi)
    reached = np.zeros(len(surfaces), dtype=bool)
    steps_needed = np.full(len(surfaces), -1)
    step_counter = [0]

    def done(position):
        step_counter[0] += 1
        newly = (position[:, 0] < left_x) & ~reached
        steps_needed[newly] = step_counter[0]
        reached[newly] = True
        return reached

    scenes = [[Contour(s, closed=False)] for s in surfaces]
    with PlanarWorld(scenes, starts, dt=params.dt) as world:
        run_closed_loop(controller, world, budget_steps, record_path=False, done=done,
                   progress=progress)
    success = reached.reshape(len(levels), trials)
    needed = steps_needed.reshape(len(levels), trials)
    return {
        'levels': [float(v) for v in levels],
        'success_rate': [float(v) for v in success.mean(axis=1)],
        'trials': trials,
        'seed': seed,
        'budget_steps': budget_steps,
        'median_steps_to_success': [int(np.median(row[row > 0])) if (row > 0).any() else None
                                    for row in needed],
        'normal_phase': params.normal_phase,
        'wall_s': time.perf_counter() - t0,
    }
