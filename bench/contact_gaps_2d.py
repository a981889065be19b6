"""Time between contact events in 2D traces: the measurement behind T_sampling (docs/MODEL.md).

    .venv/bin/python bench/contact_gaps_2d.py [--traces 200] [--steps 4000]
"""
import argparse
import dataclasses
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from contour_net.model.params import default_params  # noqa: E402
from contour_net.experiments.tracing import run_closed_loop, start_controller  # noqa: E402
from sim_bridge.planar_world import random_planar_start  # noqa: E402
from sim_bridge.planar_world import PlanarWorld  # noqa: E402
from contour_net.model.shapes import WORLD_SHAPES  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--traces', type=int, default=200)
    parser.add_argument('--steps', type=int, default=4000)
    args = parser.parse_args()
    for normal_phase in (False, True):
        params = dataclasses.replace(default_params(2), normal_phase=normal_phase)
        rng = np.random.default_rng(0)
        starts = [random_planar_start(WORLD_SHAPES[2][i % 4], rng) for i in range(args.traces)]
        controller = start_controller(params, starts)
        with PlanarWorld([[s.contour] for s in starts], [s.probe for s in starts], dt=params.dt) as world:
            run = run_closed_loop(controller, world, args.steps, record_path=False)
        gaps = np.concatenate([np.diff(run.events.for_antenna(i)[0]) for i in range(args.traces)])
        gaps = gaps * params.dt
        period = params.sampling_period
        print(f'{"surface-normal" if normal_phase else "fixed 180 deg"} phase: {len(gaps)} gaps, '
              f'median {np.median(gaps):.2f} s, p95 {np.percentile(gaps, 95):.2f} s, '
              f'max {gaps.max():.2f} s; longer than one sampling period ({period:.2f} s): '
              f'{np.mean(gaps > period):.4f}, longer than T_sampling ({params.t_sampling:g} s): '
              f'{np.mean(gaps > params.t_sampling):.4f}')


if __name__ == '__main__':
    main()
