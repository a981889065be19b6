"""The paper's classification experiments (figures 7C, 8, 10A, 10B, 11) as functions.

Each takes datasets, runs ``cross_validate`` over its grid and returns a JSON-ready dict;
``plot_*`` in contour_net.experiments.plotting draws the figure. ``EXPERIMENTS`` is the table
`contour-net evaluate --experiment X` runs: for each figure, how to run it on datasets
(generated on the spot unless given), draw it and print its table.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from sklearn.base import clone

from contour_net.recognition.classifier import NoPropFast
from contour_net.experiments.evaluation import cross_validate, paper_algorithms
from contour_net.recognition.features import InvariantFeatures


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


# -- the table `contour-net evaluate --experiment NAME` runs ----------------------------------------

# Grid sizes: the paper's, and small ones for CI and a first look (--quick).
QUICK = {'per_shape_3d': 150, 'per_shape_2d': 60, 'hidden': (100, 300, 600), 'weights': (0.1, 0.5, 2.0)}
PAPER = {'per_shape_3d': 3000, 'per_shape_2d': 400, 'hidden': (100, 200, 400, 600, 800, 1000, 1500, 2000, 3000),
         'weights': (0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0)}


@dataclass(frozen=True)
class Experiment:
    """One figure: ``run(scans, sizes, quick, repeats, seed, progress) -> (result, title)`` where
    ``scans(dims, per_shape, normal_phase=False, seed=0, shapes=None, held_out=False)`` returns a Dataset; ``plot(path, result,
    title) -> png``; ``lines(result) -> list`` of the table printed with it."""
    name: str
    png: str
    run: Callable
    plot: Callable
    lines: Callable
    counts: str | None = 'cross-validation fits'      # what ``progress`` counts (None: nothing to count)


def _accuracy_line(name, r, width):
    return (f'{name:{width}s} {100 * r["accuracy_mean"]:5.1f} % ({100 * r["accuracy_min"]:.1f}-'
            f'{100 * r["accuracy_max"]:.1f})      {r["train_s"]:.3f}')


def _run_fig11(scans, sizes, quick, repeats, seed, progress):
    per = sizes['per_shape_3d']
    return figure_11(scans(3, per), repeats, seed, progress), f'3D, {per} per shape, 10-fold x {repeats}'


def _plot_fig11(path, result, title):
    from contour_net.experiments.plotting import plot_algorithms
    return plot_algorithms(path, {k: result[k] for k in ('noprop', 'svm', 'mlp')}, title)


def _lines_fig11(result):
    return (['algorithm  accuracy mean (min-max)   train s/fit']
            + [_accuracy_line(k, result[k], 9) for k in ('noprop', 'svm', 'mlp')])


def _run_fig7c(scans, sizes, quick, repeats, seed, progress):
    per = sizes['per_shape_2d']
    result = figure_7c(scans(2, per), scans(2, per, normal_phase=True), sizes['hidden'], repeats, seed, progress)
    return result, f'2D, {per} per shape, 10-fold x {repeats}'


def _plot_fig7c(path, result, title):
    from contour_net.experiments.plotting import plot_accuracy_curves
    return plot_accuracy_curves(path, {'fixed 180° phase': result['fixed_phase'],
                                       'surface-normal phase': result['normal_phase']}, title)


def _lines_fig7c(result):
    return (['hidden   fixed phase   normal phase']
            + [f'{f["n_hidden"]:6d}   {100 * f["accuracy_mean"]:6.1f} %     {100 * n["accuracy_mean"]:6.1f} %'
               for f, n in zip(result['fixed_phase'], result['normal_phase'])])


def _run_fig8(scans, sizes, quick, repeats, seed, progress):
    per = 100 if quick else 1000
    result = figure_8(scans(3, per, seed=1), sizes['weights'], sizes['hidden'], repeats, seed, progress)
    return result, f'3D, {per} per shape, 10-fold x {repeats}'


def _plot_fig8(path, result, title):
    from contour_net.experiments.plotting import plot_accuracy_grid
    return plot_accuracy_grid(path, result['weight_ranges'], result['hidden_sizes'], result['accuracy_mean'], title)


def _lines_fig8(result):
    return (['weight range x hidden size: mean accuracy %']
            + [f'±{w:<5g} ' + ' '.join(f'{100 * a:5.1f}' for a in row)
               for w, row in zip(result['weight_ranges'], result['accuracy_mean'])])


def _run_fig10a(scans, sizes, quick, repeats, seed, progress):
    per_sizes = (50, 100, 150) if quick else (400, 1000, 3000)
    result = figure_10a({s: scans(3, s, seed=s) for s in per_sizes}, sizes['hidden'], repeats, seed, progress)
    return result, f'3D, 10-fold x {repeats}'


def _plot_fig10a(path, result, title):
    from contour_net.experiments.plotting import plot_accuracy_curves
    return plot_accuracy_curves(path, {f'{s} per shape': curve for s, curve in result['curves'].items()}, title)


def _best_lines(curves, label):
    return [f'{label(name)}: best mean accuracy {100 * max(p["accuracy_mean"] for p in curve):.1f} %'
            for name, curve in curves.items()]


def _run_fig10b(scans, sizes, quick, repeats, seed, progress):
    per = sizes['per_shape_3d']
    return figure_10b(scans(3, per), sizes['hidden'], repeats, seed, progress), f'3D, {per} per shape, 10-fold x {repeats}'


def _plot_fig10b(path, result, title):
    from contour_net.experiments.plotting import plot_accuracy_curves
    return plot_accuracy_curves(path, result['curves'], title)


def _run_beyond(scans, sizes, quick, repeats, seed, progress):
    per = sizes['per_shape_3d']
    small = max(10, per // 10)
    result = beyond_the_paper(scans(3, per), repeats, seed, progress, small_per_class=small)
    return result, f'3D, {per} per shape (and {small}), 10-fold x {repeats}'


def _beyond_rows(result):
    return [k for k in result if isinstance(result[k], dict)]


def _plot_beyond(path, result, title):
    from contour_net.experiments.plotting import plot_algorithms
    return plot_algorithms(path, {k: result[k] for k in _beyond_rows(result)}, title)


def _lines_beyond(result):
    return (['classifier / inputs                  accuracy mean (min-max)   train s/fit']
            + [_accuracy_line(k, result[k], 36) for k in _beyond_rows(result)])


def _run_recovery(scans, sizes, quick, repeats, seed, progress):
    from contour_net.experiments.recovery import recovery_table
    seeds_2d, trials_3d = (40, 10) if quick else (200, 100)
    result = recovery_table(seeds_2d, trials_3d, seed, progress)
    return result, f'search_recovery off / on: {seeds_2d} 2D star traces, {trials_3d} 3D trials per object'


def _plot_recovery(path, result, title):
    from contour_net.experiments.plotting import plot_step_curves
    star = {f'star, recovery {k}': v['curve'] for k, v in result['planar_star'].items()}
    objects = {f'{shape}, recovery {k}': result['antenna'][k][shape]['curve']
               for shape in result['antenna']['off'] for k in ('off', 'on')}
    return plot_step_curves(path, {'2D': star, '3D': objects}, title)


def _lines_recovery(result):
    lines = ['2D star          reached 35   coverage >= 0.95   median step of the 35th']
    for k, r in result['planar_star'].items():
        lines.append(f'recovery {k:4s}    {100 * r["reached_35"]:6.1f} %     {100 * r["coverage_095"]:6.1f} %'
                     f'            {r["median_step_35"]}')
    lines.append('3D object        reached 35 off / on     median step of the 35th off / on')
    for shape in result['antenna']['off']:
        off, on = result['antenna']['off'][shape], result['antenna']['on'][shape]
        lines.append(f'{shape:15s}  {100 * off["reached_35"]:5.1f} % / {100 * on["reached_35"]:5.1f} %'
                     f'        {off["median_step_35"]} / {on["median_step_35"]}')
    return lines


# Held-out seeds of the beyond-the-paper studies: never used to train (3) or calibrate (8) the shipped model.
TEST_SEED = 7
UNKNOWN_SEED = 9
UNKNOWN_SHAPES = ('torus', 'octahedron')


def _test_per_shape(quick):
    return 100 if quick else 1000


def _run_contacts(scans, sizes, quick, repeats, seed, progress):
    from contour_net.recognition.classifier import ShapeModel
    from contour_net.experiments.decision_study import contacts_study
    from contour_net.recognition.models import model_path
    path = model_path('default')
    model = ShapeModel.load(path)
    per = _test_per_shape(quick)
    test = scans(3, per, seed=TEST_SEED, held_out=True)
    trained_on = model.meta['trained_on']
    training = scans(3, QUICK['per_shape_3d'] if quick else trained_on['per_shape'], seed=trained_on['seed'],
                     held_out=True)
    # the same network on the same (or, --quick, fewer) scans, whole ones only
    params = model.network.get_params()
    full = ShapeModel.train(training, features=clone(model.features), n_hidden=params['n_hidden'],
                            weight_range=params['weight_range'], ridge=params['ridge'],
                            random_state=params['random_state'])
    result = contacts_study(model, test, full)
    result['model'] = str(path)
    return result, f'shipped recogniser on {3 * per} held-out 3D scans (seed {TEST_SEED})'


def _lines_contacts(result):
    lines = ['contacts   ' + ' '.join(f'{k:6d}' for k in result['contacts']),
             'accuracy % ' + ' '.join(f'{100 * a:6.1f}' for a in result['accuracy'])]
    if 'accuracy_full_scan_model' in result:
        lines.append('whole-scan ' + ' '.join(f'{100 * a:6.1f}' for a in result['accuracy_full_scan_model']))
    lines.append(f'expected calibration error {100 * result["ece_before"]:.2f} % (T {result["temperature_before"]:g}) '
                 f'-> {100 * result["ece_after"]:.2f} % (T {result["temperature"]:.4f})')
    lines.append(f'early decisions from {result["early"][0]["min_contacts"]} contacts: threshold, accuracy, mean contacts')
    lines += [f'  {p["threshold"]:6g}   {100 * p["accuracy"]:5.1f} %   {p["mean_contacts"]:5.1f}' for p in result['early']]
    return lines


def _plot_contacts(path, result, title):
    from contour_net.experiments.plotting import plot_contacts_study
    return plot_contacts_study(path, result, title)


def _run_unknown(scans, sizes, quick, repeats, seed, progress):
    from contour_net.recognition.classifier import ShapeModel
    from contour_net.experiments.decision_study import unknown_study
    from contour_net.recognition.models import model_path
    path = model_path('default')
    model = ShapeModel.load(path)
    per = _test_per_shape(quick)
    result = unknown_study(model, scans(3, per, seed=TEST_SEED, held_out=True),
                           scans(3, per, seed=UNKNOWN_SEED, shapes=UNKNOWN_SHAPES, held_out=True))
    result['model'] = str(path)
    return result, (f'shipped recogniser: {3 * per} held-out known scans (seed {TEST_SEED}), '
                    f'{2 * per} of {", ".join(UNKNOWN_SHAPES)} (seed {UNKNOWN_SEED})')


def _lines_unknown(result):
    by_object = ', '.join(f'{k} {v:.3f}' for k, v in result['auroc_by_unknown_object'].items())
    return [f'AUROC known vs unknown {result["auroc"]:.3f} ({by_object}); top class probability alone '
            f'{result["auroc_top_probability"]:.3f}',
            f'threshold {result["threshold"]:.2f} ({100 * result["threshold_quantile"]:g}th percentile of held-out '
            'known scans)',
            f'known objects: accuracy {100 * result["known_accuracy"]:.1f} % ({100 * result["known_rejected"]:.1f} % '
            f'called unknown; {100 * result["known_accuracy_without_rejection"]:.1f} % without rejection)',
            f'unknown objects called unknown: {100 * result["unknown_rejected"]:.1f} %']


def _plot_unknown(path, result, title):
    from contour_net.experiments.plotting import plot_unknown_study
    return plot_unknown_study(path, result, title)


EXPERIMENTS = {e.name: e for e in (
    Experiment('fig7c', 'fig7c_2d_hidden.png', _run_fig7c, _plot_fig7c, _lines_fig7c),
    Experiment('fig8', 'fig8_weight_range.png', _run_fig8, _plot_fig8, _lines_fig8),
    Experiment('fig10a', 'fig10a_3d_sizes.png', _run_fig10a, _plot_fig10a,
               lambda result: _best_lines(result['curves'], lambda s: f'{s} per shape')),
    Experiment('fig10b', 'fig10b_3d_components.png', _run_fig10b, _plot_fig10b,
               lambda result: _best_lines(result['curves'], str)),
    Experiment('fig11', 'fig11_algorithms.png', _run_fig11, _plot_fig11, _lines_fig11),
    Experiment('beyond', 'beyond_the_paper.png', _run_beyond, _plot_beyond, _lines_beyond),
    Experiment('recovery', 'beyond_recovery.png', _run_recovery, _plot_recovery, _lines_recovery, counts='traces'),
    Experiment('contacts', 'beyond_contacts.png', _run_contacts, _plot_contacts, _lines_contacts, counts=None),
    Experiment('unknown', 'beyond_unknown.png', _run_unknown, _plot_unknown, _lines_unknown, counts=None),
)}


DEFAULT_EXPERIMENT = {2: 'fig7c', 3: 'fig11'}


class DatasetSource:
    """The datasets an experiment asks for: a given one made with the asked settings (its seed
    first; only that seed where ``held_out``, so held-out scans stay apart from training), else
    one traced on the spot, with a progress bar on stderr unless ``progress`` is False."""

    def __init__(self, given=(), progress: bool = True):
        self.given, self.progress = list(given), progress

    def __call__(self, dims, per_shape, normal_phase=False, seed=0, shapes=None, held_out=False):
        import dataclasses
        import sys

        from tqdm import tqdm

        from contour_net.experiments.dataset import generate_dataset
        from contour_net.model.params import default_params
        from contour_net.model.shapes import RECOGNITION_SHAPES
        shapes = tuple(shapes or RECOGNITION_SHAPES[dims])
        fitting = [ds for ds in self.given
                   if (ds.meta['dims'], ds.meta['per_shape'], bool(ds.meta['params']['normal_phase']),
                       tuple(ds.class_names)) == (dims, per_shape, normal_phase, shapes)]
        fitting.sort(key=lambda ds: ds.meta['seed'] != seed)
        if fitting and (fitting[0].meta['seed'] == seed or not held_out):
            return fitting[0]
        params = dataclasses.replace(default_params(dims), normal_phase=normal_phase)
        with tqdm(total=per_shape * len(shapes), desc=f'tracing {dims}D scans', unit='scan', file=sys.stderr,
                  disable=not self.progress) as bar:
            return generate_dataset(dims, per_shape, params, seed=seed, progress=bar.update, shapes=shapes)


def run_experiment(name: str, out_dir: str = 'out', quick: bool = False, repeats=None, seed: int = 0, data=(),
                   progress: bool = True) -> dict:
    """One experiment of EXPERIMENTS, as `contour-net evaluate --experiment NAME` runs it: its
    result (JSON-ready, the figure's path under 'png') with the figure drawn. ``data``: Datasets
    to use instead of tracing new ones where they fit (DatasetSource). The tasks run where the
    enclosing ``parallel.compute_on`` puts them."""
    import os
    import sys
    import warnings

    from sklearn.exceptions import ConvergenceWarning
    from tqdm import tqdm

    from contour_net.experiments.parallel import where
    if name not in EXPERIMENTS:
        raise ValueError(f'no experiment {name!r}; one of {", ".join(EXPERIMENTS)}')
    experiment = EXPERIMENTS[name]
    repeats = repeats or (1 if quick else 25)
    with warnings.catch_warnings():
        warnings.filterwarnings('ignore', category=ConvergenceWarning)
        with tqdm(desc=f'{experiment.name}: {experiment.counts}', unit='', file=sys.stderr,
                  disable=not progress or experiment.counts is None) as bar:
            result, title = experiment.run(DatasetSource(data, progress), QUICK if quick else PAPER, quick, repeats,
                                           seed, bar.update)
    png = experiment.plot(os.path.join(out_dir, experiment.png), result, title)
    result.update({'png': png, 'quick': bool(quick), 'repeats': repeats, 'computed_on': where()})
    return result
