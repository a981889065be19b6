"""Does the paper's "rescaled to the range -1 to 1" explain our raw-input gap? (docs/REPRODUCTION.md)

The paper does not say over what the rescaling runs. Three readings, each fitted on the
training folds only, with the paper's No-Prop-fast (3000 hidden, ±0.5) and RBF SVM
(σ = 4.2, C = 10, one-against-all), 10-fold cross-validation, one repetition:

  per component - one range per component (xdot, ydot, distance) over all contacts: ours;
  per input     - one range per input, i.e. contact index x component (Matlab's mapminmax
                  over the 105 rows, the toolbox default the paper likely used);
  per scan      - each scan's components by that scan's own min/max (no training ranges).

    .venv/bin/python bench/scaling_readings_3d.py data/ds3_3000.npz [--algorithms noprop svm]
"""
import argparse
import os
import sys

import numpy as np
from sklearn.base import BaseEstimator

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from contour_net.recognition.scans import Dataset  # noqa: E402
from contour_net.experiments.evaluation import cross_validate, paper_algorithms  # noqa: E402
from contour_net.recognition.features import PaperFeatures  # noqa: E402


def real_contacts(dataset, contacts=35) -> np.ndarray:
    return np.arange(contacts)[None, :] < np.minimum(dataset.n_contacts, contacts)[:, None]


class PerInputFeatures(BaseEstimator):
    """A range per input (contact index x component), padded contacts 0."""

    def fit(self, dataset):
        values = np.where(real_contacts(dataset)[:, :, None], dataset.samples[:, :35], np.nan).reshape(len(dataset.labels), -1)
        self.low_, self.high_ = np.nanmin(values, axis=0), np.nanmax(values, axis=0)
        return self

    def transform(self, dataset):
        values = dataset.samples[:, :35].reshape(len(dataset.labels), -1)
        span = np.where(self.high_ > self.low_, self.high_ - self.low_, 1.0)
        scaled = 2.0 * (values - self.low_) / span - 1.0
        scaled[~np.repeat(real_contacts(dataset), 3, axis=1)] = 0.0
        return scaled


class PerScanFeatures(BaseEstimator):
    """Each scan's components by the scan's own min/max; nothing is learnt from the training set."""

    def fit(self, dataset):
        return self

    def transform(self, dataset):
        real = real_contacts(dataset)
        values = np.where(real[:, :, None], dataset.samples[:, :35], np.nan)
        low, high = np.nanmin(values, axis=1, keepdims=True), np.nanmax(values, axis=1, keepdims=True)
        span = np.where(high > low, high - low, 1.0)
        scaled = np.nan_to_num(2.0 * (values - low) / span - 1.0, nan=0.0)
        return scaled.reshape(len(dataset.labels), -1)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('data', help='a 3D dataset (.npz), e.g. from `contour-net dataset --dims 3 --per-shape 3000`')
    parser.add_argument('--algorithms', nargs='+', default=['noprop', 'svm'], choices=['noprop', 'svm', 'mlp'])
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args()
    dataset = Dataset.load(args.data)
    algorithms = paper_algorithms(args.seed)
    readings = {'per component (ours)': PaperFeatures((0, 1, 2)), 'per input (mapminmax)': PerInputFeatures(),
                'per scan': PerScanFeatures()}
    print(f'{len(dataset.labels)} scans from {args.data}; 10-fold, one repetition, seed {args.seed}')
    for reading, features in readings.items():
        for name in args.algorithms:
            result = cross_validate(algorithms[name], dataset, features=features, folds=10, seed=args.seed)
            print(f'{reading:24s} {name:7s} {100 * result["accuracy_mean"]:5.1f} % '
                  f'({100 * result["accuracy_min"]:.1f}-{100 * result["accuracy_max"]:.1f})  '
                  f'{result["train_s"]:.2f} s/fit', flush=True)


if __name__ == '__main__':
    main()
