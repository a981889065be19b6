"""Controller-plus-world steps per second: a batch of 1 against a batch of 1024, one run.

Each repetition times both sizes back to back (alternating which goes first), so load from
other work on this shared machine hits both alike; the ratio of medians is the figure.

    .venv/bin/python bench/bench_batch_2d.py [--steps 400] [--repeats 5] [--batch 1024]
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from contour_net.model.params import default_params  # noqa: E402
from contour_net.experiments.tracing import run_closed_loop, start_controller  # noqa: E402
from sim_bridge.planar_world import random_planar_start  # noqa: E402
from sim_bridge.planar_world import PlanarWorld  # noqa: E402
from contour_net.model.shapes import WORLD_SHAPES  # noqa: E402


def antenna_steps_per_second(n: int, steps: int, seed: int) -> float:
    params = default_params(2)
    rng = np.random.default_rng(seed)
    starts = [random_planar_start(WORLD_SHAPES[2][i % 4], rng) for i in range(n)]
    controller = start_controller(params, starts)
    with PlanarWorld([[s.contour] for s in starts], [s.probe for s in starts], dt=params.dt) as world:
        t0 = time.perf_counter()
        run_closed_loop(controller, world, steps, record_path=False)
        elapsed = time.perf_counter() - t0
    return n * steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=400)
    parser.add_argument('--repeats', type=int, default=5)
    parser.add_argument('--batch', type=int, default=1024)
    args = parser.parse_args()
    single, batch = [], []
    for r in range(args.repeats):
        order = [(1, single), (args.batch, batch)]
        if r % 2:
            order.reverse()
        for n, results in order:
            results.append(antenna_steps_per_second(n, args.steps, seed=r))
    s, b = statistics.median(single), statistics.median(batch)
    print(f'machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}')
    print(f'steps per antenna per run: {args.steps}, repeats: {args.repeats}')
    print(f'batch of 1:    {s:12,.0f} antenna-steps/s (median; runs: {", ".join(f"{v:,.0f}" for v in single)})')
    print(f'batch of {args.batch}: {b:12,.0f} antenna-steps/s (median; runs: {", ".join(f"{v:,.0f}" for v in batch)})')
    print(f'ratio batch/single: {b / s:.1f}x')


if __name__ == '__main__':
    main()
