"""A pair of feelers: the engine's cost per antenna-step, pair against single, one run.

The same pair scenes traced three ways, back to back, start-up included (worlds built, the
loop run, worlds closed), for ``--steps`` steps each:
  single  - the antennas as one batch of 2H single antennas (each scene as its antenna sees it:
            what the engine did before pairs existed; the baseline);
  pair    - H heads of two in ``independent`` mode (PairWorld + PairCoordinator);
  coupled - H heads in a coupled mode (``--mode``; its shaft guard and attention cost extra).
Reported: antenna-steps per second and each against ``single`` as a ratio.

    .venv/bin/python bench/bench_pair.py [--heads 200] [--steps 1500] [--mode attention_beside] [--repeats 3]
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from contour_net.experiments.pair import pair_scenes  # noqa: E402
from contour_net.experiments.tracing import run_closed_loop, start_controller  # noqa: E402
from contour_net.model.pair import HEAD_PAIR, PairCoordinator, PairParams  # noqa: E402
from contour_net.model.params import default_params  # noqa: E402
from sim_bridge.pair_world import PairWorld  # noqa: E402
from sim_bridge.world3d import AntennaWorld  # noqa: E402


class TwoSingles:
    """2H single antennas in two batches (one per mount), rows interleaved as a pair's: the
    single-antenna engine on the same scenes."""

    def __init__(self, scenes, dt):
        self.worlds = [AntennaWorld([s.seen_by(side) for s in scenes], dt, HEAD_PAIR[side].antenna()) for side in (0, 1)]
        self.n = 2 * len(scenes)

    def state(self):
        joints = np.empty((self.n, 2))
        joints[0::2], joints[1::2] = self.worlds[0].state(), self.worlds[1].state()
        return joints

    def step(self, velocity):
        results = [world.step(velocity[side::2]) for side, world in enumerate(self.worlds)]
        merged = results[0]
        for name in ('contact', 'distance', 'point', 'normal', 'joints'):
            both = np.empty((self.n,) + getattr(merged, name).shape[1:], getattr(merged, name).dtype)
            both[0::2], both[1::2] = getattr(results[0], name), getattr(results[1], name)
            setattr(merged, name, both)
        return merged

    def control_normals(self, result):
        return np.full((self.n, 2), np.nan)

    def close(self):
        for world in self.worlds:
            world.close()


def timed(kind, scenes, params, steps, mode):
    t0 = time.perf_counter()
    starts = [s.seen_by(side) for s in scenes for side in (0, 1)]
    controller = start_controller(params, starts)
    if kind == 'single':
        world = TwoSingles(scenes, params.dt)
    else:
        world = PairWorld(scenes, params.dt)
        controller = PairCoordinator(PairParams(coordination='independent' if kind == 'pair' else mode),
                                     controller)
    try:
        run_closed_loop(controller, world, steps, record_path=False)
    finally:
        world.close()
    return time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--heads', type=int, default=200)
    parser.add_argument('--steps', type=int, default=1500)
    parser.add_argument('--mode', default='attention_beside')
    parser.add_argument('--repeats', type=int, default=3)
    args = parser.parse_args()
    params = default_params(3)
    scenes, _ = pair_scenes(max(1, args.heads // 3), seed=7)
    antenna_steps = 2 * len(scenes) * args.steps
    print(f'{platform.processor() or platform.machine()}, {os.cpu_count()} cores; {len(scenes)} heads '
          f'({2 * len(scenes)} antennas) x {args.steps} steps, best of {args.repeats}, start-up included')
    best = {}
    for _ in range(args.repeats):
        for kind in ('single', 'pair', 'coupled'):
            seconds = timed(kind, scenes, params, args.steps, args.mode)
            best[kind] = min(best.get(kind, np.inf), seconds)
    for kind in ('single', 'pair', 'coupled'):
        label = kind if kind != 'coupled' else f'coupled ({args.mode})'
        print(f'{label:28s} {best[kind]:7.2f} s  {antenna_steps / best[kind]:9.0f} antenna-steps/s  '
              f'{best["single"] / best[kind]:.2f}x single')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
