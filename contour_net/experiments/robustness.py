"""The robustness experiment of paper section 2.3 (figure 3): scanning rough surfaces.

For each noise level r, ``trials`` random surfaces (10 units, 40 segments, nodes moved by
x += 0.15 rand(-r, r), y += rand(-r, r)) are scanned by one probe each. The probe starts
START_ABOVE above the rightmost node in searching mode, heading left, so its
counter-clockwise search circle curves down onto the surface. A trial succeeds when
the probe passes the leftmost node (its x drops below the smallest node x) within the step
budget: a probe trapped in a cavity, or wandering off, does not.

The trials run as batches in PyBullet worlds, one a core (contour_net.experiments.parallel); every
trial's surface comes from its own seeded stream and keeps its place in the whole batch,
so the results are the same however the trials are split.
"""
from __future__ import annotations

import time

import numpy as np

from sim_bridge.planar_world import PlanarWorld
from sim_bridge.shapes2d import Contour, rough_surface

from contour_net.model.controller import ContourNetController
from contour_net.model.params import ContourNetParams
from contour_net.experiments.parallel import capacity, run_tasks
from contour_net.experiments.tracing import run_closed_loop

START_ABOVE = 0.3
REPORT_EVERY = 1000      # steps between a chunk's progress reports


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


def trial_surface(levels, trials: int, seed: int, i: int) -> np.ndarray:
    """The surface of trial i of the level-major list: trial t of level l comes from its own
    seeded stream [seed, l, t], so any subset of a sweep reproduces the same surfaces."""
    level, trial = divmod(int(i), trials)
    return rough_surface(levels[level], np.random.default_rng([seed, level, trial]))


def sweep_chunk(params: ContourNetParams, levels, trials: int, seed: int, budget_steps: int,
                rows: np.ndarray, report=None) -> tuple[np.ndarray, np.ndarray]:
    """Trials ``rows`` (indices into the level-major list of all trials) of a sweep: whether
    each reached the goal, and in how many steps (-1: not). A task of ``robustness_sweep``:
    its scenes keep the places they have in the whole batch, so its results are those the
    whole batch gives them. report(n): n more steps of this chunk done."""
    rows = np.asarray(rows, dtype=np.int64)
    surfaces = [trial_surface(levels, trials, seed, i) for i in rows]
    right = np.array([s[np.argmax(s[:, 0])] for s in surfaces])
    left_x = np.array([s[:, 0].min() for s in surfaces])
    controller = ContourNetController(params, n=len(surfaces), phase=np.pi)
    reached = np.zeros(len(surfaces), dtype=bool)
    steps_needed = np.full(len(surfaces), -1)
    step_counter = [0]

    def done(position):
        step_counter[0] += 1
        newly = (position[:, 0] < left_x) & ~reached
        if np.count_nonzero(newly):
            steps_needed[newly] = step_counter[0]
            reached[newly] = True
        return reached

    def steps_done(_n):
        if report is not None and step_counter[0] % REPORT_EVERY == 0:
            report(REPORT_EVERY)
    scenes = [[Contour(s, closed=False)] for s in surfaces]
    with PlanarWorld(scenes, right + [0.0, START_ABOVE], dt=params.dt, slots=rows) as world:
        run_closed_loop(controller, world, budget_steps, record_path=False, done=done, progress=steps_done,
                        record_events=False)
    return reached, steps_needed


def robustness_sweep(params: ContourNetParams, levels, trials: int = 100, seed: int = 0,
                     budget_steps: int = 100000, progress=None, png=None) -> dict:
    """Run the sweep; returns levels, success rates and per-trial outcomes (with ``png``, figure
    3B drawn there and its path under 'png').

    The trials go out as one task per core (contour_net.experiments.parallel), each a mix of every level
    so they end together; progress(n): n more steps of the slowest chunk's budget done.
    """
    if trials < 1:
        raise ValueError(f'trials must be >= 1, got {trials}')
    if budget_steps < 1:
        raise ValueError(f'budget_steps must be >= 1, got {budget_steps}')
    levels = [float(v) for v in levels]
    t0 = time.perf_counter()
    total = len(levels) * trials
    count = min(capacity(), total)
    chunks = [np.arange(k, total, count) for k in range(count)]
    steps = {'all': 0, 'shown': 0}

    def show(more):          # steps of all chunks, shown as steps of one budget
        steps['all'] += more
        due = steps['all'] // count - steps['shown']
        if progress is not None and due > 0:
            steps['shown'] += due
            progress(due)
    parts = run_tasks(sweep_chunk, [(params, levels, trials, seed, budget_steps, rows) for rows in chunks],
                      progress=show, sizes=[budget_steps] * count, reports=True)
    reached = np.zeros(total, dtype=bool)
    steps_needed = np.full(total, -1)
    for rows, (chunk_reached, chunk_steps) in zip(chunks, parts):
        reached[rows], steps_needed[rows] = chunk_reached, chunk_steps
    success = reached.reshape(len(levels), trials)
    needed = steps_needed.reshape(len(levels), trials)
    result = {
        'levels': levels,
        'success_rate': [float(v) for v in success.mean(axis=1)],
        'trials': trials,
        'seed': seed,
        'budget_steps': budget_steps,
        'median_steps_to_success': [int(np.median(row[row > 0])) if (row > 0).any() else None
                                    for row in needed],
        'normal_phase': params.normal_phase,
        'search_recovery': params.search_recovery,
        'wall_s': time.perf_counter() - t0,
    }
    if png:
        from contour_net.experiments.plotting import plot_success_rate
        result['png'] = plot_success_rate(png, result['levels'], result['success_rate'], trials, budget_steps)
    return result
