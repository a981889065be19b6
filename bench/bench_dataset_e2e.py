"""The user's job end to end: `contour-net dataset --dims 3` against a plain per-scan loop, one run.

  engine - `contour-net dataset --dims 3 --per-shape N` as a user runs it (a fresh process:
           start-up, imports, scene set-up, tracing on --workers cores, writing the file),
           scans per second of wall time, and the peak memory of that process tree;
  plain  - the naive loop a newcomer writes, on the same kind of scenes: one PyBullet client,
           the object's mesh, then a scalar Hopf Euler step, a joint update and one
           pybullet.rayTest per step until the antenna has 35 contacts (or the same 6000-step
           budget), one scan after another; set-up included, scans per second.

    .venv/bin/python bench/bench_dataset_e2e.py [--per-shape 300 1000 10000] [--plain-scans 60] [--workers 2]

Results: docs/BENCHMARKS.md ("3D dataset end to end").
"""
from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from contour_net.experiments.dataset import STEP_BUDGET, dataset_starts  # noqa: E402
from contour_net.model.params import default_params  # noqa: E402
from contour_net.experiments.tracing import start_controller  # noqa: E402
from bench_world_3d import plain_trace  # noqa: E402  (the same naive loop as the stepping benchmark)


def plain_scan(scene, params, contacts: int, budget: int) -> int:
    """One scan the naive way (bench_world_3d's plain loop), from the engine's aimed start; its contacts."""
    start = start_controller(params, [scene])
    _, found, _ = plain_trace(scene, params, budget, contacts, (float(start.x[0]), float(start.y[0])))
    return found


def engine_run(per_shape: int, workers: int) -> tuple[float, float, int]:
    """(wall s, peak RSS MiB of the process tree's largest process, scans) of `contour-net dataset`."""
    with tempfile.TemporaryDirectory() as tmp:
        before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        t0 = time.perf_counter()
        subprocess.run([sys.executable, '-m', 'contour_net', 'dataset', '--dims', '3', '--per-shape', str(per_shape),
                        '--seed', '2', '--workers', str(workers), '--no-progress', '-o', os.path.join(tmp, 'd.npz')],
                       cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        peak = max(before, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) / 1024
    return wall, peak, 3 * per_shape


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--per-shape', type=int, nargs='+', default=[100, 1000, 2000])
    parser.add_argument('--plain-scans', type=int, default=60)
    parser.add_argument('--workers', type=int, default=2)
    args = parser.parse_args()
    print(f'# {time.strftime("%Y-%m-%d")} {platform.node()} {platform.machine()}, {os.cpu_count()} cores, '
          f'Python {platform.python_version()}; engine on {args.workers} workers, plain loop on one core')
    params = default_params(3)
    scenes, _ = dataset_starts(3, -(-args.plain_scans // 3), seed=2)
    t0 = time.perf_counter()
    got = [plain_scan(scene, params, 35, STEP_BUDGET[3]) for scene in scenes]
    plain_wall = time.perf_counter() - t0
    plain_rate = len(scenes) / plain_wall
    print(f'plain  {len(scenes):6d} scans in {plain_wall:7.1f} s: {plain_rate:7.1f} scans/s '
          f'({np.mean(np.array(got) >= 35) * 100:.0f} % with 35 contacts)', flush=True)
    for per_shape in args.per_shape:
        wall, peak, scans = engine_run(per_shape, args.workers)
        rate = scans / wall
        print(f'engine {scans:6d} scans in {wall:7.1f} s: {rate:7.1f} scans/s, {1e3 * wall / scans:6.2f} ms a scan, '
              f'peak RSS {peak:6.0f} MiB; {rate / plain_rate:5.1f}x the plain loop', flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
