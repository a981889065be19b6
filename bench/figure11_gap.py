"""Figure 11 on the paper's raw inputs: which candidate cause closes the gap? (issue 16)

Each row is one candidate, measured on the same protocol: 3D scans, the paper's 105 raw inputs
(x', y', distance x 35 contacts, rescaled per component to [-1, 1] on the training folds), the
paper's three algorithms (No-Prop-fast 3000 hidden +-0.5, RBF SVM sigma 4.2 C 10 one-against-all,
MLP 64 hidden), 10-fold cross-validation, one repetition. Datasets are traced once into
--data-dir and reused.

    .venv/bin/python bench/figure11_gap.py                        # 1000 scans per shape, every row
    .venv/bin/python bench/figure11_gap.py --per-shape 3000 --rows ours windows_random windows_grouped
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from contour_net.model.antenna import AntennaModel  # noqa: E402
from contour_net.recognition.classifier import NoPropFast  # noqa: E402
from contour_net.experiments.dataset import generate_dataset  # noqa: E402
from contour_net.experiments.evaluation import cross_validate, paper_algorithms  # noqa: E402
from contour_net.experiments.parallel import compute_on  # noqa: E402
from contour_net.model.params import default_params  # noqa: E402
from contour_net.recognition.scans import Dataset  # noqa: E402

CONTACTS = 35
WINDOWS = 5              # 35-contact windows cut from one long trace
SKIPPED = 10             # contacts dropped at the start for the amplitude-transient row
SEED = 1                 # the scans' seed (figure 8's 1000-per-shape set)


def traced(data_dir, name, per_shape, **options) -> Dataset:
    """A dataset traced once and kept as ``data_dir/name_<per_shape>.npz``."""
    path = os.path.join(data_dir, f'{name}_{per_shape}.npz')
    if os.path.exists(path):
        return Dataset.load(path)
    t0 = time.perf_counter()
    dataset = generate_dataset(3, per_shape, default_params(3), **options)
    dataset.save(path)
    print(f'  traced {path}: {len(dataset.labels)} scans, {100 * np.mean(dataset.n_contacts >= dataset.meta["contacts"]):.1f} % '
          f'with {dataset.meta["contacts"]} contacts ({time.perf_counter() - t0:.0f} s)', flush=True)
    return dataset


def window(dataset: Dataset, first, count: int = CONTACTS) -> Dataset:
    """Contacts first .. first + count - 1 of every scan (``first``: one for all, or one per
    scan), as scans of their own."""
    first = np.broadcast_to(np.asarray(first), dataset.labels.shape)
    index = first[:, None] + np.arange(count)[None, :]

    def cut(values):
        return np.take_along_axis(values, index.reshape(index.shape + (1,) * (values.ndim - 2)), axis=1)
    n = np.clip(dataset.n_contacts - first, 0, count)
    return Dataset(cut(dataset.samples), n, dataset.labels, dataset.class_names, dataset.components,
                   dataset.encircled, dataset.scale, {**dataset.meta, 'contacts': count},
                   cut(dataset.event_steps), cut(dataset.points))


def windows_of_long_traces(long: Dataset, overlapping: bool = False) -> tuple[Dataset, np.ndarray]:
    """WINDOWS 35-contact windows of every long trace, one after the other or (``overlapping``)
    each starting at a random contact; groups = the trace."""
    from contour_net.recognition.scans import concatenate
    traces = len(long.labels)
    if overlapping:
        rng = np.random.default_rng(SEED)
        firsts = rng.integers(0, long.samples.shape[1] - CONTACTS + 1, size=(WINDOWS, traces))
    else:
        firsts = np.repeat(np.arange(WINDOWS)[:, None] * CONTACTS, traces, axis=1)
    return concatenate([window(long, f) for f in firsts]), np.tile(np.arange(traces), WINDOWS)


def with_derivatives(dataset: Dataset, change) -> Dataset:
    samples = dataset.samples.copy()
    samples[:, :, :2] = change(samples[:, :, :2])
    return dataclasses.replace(dataset, samples=samples)


def unit_derivatives(values):
    norm = np.linalg.norm(values, axis=2, keepdims=True)
    return np.where(norm > 0, values / np.where(norm > 0, norm, 1.0), 0.0)


def rows(data_dir, per_shape, networks):
    """(name, what it tests, dataset, groups, algorithms) of every candidate, lazily traced."""
    base = lambda: traced(data_dir, 'ours', per_shape, seed=SEED)                        # noqa: E731
    algorithms = paper_algorithms(0)
    yield 'ours', 'our scans as figure 11 takes them', base, None, algorithms
    long = lambda: traced(data_dir, 'long', per_shape // WINDOWS, seed=SEED + 20,        # noqa: E731
                          contacts=WINDOWS * CONTACTS, step_budget=WINDOWS * 6000)
    yield ('windows_random', f'{WINDOWS} windows of 35 contacts cut from each long trace, random folds',
           lambda: windows_of_long_traces(long())[0], None, algorithms)
    yield ('windows_grouped', 'the same windows, folds grouped by trace (StratifiedGroupKFold)',
           lambda: windows_of_long_traces(long())[0], lambda: windows_of_long_traces(long())[1], algorithms)
    yield ('overlap_random', f'{WINDOWS} windows starting at random contacts of each long trace (they overlap), '
           'random folds', lambda: windows_of_long_traces(long(), True)[0], None, algorithms)
    yield ('overlap_grouped', 'the same overlapping windows, folds grouped by trace',
           lambda: windows_of_long_traces(long(), True)[0], lambda: windows_of_long_traces(long(), True)[1],
           algorithms)
    yield ('after_forward', "(x', y') read after the 180 degree phase forward (negated)",
           lambda: with_derivatives(base(), np.negative), None, algorithms)
    later = lambda: window(traced(data_dir, 'later', per_shape, seed=SEED, contacts=CONTACTS + SKIPPED,  # noqa: E731
                                  step_budget=8000), SKIPPED)
    yield 'after_transient', f'contacts {SKIPPED + 1}-{SKIPPED + CONTACTS}: the amplitude transient left out', later, None, algorithms
    yield ('phase_only', "(x', y') as unit vectors: the oscillator's phase, no amplitude",
           lambda: with_derivatives(base(), unit_derivatives), None, algorithms)
    yield ('tip_distance', 'every contact at the tip (distance = antenna length 38)',
           lambda: base().with_tip_distance(38.0), None, algorithms)
    for length in (30.0, 50.0):
        yield (f'antenna_{length:g}', f'antenna {length:g} long instead of 38',
               lambda length=length: traced(data_dir, f'antenna{length:g}', per_shape, seed=SEED,
                                            antenna=AntennaModel(length=length)), None, algorithms)
    for hidden, ridge, weights in networks:
        name = f'noprop_h{hidden}_r{ridge:g}' + (f'_w{weights:g}' if weights != 0.5 else '')
        yield (name, f'No-Prop-fast with {hidden} hidden units, ridge {ridge:g}, weights +-{weights:g} '
                     '(ours: 3000, 1e-3, 0.5)',
               base, None, {'noprop': NoPropFast(n_hidden=hidden, weight_range=weights, ridge=ridge, random_state=0)})


# No-Prop-fast's output layer is ridge regression on the hidden layer: (hidden units, ridge, weight range) tried
NETWORKS = tuple((hidden, ridge, 0.5) for hidden, ridge in (
    (1000, 1e-3), (2000, 1e-3), (3000, 1e-8), (3000, 0.1), (3000, 1.0), (3000, 10.0), (6000, 1e-3), (6000, 1e-8),
    (10000, 1e-8)))


def network_of(name: str) -> tuple[int, float, float]:
    """(hidden, ridge, weight range) of a row name noprop_hH_rR[_wW]."""
    try:
        hidden, rest = name.removeprefix('noprop_h').split('_r')
        ridge, _, weights = rest.partition('_w')
        return int(hidden), float(ridge), float(weights or 0.5)
    except ValueError:
        raise SystemExit(f'no row {name!r}: rows are printed names, or noprop_hH_rR[_wW]') from None


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--per-shape', type=int, default=1000)
    parser.add_argument('--rows', nargs='+', help='only these rows (names as printed; noprop_hH_rR[_wW] for any '
                                                  'hidden units H, ridge R, weight range W)')
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--data-dir', default='data/gap')
    parser.add_argument('--json', metavar='FILE', help='also write the table as JSON')
    args = parser.parse_args()
    os.makedirs(args.data_dir, exist_ok=True)
    print(f'# {time.strftime("%Y-%m-%d")}, {args.per_shape} scans per shape, 10-fold, one repetition, '
          f'{args.workers} workers', flush=True)
    table = []
    networks = NETWORKS
    if args.rows:
        named = {row[0] for row in rows(args.data_dir, args.per_shape, NETWORKS)}
        networks += tuple(network_of(name) for name in args.rows if name not in named)
    wanted = [row for row in rows(args.data_dir, args.per_shape, networks) if not args.rows or row[0] in args.rows]
    with compute_on(workers=args.workers):
        for name, what, dataset, groups, algorithms in wanted:
            data = dataset()
            row = {'row': name, 'what': what, 'scans': int(len(data.labels))}
            for algorithm, estimator in algorithms.items():
                result = cross_validate(estimator, data, folds=10, seed=0,
                                        groups=groups() if groups is not None else None)
                row[algorithm] = result['accuracy_mean']
            table.append(row)
            cells = '  '.join(f'{a} {100 * row[a]:5.1f} %' for a in algorithms)
            print(f'{name:22s} {cells}   ({what}; {row["scans"]} scans)', flush=True)
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(table, f, indent=1)


if __name__ == '__main__':
    main()
