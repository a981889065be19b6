"""The paper's classification experiments (figures 7C, 8, 10A, 10B, 11) as functions.

Each takes datasets, runs ``cross_validate`` over its grid and returns a JSON-ready dict;
``plot_*`` in contour_net.plotting draws the figure. `contour-net evaluate --experiment X`
wires them to datasets (generated on the spot unless given) and to PNGs.
"""
from __future__ import annotations

import numpy as np
from sklearn.base import clone

from .classifier import NoPropFast
from .evaluation import cross_validate, paper_algorithms
from .features import InvariantFeatures


def _cv(estimator, dataset, components=(0, 1, 2), repeats=1, seed=0, progress=None):
    result = cross_validate(estimator, dataset, components=components, repeats=repeats, seed=seed,
                            progress=progress)
    result.pop('accuracies')
    return result


def hidden_size_curve(dataset, hidden_sizes, weight_range=0.5, components=(0, 1, 2), repeats=1,
                      seed=0, progress=None) -> list[dict]:
    """No-Prop-fast accuracy (mean, min, max over folds x repeats) for each hidden layer size."""
    return [{'n_hidden': int(h), **_cv(NoPropFast(n_hidden=int(h), weight_range=weight_range), dataset,
                                       components, repeats, seed, progress)} for h in hidden_sizes]


def figure_7c(fixed, normal, hidden_sizes, repeats=1, seed=0, progress=None) -> dict:
    """2D accuracy against hidden size, fixed 180 degree phase against surface-normal phase."""
    return {'experiment': 'fig7c', 'hidden_sizes': list(hidden_sizes),
            'fixed_phase': hidden_size_curve(fixed, hidden_sizes, repeats=repeats, seed=seed, progress=progress),
            'normal_phase': hidden_size_curve(normal, hidden_sizes, repeats=repeats, seed=seed, progress=progress)}


def figure_8(dataset, weight_ranges, hidden_sizes, repeats=1, seed=0, progress=None) -> dict:
    """Accuracy over weight range x hidden layer size (3D)."""
    grid = [[_cv(NoPropFast(n_hidden=int(h), weight_range=float(w)), dataset, repeats=repeats, seed=seed,
                 progress=progress)['accuracy_mean'] for h in hidden_sizes] for w in weight_ranges]
    return {'experiment': 'fig8', 'weight_ranges': list(weight_ranges), 'hidden_sizes': list(hidden_sizes),
            'accuracy_mean': grid}


def figure_10a(datasets_by_size: dict, hidden_sizes, repeats=1, seed=0, progress=None) -> dict:
    """3D accuracy against hidden size for several samples-per-shape."""
    return {'experiment': 'fig10a', 'hidden_sizes': list(hidden_sizes),
            'curves': {str(size): hidden_size_curve(ds, hidden_sizes, repeats=repeats, seed=seed, progress=progress)
                       for size, ds in datasets_by_size.items()}}


def figure_10b(dataset, hidden_sizes, repeats=1, seed=0, progress=None) -> dict:
    """3D accuracy with and without the contact distance component."""
    return {'experiment': 'fig10b', 'hidden_sizes': list(hidden_sizes),
            'curves': {'xdot, ydot, distance': hidden_size_curve(dataset, hidden_sizes, components=(0, 1, 2),
                                                                 repeats=repeats, seed=seed, progress=progress),
                       'xdot, ydot': hidden_size_curve(dataset, hidden_sizes, components=(0, 1),
                                                       repeats=repeats, seed=seed, progress=progress)}}


def figure_11(dataset, repeats=1, seed=0, progress=None, algorithms=None) -> dict:
    """No-Prop-fast against RBF SVM and a 64-unit MLP: accuracy and training time, one run."""
    algorithms = algorithms or paper_algorithms(seed)
    return {'experiment': 'fig11', **{name: _cv(clone(est), dataset, repeats=repeats, seed=seed, progress=progress)
                                      for name, est in algorithms.items()}}


BEYOND_HIDDEN = 400    # hidden units of the beyond-the-paper No-Prop-fast (invariant inputs)


def per_class_subset(dataset, per_class: int):
    """The first ``per_class`` scans of every class (a smaller training set from the same draw)."""
    rows = np.concatenate([np.flatnonzero(dataset.labels == k)[:per_class] for k in range(len(dataset.class_names))])
    return dataset.subset(np.sort(rows))


def beyond_the_paper(dataset, repeats=1, seed=0, progress=None, small_per_class=300) -> dict:
    """Invariant descriptors + a small No-Prop-fast against the paper's SVM, in one run.

    Rows: the paper's SVM on the paper's inputs (the figure 11 baseline), the same SVM on the
    invariant descriptors, and No-Prop-fast on the descriptors with the full data and with
    ``small_per_class`` scans per class.
    """
    invariant = InvariantFeatures()
    svm = paper_algorithms(seed)['svm']
    noprop = NoPropFast(n_hidden=BEYOND_HIDDEN, weight_range=0.5, ridge=1e-2)
    small = per_class_subset(dataset, small_per_class)

    def run(estimator, data, features):
        result = cross_validate(estimator, data, repeats=repeats, seed=seed, progress=progress, features=features)
        result.pop('accuracies')
        return result

    return {
        'experiment': 'beyond',
        'svm_paper_inputs': run(svm, dataset, None),
        'svm_invariant': run(svm, dataset, invariant),
        'noprop_invariant': run(noprop, dataset, invariant),
        f'noprop_invariant_{small_per_class}_per_shape': run(noprop, small, invariant),
        'noprop_hidden': BEYOND_HIDDEN,
    }
