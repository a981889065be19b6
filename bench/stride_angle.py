"""search_recovery's two parts and its stride angle, on the four 2D shapes (docs/REPRODUCTION.md).

    .venv/bin/python bench/stride_angle.py [--seeds 200] [--angles 15 20 25 30 35]

Rows: the turn alone (events forward by 180 degrees, as the paper's), the stride alone (no
turns), then both at each stride angle. Each cell: share of traces with perimeter coverage
>= 0.95 within 4000 steps / mean coverage / mean contacts; the star also gets the share that
reached 35 contacts. The traces are `contour-net trace --shape S --seed 0 ..` with --recover.
"""
import argparse
import dataclasses
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import contour_net.model.controller as controller_module  # noqa: E402
from contour_net.model.params import default_params  # noqa: E402
from contour_net.model.shapes import WORLD_SHAPES  # noqa: E402
from contour_net.experiments.tracing import perimeter_coverage, run_closed_loop, start_controller  # noqa: E402
from sim_bridge.planar_world import PlanarWorld, random_planar_start  # noqa: E402

STEPS = 4000


def trace_all(shape, seeds):
    params = dataclasses.replace(default_params(2), search_recovery=True)
    starts = [random_planar_start(shape, np.random.default_rng(seed)) for seed in seeds]
    controller = start_controller(params, starts)
    with PlanarWorld([[s.contour] for s in starts], [s.probe for s in starts], dt=params.dt) as world:
        run = run_closed_loop(controller, world, STEPS, record_path=False)
    events = list(run.events.per_antenna(len(starts)))
    coverage = np.array([perimeter_coverage(s.contour, points, params.sampling_radius)
                         for s, (_, points, _, _) in zip(starts, events)])
    contacts = np.array([len(steps) for steps, *_ in events])
    return coverage, contacts


def row(label, seeds):
    cells = []
    for shape in WORLD_SHAPES[2]:
        coverage, contacts = trace_all(shape, seeds)
        cell = f'{100 * np.mean(coverage >= 0.95):.1f} % / {coverage.mean():.3f} / {contacts.mean():.0f}'
        if shape == 'star':
            cell += f' (35 contacts: {100 * np.mean(contacts >= 35):.1f} %)'
        cells.append(cell)
    print(f'| {label} | ' + ' | '.join(cells) + ' |', flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=200)
    parser.add_argument('--angles', type=float, nargs='+', default=[15, 20, 25, 30, 35])
    args = parser.parse_args()
    seeds = range(args.seeds)
    C = controller_module.ContourNetController
    print('| search_recovery | ' + ' | '.join(WORLD_SHAPES[2]) + ' |')
    print('|---' * (1 + len(WORLD_SHAPES[2])) + '|')

    forward = C._forward_phase
    C._forward_phase = lambda self, event, normal, stride: forward(self, event, normal, None)
    row('the turn alone (180° forwards)', seeds)
    C._forward_phase = forward

    turns = controller_module.RECOVERY_FORWARDS
    controller_module.RECOVERY_FORWARDS = 0
    row(f'the stride alone ({np.degrees(controller_module.STRIDE_ANGLE):g}°, no turns)', seeds)
    controller_module.RECOVERY_FORWARDS = turns

    shipped = controller_module.STRIDE_ANGLE
    for angle in args.angles:
        controller_module.STRIDE_ANGLE = np.radians(angle)
        row(f'both, stride {angle:g}°' + (' (shipped)' if np.isclose(np.radians(angle), shipped) else ''), seeds)
    controller_module.STRIDE_ANGLE = shipped


if __name__ == '__main__':
    main()
