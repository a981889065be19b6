"""Teaching the shipped model a new object against training it again, as a user runs each, one run.

  learn   - `contour-net learn --model default --data NEW.npz --label torus -o OUT.npz`: a fresh
            process (start-up, loading the 16 MB model, learning, writing the file);
  retrain - what a user without `learn` runs: `contour-net train` on the shipped model's 9000
            training scans with the new ones added, with the shipped model's options
            (--features invariant --hidden 2000 --prefixes 5:35:5 --calibrate HELD --novelty; the
            held-out scans with 10 tori of another seed, as calibration needs every class).

Both teach the same NEW scans (10 of the torus, seed 21). Wall time of each, alternated, and
the ratio of the medians; also what each model then names on 300 unseen tori and 300 scans of
the old objects.

    .venv/bin/python bench/bench_learn.py [--learn-runs 3] [--retrain-runs 1]

Needs data/ds3_3000.npz and data/ds3_1000_s8.npz (docs/REPRODUCTION.md makes both); makes the
rest. Results: docs/BENCHMARKS.md ("Learning a new object").
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from contour_net.recognition.classifier import ShapeModel  # noqa: E402
from contour_net.recognition.scans import Dataset, join_objects  # noqa: E402

CLI = [sys.executable, '-m', 'contour_net']


def timed(command) -> float:
    t0 = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, cwd=ROOT)
    return time.perf_counter() - t0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--learn-runs', type=int, default=3)
    p.add_argument('--retrain-runs', type=int, default=1)
    args = p.parse_args()
    training, held = os.path.join(ROOT, 'data/ds3_3000.npz'), os.path.join(ROOT, 'data/ds3_1000_s8.npz')
    for path in (training, held):
        if not os.path.exists(path):
            print(f'missing {path}: make it as docs/REPRODUCTION.md says', file=sys.stderr)
            return 2
    with tempfile.TemporaryDirectory() as tmp:
        new, tori, old, held_new = (os.path.join(tmp, f) for f in ('new.npz', 'tori.npz', 'old.npz', 'held_new.npz'))
        for out, extra in ((new, ['--shapes', 'torus', '--per-shape', '10', '--seed', '21']),
                           (held_new, ['--shapes', 'torus', '--per-shape', '10', '--seed', '25']),
                           (tori, ['--shapes', 'torus', '--per-shape', '300', '--seed', '22']),
                           (old, ['--per-shape', '100', '--seed', '7'])):
            subprocess.run(CLI + ['dataset', '--dims', '3', *extra, '-o', out], check=True, capture_output=True, cwd=ROOT)
        joined, held_joined = os.path.join(tmp, 'joined.npz'), os.path.join(tmp, 'held_joined.npz')
        join_objects([Dataset.load(training), Dataset.load(new)]).save(joined)
        join_objects([Dataset.load(held), Dataset.load(held_new)]).save(held_joined)   # calibration needs every class
        learn_cmd = CLI + ['learn', '--model', 'default', '--data', new, '--label', 'torus', '-o',
                           os.path.join(tmp, 'learnt.npz')]
        retrain_cmd = CLI + ['train', '--data', joined, '--features', 'invariant', '--hidden', '2000', '--prefixes',
                             '5:35:5', '--calibrate', held_joined, '--novelty', '-o', os.path.join(tmp, 'retrained.npz')]
        learn_s, retrain_s = [], []
        for k in range(max(args.learn_runs, args.retrain_runs)):
            if k < args.learn_runs:
                learn_s.append(timed(learn_cmd))
            if k < args.retrain_runs:
                retrain_s.append(timed(retrain_cmd))
        tori_ds, old_ds = Dataset.load(tori), Dataset.load(old)
        truth = np.asarray(old_ds.class_names)[old_ds.labels]
        print(f'{platform.node()}: {os.cpu_count()} cores, Python {platform.python_version()}, '
              f'{time.strftime("%Y-%m-%d")}')
        for name, times, model in (('learn', learn_s, 'learnt.npz'), ('retrain', retrain_s, 'retrained.npz')):
            m = ShapeModel.load(os.path.join(tmp, model))
            print(f'{name:8s} median {np.median(times):7.2f} s of {len(times)} ({", ".join(f"{t:.2f}" for t in times)}); '
                  f'unseen tori named {100 * np.mean(m.predict(tori_ds) == "torus"):.1f} %, old objects '
                  f'{100 * np.mean(m.predict(old_ds) == truth):.1f} %')
        print(f'learn / retrain: {np.median(learn_s) / np.median(retrain_s):.3f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
