"""The paper's classification experiments (figures 7C, 8, 10A, 10B, 11) as functions.

Each takes datasets, runs ``cross_validate`` over its grid and returns a JSON-ready dict;
``plot_*`` in contour_net.plotting draws the figure. `contour-net evaluate --experiment X`
wires them to datasets (generated on the spot unless given) and to PNGs.
"""
from __future__ import annotations

from sklearn.base import clone

from .classifier import NoPropFast
from .evaluation import cross_validate, paper_algorithms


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
