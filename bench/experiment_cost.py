"""How long figures 8, 10A and 10B take at the paper's 10-fold x 25, measured fit by fit.

Every point of their grids is 250 independent fits (contour_net.experiments.evaluation.fit_and_score), so
the whole run costs the sum over the grid of 250 x one fit's time. This times one real fit
(one fold, one BLAS thread, as a task runs) for every distinct (scans per shape, hidden size,
weight range, components) of the three grids, on datasets traced here with the sizes the
experiments use, and prints the core-hours and the wall time on N cores (the fits are
independent, so N workers divide it; a cluster of N cores the same).

    .venv/bin/python bench/experiment_cost.py [--cores 2 16 64]

Results: docs/REPRODUCTION.md ("Figures 8, 10A, 10B at 10-fold x 25").
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from sklearn.model_selection import StratifiedKFold  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from contour_net.recognition.classifier import NoPropFast  # noqa: E402
from contour_net.experiments.dataset import generate_dataset  # noqa: E402
from contour_net.experiments.evaluation import fit_and_score  # noqa: E402
from contour_net.experiments.registry import PAPER  # noqa: E402
from contour_net.model.params import default_params  # noqa: E402

FITS_A_POINT = 10 * 25


def one_fit_s(dataset, hidden: int, weight_range: float, components) -> float:
    train, test = next(StratifiedKFold(n_splits=10, shuffle=True, random_state=0).split(dataset.labels, dataset.labels))
    with threadpool_limits(limits=1):
        t0 = time.perf_counter()
        fit_and_score(NoPropFast(n_hidden=hidden, weight_range=weight_range), dataset, None, components, train, test, 0)
        return time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--cores', type=int, nargs='+', default=[2, 16, 64])
    args = parser.parse_args()
    print(f'# {time.strftime("%Y-%m-%d")} {platform.node()} {platform.machine()}, {os.cpu_count()} cores, '
          f'Python {platform.python_version()}; one fit = one fold, fit and score, one BLAS thread')
    hidden = PAPER['hidden']
    data = {per: generate_dataset(3, per, default_params(3), seed=per, workers=2) for per in (400, 1000, 3000)}
    grids = {
        'fig8':  [(1000, h, w, (0, 1, 2)) for w in PAPER['weights'] for h in hidden],
        'fig10a': [(per, h, 0.5, (0, 1, 2)) for per in (400, 1000, 3000) for h in hidden],
        'fig10b': [(3000, h, 0.5, comps) for comps in ((0, 1, 2), (0, 1)) for h in hidden],
    }
    timed = {}
    total_core_s = 0.0
    for name, grid in grids.items():
        core_s = 0.0
        for point in grid:
            if point not in timed:
                per, h, w, comps = point
                timed[point] = one_fit_s(data[per], h, w, comps)
            core_s += FITS_A_POINT * timed[point]
        total_core_s += core_s
        walls = ', '.join(f'{core_s / cores / 3600:5.2f} h on {cores}' for cores in args.cores)
        print(f'{name:7s} {len(grid):3d} points x {FITS_A_POINT} fits = {len(grid) * FITS_A_POINT:6d} fits: '
              f'{core_s / 3600:6.2f} core-hours; {walls}', flush=True)
    walls = ', '.join(f'{total_core_s / cores / 3600:5.2f} h on {cores}' for cores in args.cores)
    print(f'all three: {total_core_s / 3600:6.2f} core-hours; {walls}')
    slowest = max(timed, key=timed.get)
    print(f'one fit: {min(timed.values()):.2f}-{max(timed.values()):.2f} s (slowest: {slowest[0]} per shape, '
          f'{slowest[1]} hidden); median {np.median(list(timed.values())):.2f} s')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
