"""3D tracing speed: a plain single-antenna Python loop against the batched world, one run.

Three ways to advance antennas with the same model, timed back to back:
  plain   - one antenna, scalar Python: Hopf Euler step, joint update, one pybullet.rayTest
            per step (the naive loop a newcomer would write; the baseline);
  engine1 - the package's closed loop with a batch of one (what a ROS node does per step);
  batched - the package's batched world, N antennas split over W worker processes.
Figures are antenna-steps per second of stepping (set-up excluded, reported apart);
ratios are against `plain`.

    .venv/bin/python bench/bench_world_3d.py [--antennas 4096] [--workers 2] [--steps 1500]
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np
import pybullet

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from contour_net.model.hopf import hopf_euler_step  # noqa: E402
from contour_net.model.params import default_params  # noqa: E402
from contour_net.experiments.tracing import antenna_world_for, run_batch, run_closed_loop, start_controller  # noqa: E402
from contour_net.model.antenna import AntennaModel  # noqa: E402
from contour_net.model.shapes import WORLD_SHAPES  # noqa: E402
from sim_bridge.world3d import AntennaWorld, random_scene  # noqa: E402


def plain_trace(scene, params, steps: int, contacts: int | None = None, state=None):
    """The naive scalar loop, one ray test a step, for ``steps`` steps or until ``contacts``
    contact events; returns (steps taken, contact events, stepping seconds). ``state``: the
    oscillator's (x, y) at the start (default: (mu, 0), phase 0)."""
    antenna = AntennaModel()
    client = pybullet.connect(pybullet.DIRECT)
    vertices, triangles = scene.mesh()
    shape = pybullet.createCollisionShape(pybullet.GEOM_MESH, vertices=vertices.tolist(),
                                          indices=triangles.ravel().tolist(),
                                          flags=pybullet.GEOM_FORCE_CONCAVE_TRIMESH,
                                          physicsClientId=client)
    pybullet.createMultiBody(0, shape, physicsClientId=client)
    alpha, beta = scene.joints
    x, y = state if state is not None else (params.mu_searching, 0.0)
    sampling, quiet, touching, found, taken = False, 0.0, False, 0, 0
    t0 = time.perf_counter()
    for taken in range(1, steps + 1):
        mu = params.mu_sampling if sampling else params.mu_searching
        omega = params.omega_sampling if sampling else params.omega_searching
        na, nb = alpha + params.dt * params.s1 * x, beta + params.dt * params.s2 * y
        cb = np.cos(nb)
        tip = [antenna.length * cb * np.cos(na), antenna.length * cb * np.sin(na), antenna.length * np.sin(nb)]
        hit = pybullet.rayTest([0, 0, 0], tip, physicsClientId=client)[0][0] >= 0
        if hit and not touching:
            x, y = -x, -y
            found += 1
            if contacts is not None and found >= contacts:
                break
        if hit:
            sampling, quiet = True, 0.0
        else:
            alpha, beta = na, nb
            quiet += params.dt
            sampling = sampling and quiet < params.t_sampling
        touching = hit
        x, y = hopf_euler_step(x, y, params.gamma, mu, omega, params.dt)
    elapsed = time.perf_counter() - t0
    pybullet.disconnect(client)
    return taken, found, elapsed


def plain_loop(scene, params, steps: int) -> float:
    """Naive scalar loop with one ray test a step; returns antenna-steps per second."""
    taken, _, elapsed = plain_trace(scene, params, steps)
    return taken / elapsed


def engine_single(scene, params, steps: int) -> float:
    controller = start_controller(params, [scene])
    with AntennaWorld([scene], dt=params.dt) as world:
        run = run_closed_loop(controller, world, steps, record_path=False)
    return steps / run.wall_s


def batched(scenes, params, steps: int, workers: int):
    t0 = time.perf_counter()
    run, _ = run_batch(antenna_world_for, scenes, params, steps, workers=workers)
    total = time.perf_counter() - t0
    return len(scenes) * steps / run.wall_s, total, run.contact.sum()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--antennas', type=int, default=4096)
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--steps', type=int, default=1500)
    args = parser.parse_args()
    params = default_params(3)
    scenes = [random_scene(WORLD_SHAPES[3][i % 5], np.random.default_rng([42, i])) for i in range(args.antennas)]
    plain = plain_loop(scenes[0], params, args.steps)
    single = engine_single(scenes[0], params, args.steps)
    fast, total, contacts = batched(scenes, params, args.steps, args.workers)
    plain_again = plain_loop(scenes[1], params, args.steps)   # the machine may have changed pace
    baseline = (plain + plain_again) / 2
    print(f'machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, '
          f'pybullet {pybullet.getAPIVersion()}')
    print(f'plain single-antenna loop: {baseline:12,.0f} antenna-steps/s (runs {plain:,.0f} and {plain_again:,.0f})')
    print(f'engine, batch of 1:        {single:12,.0f} antenna-steps/s')
    print(f'batched, {args.antennas} antennas, {args.workers} workers: {fast:12,.0f} antenna-steps/s '
          f'(stepping; {total:.1f} s wall with set-up, {contacts} contact steps)')
    print(f'ratio batched/plain: {fast / baseline:.1f}x   batched/engine1: {fast / single:.1f}x')


if __name__ == '__main__':
    main()
