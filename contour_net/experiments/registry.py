"""The paper's classification experiments (figures 7C, 8, 10A, 10B, 11) and the beyond-the-paper
studies, one function each.

An experiment is a function of a ``Protocol`` (where its scans come from, the grid sizes, the
cross-validation repeats and seed, a progress callback) that returns a ``Report``: the result as
JSON-ready data, the table printed with it and how to draw its figure (with
contour_net.experiments.plotting). ``EXPERIMENTS`` has one row per experiment; `contour-net
evaluate --experiment NAME` and ``run_experiment`` run a row. A new experiment is one function
and one row.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from sklearn.base import clone

from contour_net.recognition.classifier import NoPropFast
from contour_net.experiments.evaluation import cross_validate, paper_algorithms
from contour_net.recognition.features import InvariantFeatures


def cv_summary(estimator, dataset, components=(0, 1, 2), repeats=1, seed=0, progress=None, features=None) -> dict:
    """``cross_validate``'s summary of one classifier on one dataset (its per-fold list left out)."""
    result = cross_validate(estimator, dataset, components=components, repeats=repeats, seed=seed,
                            progress=progress, features=features)
    result.pop('accuracies')
    return result


def hidden_size_curve(dataset, hidden_sizes, weight_range=0.5, components=(0, 1, 2), repeats=1,
                      seed=0, progress=None) -> list[dict]:
    """No-Prop-fast accuracy (mean, min, max over folds x repeats) for each hidden layer size."""
    return [{'n_hidden': int(h), **cv_summary(NoPropFast(n_hidden=int(h), weight_range=weight_range), dataset,
                                              components, repeats, seed, progress)} for h in hidden_sizes]


def per_class_subset(dataset, per_class: int):
    """The first ``per_class`` scans of every class (a smaller training set from the same draw)."""
    rows = np.concatenate([np.flatnonzero(dataset.labels == k)[:per_class] for k in range(len(dataset.class_names))])
    return dataset.subset(np.sort(rows))


# -- the experiments: each one function of a Protocol, returning its Report -------------------------

# Grid sizes: the paper's, and small ones for CI and a first look (--quick).
QUICK = {'per_shape_3d': 150, 'per_shape_2d': 60, 'hidden': (100, 300, 600), 'weights': (0.1, 0.5, 2.0)}
PAPER = {'per_shape_3d': 3000, 'per_shape_2d': 400, 'hidden': (100, 200, 400, 600, 800, 1000, 1500, 2000, 3000),
         'weights': (0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0)}
BEYOND_HIDDEN = 400    # hidden units of the beyond-the-paper No-Prop-fast (invariant inputs)
# Held-out seeds of the beyond-the-paper studies: never used to train (3) or calibrate (8) the shipped model.
TEST_SEED = 7
UNKNOWN_SEED = 9
UNKNOWN_SHAPES = ('torus', 'octahedron')


@dataclass(frozen=True)
class Protocol:
    """What an experiment runs with: ``scans(dims, per_shape, normal_phase=False, seed=0,
    shapes=None, held_out=False) -> Dataset`` (a DatasetSource), the grid ``sizes`` (QUICK or
    PAPER), the cross-validation ``repeats`` and ``seed``, and ``progress(n)`` for its bar."""
    scans: Callable
    quick: bool = False
    repeats: int = 25
    seed: int = 0
    progress: Callable | None = None

    @property
    def sizes(self) -> dict:
        return QUICK if self.quick else PAPER

    def cv(self, estimator, dataset, components=(0, 1, 2), features=None) -> dict:
        return cv_summary(estimator, dataset, components, self.repeats, self.seed, self.progress, features)

    def curve(self, dataset, components=(0, 1, 2)) -> list[dict]:
        return hidden_size_curve(dataset, self.sizes['hidden'], components=components, repeats=self.repeats,
                                 seed=self.seed, progress=self.progress)

    @property
    def folds_text(self) -> str:
        return f'10-fold x {self.repeats}'


@dataclass
class Report:
    """What an experiment found: ``result`` (JSON-ready), the figure's ``title``, the table
    printed with it (``lines``) and ``draw(path, title) -> png``."""
    result: dict
    title: str
    lines: list
    draw: Callable


def accuracy_line(name, r, width):
    return (f'{name:{width}s} {100 * r["accuracy_mean"]:5.1f} % ({100 * r["accuracy_min"]:.1f}-'
            f'{100 * r["accuracy_max"]:.1f})      {r["train_s"]:.3f}')


def best_lines(curves, label):
    return [f'{label(name)}: best mean accuracy {100 * max(p["accuracy_mean"] for p in curve):.1f} %'
            for name, curve in curves.items()]


def fig7c(run: Protocol) -> Report:
    """Figure 7C: 2D accuracy against hidden size, fixed 180 degree phase against surface-normal phase."""
    from contour_net.experiments.plotting import plot_accuracy_curves
    per = run.sizes['per_shape_2d']
    result = {'experiment': 'fig7c', 'hidden_sizes': list(run.sizes['hidden']),
              'fixed_phase': run.curve(run.scans(2, per)),
              'normal_phase': run.curve(run.scans(2, per, normal_phase=True))}
    lines = (['hidden   fixed phase   normal phase']
             + [f'{f["n_hidden"]:6d}   {100 * f["accuracy_mean"]:6.1f} %     {100 * n["accuracy_mean"]:6.1f} %'
                for f, n in zip(result['fixed_phase'], result['normal_phase'])])
    curves = {'fixed 180° phase': result['fixed_phase'], 'surface-normal phase': result['normal_phase']}
    return Report(result, f'2D, {per} per shape, {run.folds_text}', lines,
                  lambda path, title: plot_accuracy_curves(path, curves, title))


def fig8(run: Protocol) -> Report:
    """Figure 8: accuracy over weight range x hidden layer size (3D)."""
    from contour_net.experiments.plotting import plot_accuracy_grid
    per = 100 if run.quick else 1000
    dataset = run.scans(3, per, seed=1)
    weights, hidden = run.sizes['weights'], run.sizes['hidden']
    grid = [[run.cv(NoPropFast(n_hidden=int(h), weight_range=float(w)), dataset)['accuracy_mean'] for h in hidden]
            for w in weights]
    result = {'experiment': 'fig8', 'weight_ranges': list(weights), 'hidden_sizes': list(hidden), 'accuracy_mean': grid}
    lines = (['weight range x hidden size: mean accuracy %']
             + [f'±{w:<5g} ' + ' '.join(f'{100 * a:5.1f}' for a in row) for w, row in zip(weights, grid)])
    return Report(result, f'3D, {per} per shape, {run.folds_text}', lines,
                  lambda path, title: plot_accuracy_grid(path, weights, hidden, grid, title))


def fig10a(run: Protocol) -> Report:
    """Figure 10A: 3D accuracy against hidden size for several samples-per-shape."""
    from contour_net.experiments.plotting import plot_accuracy_curves
    per_sizes = (50, 100, 150) if run.quick else (400, 1000, 3000)
    curves = {str(size): run.curve(run.scans(3, size, seed=size)) for size in per_sizes}
    result = {'experiment': 'fig10a', 'hidden_sizes': list(run.sizes['hidden']), 'curves': curves}
    return Report(result, f'3D, {run.folds_text}', best_lines(curves, lambda s: f'{s} per shape'),
                  lambda path, title: plot_accuracy_curves(
                      path, {f'{s} per shape': curve for s, curve in curves.items()}, title))


def fig10b(run: Protocol) -> Report:
    """Figure 10B: 3D accuracy with and without the contact distance component."""
    from contour_net.experiments.plotting import plot_accuracy_curves
    per = run.sizes['per_shape_3d']
    dataset = run.scans(3, per)
    curves = {'xdot, ydot, distance': run.curve(dataset, components=(0, 1, 2)),
              'xdot, ydot': run.curve(dataset, components=(0, 1))}
    result = {'experiment': 'fig10b', 'hidden_sizes': list(run.sizes['hidden']), 'curves': curves}
    return Report(result, f'3D, {per} per shape, {run.folds_text}', best_lines(curves, str),
                  lambda path, title: plot_accuracy_curves(path, curves, title))


def fig11(run: Protocol) -> Report:
    """Figure 11: No-Prop-fast against RBF SVM and a 64-unit MLP, accuracy and training time."""
    from contour_net.experiments.plotting import plot_algorithms
    per = run.sizes['per_shape_3d']
    dataset = run.scans(3, per)
    rows = {name: run.cv(clone(estimator), dataset) for name, estimator in paper_algorithms(run.seed).items()}
    lines = ['algorithm  accuracy mean (min-max)   train s/fit'] + [accuracy_line(k, r, 9) for k, r in rows.items()]
    return Report({'experiment': 'fig11', **rows}, f'3D, {per} per shape, {run.folds_text}', lines,
                  lambda path, title: plot_algorithms(path, rows, title))


def beyond(run: Protocol) -> Report:
    """Invariant descriptors + a small No-Prop-fast against the paper's SVM, in one run.

    Rows: the paper's SVM on the paper's inputs (the figure 11 baseline), the same SVM on the
    invariant descriptors, and No-Prop-fast on the descriptors with the full data and with a
    tenth of it per class.
    """
    from contour_net.experiments.plotting import plot_algorithms
    per = run.sizes['per_shape_3d']
    small_per_class = max(10, per // 10)
    dataset = run.scans(3, per)
    invariant, svm = InvariantFeatures(), paper_algorithms(run.seed)['svm']
    noprop = NoPropFast(n_hidden=BEYOND_HIDDEN, weight_range=0.5, ridge=1e-2)
    rows = {'svm_paper_inputs': run.cv(svm, dataset),
            'svm_invariant': run.cv(svm, dataset, features=invariant),
            'noprop_invariant': run.cv(noprop, dataset, features=invariant),
            f'noprop_invariant_{small_per_class}_per_shape': run.cv(noprop, per_class_subset(dataset, small_per_class),
                                                                    features=invariant)}
    lines = (['classifier / inputs                  accuracy mean (min-max)   train s/fit']
             + [accuracy_line(k, r, 36) for k, r in rows.items()])
    return Report({'experiment': 'beyond', **rows, 'noprop_hidden': BEYOND_HIDDEN},
                  f'3D, {per} per shape (and {small_per_class}), {run.folds_text}', lines,
                  lambda path, title: plot_algorithms(path, rows, title))


def recovery(run: Protocol) -> Report:
    """search_recovery off and on: how often 35 contacts are reached, 2D star and 3D objects."""
    from contour_net.experiments.plotting import plot_step_curves
    from contour_net.experiments.recovery import recovery_table
    seeds_2d, trials_3d = (40, 10) if run.quick else (200, 100)
    result = recovery_table(seeds_2d, trials_3d, run.seed, run.progress)
    lines = ['2D star          reached 35   coverage >= 0.95   median step of the 35th']
    for k, r in result['planar_star'].items():
        lines.append(f'recovery {k:4s}    {100 * r["reached_35"]:6.1f} %     {100 * r["coverage_095"]:6.1f} %'
                     f'            {r["median_step_35"]}')
    lines.append('3D object        reached 35 off / on     median step of the 35th off / on')
    for shape in result['antenna']['off']:
        off, on = result['antenna']['off'][shape], result['antenna']['on'][shape]
        lines.append(f'{shape:15s}  {100 * off["reached_35"]:5.1f} % / {100 * on["reached_35"]:5.1f} %'
                     f'        {off["median_step_35"]} / {on["median_step_35"]}')
    star = {f'star, recovery {k}': v['curve'] for k, v in result['planar_star'].items()}
    objects = {f'{shape}, recovery {k}': result['antenna'][k][shape]['curve']
               for shape in result['antenna']['off'] for k in ('off', 'on')}
    return Report(result, f'search_recovery off / on: {seeds_2d} 2D star traces, {trials_3d} 3D trials per object',
                  lines, lambda path, title: plot_step_curves(path, {'2D': star, '3D': objects}, title))


def heldout_per_shape(quick: bool) -> int:
    return 100 if quick else 1000


def contacts(run: Protocol) -> Report:
    """The shipped recogniser against the number of contacts: accuracy, calibration, early decisions."""
    from contour_net.experiments.decision_study import contacts_lines, contacts_study
    from contour_net.experiments.plotting import plot_contacts_study
    from contour_net.recognition.classifier import ShapeModel
    from contour_net.recognition.models import model_path
    path = model_path('default')
    model = ShapeModel.load(path)
    per = heldout_per_shape(run.quick)
    test = run.scans(3, per, seed=TEST_SEED, held_out=True)
    trained_on = model.meta['trained_on']
    training = run.scans(3, QUICK['per_shape_3d'] if run.quick else trained_on['per_shape'], seed=trained_on['seed'],
                         held_out=True)
    # the same network on the same (or, --quick, fewer) scans, whole ones only
    network = {k: model.network.get_params()[k] for k in ('n_hidden', 'weight_range', 'ridge', 'random_state')}
    full = ShapeModel.train(training, features=clone(model.features), **network)
    result = {**contacts_study(model, test, full), 'model': str(path)}
    return Report(result, f'shipped recogniser on {3 * per} held-out 3D scans (seed {TEST_SEED})',
                  contacts_lines(result), lambda png, title: plot_contacts_study(png, result, title))


def unknown(run: Protocol) -> Report:
    """The shipped recogniser's unknown-object detector on objects it was never trained on."""
    from contour_net.experiments.decision_study import unknown_lines, unknown_study
    from contour_net.experiments.plotting import plot_unknown_study
    from contour_net.recognition.classifier import ShapeModel
    from contour_net.recognition.models import model_path
    path = model_path('default')
    per = heldout_per_shape(run.quick)
    result = {**unknown_study(ShapeModel.load(path), run.scans(3, per, seed=TEST_SEED, held_out=True),
                              run.scans(3, per, seed=UNKNOWN_SEED, shapes=UNKNOWN_SHAPES, held_out=True)),
              'model': str(path)}
    return Report(result, f'shipped recogniser: {3 * per} held-out known scans (seed {TEST_SEED}), '
                          f'{2 * per} of {", ".join(UNKNOWN_SHAPES)} (seed {UNKNOWN_SEED})',
                  unknown_lines(result), lambda png, title: plot_unknown_study(png, result, title))


# Learning on the robot: the new object's scans to teach from and to test on, seeds never used
# for the shipped model (3, 8), its tests (7) or the unknown objects (9).
LEARN_SHAPE, LEARN_TEACH_SEED, LEARN_TEST_SEED = 'torus', 21, 22


def learn(run: Protocol) -> Report:
    """The shipped recogniser taught a new object (the torus) from a few scans, without its training data."""
    from contour_net.experiments.learning import LEARN_SHOTS, learn_lines, learn_study
    from contour_net.experiments.plotting import plot_learn_study
    from contour_net.recognition.classifier import ShapeModel
    from contour_net.recognition.models import model_path
    path = model_path('default')
    per = 300 if not run.quick else 100
    teach = run.scans(3, max(LEARN_SHOTS), seed=LEARN_TEACH_SEED, shapes=(LEARN_SHAPE,), held_out=True)
    new_test = run.scans(3, per, seed=LEARN_TEST_SEED, shapes=(LEARN_SHAPE,), held_out=True)
    old_test = run.scans(3, per // 3 if run.quick else 100, seed=TEST_SEED, held_out=True)
    result = {**learn_study(ShapeModel.load(path), teach, new_test, old_test, progress=run.progress),
              'model': str(path)}
    return Report(result, f'shipped recogniser taught the {LEARN_SHAPE}: {per} unseen {LEARN_SHAPE} scans (seed '
                          f'{LEARN_TEST_SEED}), {len(old_test.labels)} of the old objects (seed {TEST_SEED})',
                  learn_lines(result), lambda png, title: plot_learn_study(png, result, title))


def cluster(run: Protocol) -> Report:
    """Groups found without labels (beyond the paper): every method of CLUSTER_METHODS on the three
    objects and on five (with the torus and octahedron), with as many clusters as objects and with
    CLUSTERS_PER_OBJECT per object, each cluster named from one of its scans."""
    from contour_net.experiments.plotting import plot_cluster_study
    from contour_net.recognition.clustering import CLUSTER_METHODS, CLUSTERS_PER_OBJECT, clustering_scores
    from contour_net.recognition.scans import join_objects
    per = 50 if run.quick else 300
    three = run.scans(3, per, seed=TEST_SEED, held_out=True)
    five = join_objects([three, run.scans(3, per, seed=TEST_SEED, shapes=UNKNOWN_SHAPES, held_out=True)])
    rows = []
    for objects, data in ((3, three), (5, five)):
        for method in CLUSTER_METHODS:
            for clusters in (objects, CLUSTERS_PER_OBJECT * objects):
                rows.append({'objects': objects, **clustering_scores(data, clusters, method, run.seed)})
                if run.progress:
                    run.progress(1)
    result = {'experiment': 'cluster', 'per_object': per, 'rows': rows, 'objects': {'3': list(three.class_names),
                                                                                   '5': list(five.class_names)}}
    lines = ['objects  method  clusters   ARI as found   ARI named   named right   pure']
    lines += [f'{r["objects"]:7d}  {r["method"]:6s}  {r["clusters"]:8d}   {r["ari_clusters"]:12.3f}   '
              f'{r["ari_named"]:9.3f}   {100 * r["named_accuracy"]:9.1f} %   {100 * r["purity"]:4.1f} %' for r in rows]
    return Report(result, f'{per} unseen scans per object (seed {TEST_SEED}), grouped without labels',
                  lines, lambda png, title: plot_cluster_study(png, result, title))


# A pair's study: unseen test scenes (TEST_SEED's stream) and, per mode, training and calibration
# pair scans of seeds never used for the shipped model (3 and 8 are its).
PAIR_SIZES = {'quick': {'test': 10, 'train': 40, 'calibrate': 20}, 'paper': {'test': 100, 'train': 300, 'calibrate': 100}}
PAIR_TRAIN_SEED, PAIR_CALIBRATION_SEED = 13, 14
# A real head's shafts stop each other (sim_bridge.pair_world, 'obstacles'): the study's world (issue 42).
PAIR_SHAFTS = 'obstacles'


def pair(run: Protocol) -> Report:
    """A pair of feelers (beyond the paper): one antenna and the pair in each coordination mode over
    the same unseen scenes; late fusion (the shipped model for one antenna and independent pairs,
    a model trained on that mode's antenna scans for the coupled ones) and early fusion."""
    from contour_net.experiments.pair import (fusion_weight, pair_scenes, pair_study, pair_training_scans,
                                              trace_training_pairs)
    from contour_net.experiments.plotting import plot_pair_study
    from contour_net.model.pair import COORDINATION_MODES
    from contour_net.model.params import default_params
    from contour_net.recognition.classifier import ShapeModel, fit_shape_model
    from contour_net.recognition.live import Recognizer
    from contour_net.recognition.models import model_path
    sizes, params = PAIR_SIZES['quick' if run.quick else 'paper'], default_params(3)
    shipped = ShapeModel.load(model_path('default'))
    late, early, weights = {'single': shipped}, {}, {}
    rule = Recognizer(shipped, 35, 0.99, 10)
    network = dict(prefixes=tuple(range(5, 36, 5)), n_hidden=BEYOND_HIDDEN, ridge=1e-2, random_state=run.seed)
    for mode in COORDINATION_MODES:
        pairs, antennae = pair_training_scans(*trace_training_pairs(sizes['train'], PAIR_TRAIN_SEED, params, mode,
                                                                    progress=run.progress, shafts=PAIR_SHAFTS))
        held = trace_training_pairs(sizes['calibrate'], PAIR_CALIBRATION_SEED, params, mode, progress=run.progress,
                                    shafts=PAIR_SHAFTS)
        held_pairs, held_antennae = pair_training_scans(*held)
        if mode != 'independent':
            late[mode] = fit_shape_model(antennae, held_antennae, features='invariant', **network)
        early[mode] = fit_shape_model(pairs, held_pairs, features='pair', **network)
        weights[mode] = fusion_weight(*held, late.get(mode, shipped), rule)
    scenes, labels = pair_scenes(sizes['test'], TEST_SEED)
    result = pair_study(scenes, labels, params, rule, late, early, progress=run.progress, fusion_weights=weights,
                        shafts=PAIR_SHAFTS)
    lines = ['mode                            accuracy   median / p90 decision   earliest   x single   crossings'
             '   partner contacts   fusion weight']
    lines += [f'{name:30s}  {100 * row["accuracy"]:6.1f} %   {row["median_decision_s"]:6.1f} / '
              f'{row["p90_decision_s"]:5.1f} s    {row["median_earliest_s"]:6.1f} s        {row["median_vs_single"]:.2f}'
              f'      {row.get("crossings", 0):9d}   {row.get("partner_contacts", 0):16d}'
              f'   {row["fusion_weight"] if "fusion_weight" in row else "":>13}'
              for name, row in result['modes'].items()]
    return Report(result, f'a pair of feelers: {len(labels)} unseen scenes, shafts {PAIR_SHAFTS}, calibrated '
                          f'decisions at {recognizer_text(result)}', lines,
                  lambda png, title: plot_pair_study(png, result, title))


def recognizer_text(result) -> str:
    return f'{result["threshold"]:g} from {result["min_contacts"]} contacts'


# Scenes per object of the sensing experiment (quick, full), each run until the robot's decision rule ends it.
SENSING_SCENES = {'quick': 3, 'paper': 300}
SENSING_SEED = 50_000          # scene seeds apart from every other experiment's and the emulator's
ROBOT_CONFIG = 'real_antenna.yaml'


def robot_rule() -> tuple:
    """(contacts, confidence_threshold, min_contacts): when the robot's classifier decides, as
    config/real_antenna.yaml sets it for the Dynamixel systems (the packaged sensed model's rule,
    chosen on its calibration scans; docs/MODEL.md): what the sensing experiment measures."""
    from contour_net.model.params import config_dir, read_params_file
    classifier = read_params_file(config_dir() / ROBOT_CONFIG)['classifier_node']
    return int(classifier['contacts']), float(classifier['confidence_threshold']), int(classifier['min_contacts'])


def sensing(run: Protocol) -> Report:
    """A flexible shaft sensed as the robot senses it (issue 41): distances, contact events and
    recognition through the sensed chain, against the world's, over unseen scenes of each object,
    on an emulator whose rod and motors are off the defaults (sensing.OFF_DEFAULTS) and calibrated
    by calibrate-contact on it; recognition by the packaged ``sensed`` model (when there is one)
    and by ``tip_distance`` on the same scans with every contact at the tip, as the robot reports
    them without a calibration."""
    import os

    from contour_net.experiments.decision_study import decision_points, probabilities_by_count
    from contour_net.experiments.plotting import plot_distance_errors
    from contour_net.experiments.sensing import (OFF_CALIBRATION, OFF_DEFAULTS, batches, off_default_chain,
                                                 scans_dataset, sensed_scenes, sensing_figures)
    from contour_net.hardware.contact_distance import ShaftCalibration
    from contour_net.model.params import default_params
    from contour_net.model.shapes import RECOGNITION_SHAPES
    from contour_net.recognition.classifier import ShapeModel
    from contour_net.recognition.live import Recognizer
    from contour_net.recognition.models import PACKAGED_MODELS, model_path
    per = SENSING_SCENES['quick' if run.quick else 'paper']
    contacts, threshold, min_contacts = robot_rule()
    calibration, chain = ShaftCalibration.read(OFF_CALIBRATION), off_default_chain()
    scenes = [(shape, SENSING_SEED + run.seed + 10 * k + i) for k in range(per)
              for i, shape in enumerate(RECOGNITION_SHAPES[3])]
    workers = min(2, os.cpu_count() or 1)
    scores = sensed_scenes([(batch, contacts, calibration, chain) for batch in batches(scenes, workers)], workers,
                           run.progress)
    result = sensing_figures(scores, calibration.antenna_length)
    result['scenes'] = {'per_object': per, 'seed': SENSING_SEED + run.seed}
    result['emulator'] = {'bending_stiffness': chain['rod'].bending_stiffness,
                          'torque_constant': chain['physics'].torque_constant, 'off_defaults': dict(OFF_DEFAULTS),
                          'calibration': OFF_CALIBRATION, 'current_per_radian': calibration.current_per_radian}
    scans = scans_dataset([[np.asarray(x) for x in s['scan']] for s in scores], [s['shape'] for s in scores], contacts, {})
    dt = default_params(3).dt
    for name, data in (('sensed', scans), ('tip_distance', scans.with_tip_distance(calibration.antenna_length))):
        if name not in PACKAGED_MODELS:
            continue
        model = ShapeModel.load(model_path(name))
        probabilities = probabilities_by_count(model, data, range(1, contacts + 1))
        at, guess = decision_points(probabilities, Recognizer(model, contacts, threshold, min_contacts))
        when = [data.event_steps[i, k - 1] * dt for i, k in enumerate(at)]
        result[name if name != 'sensed' else 'recognition'] = {
            'accuracy': float(np.mean(guess == data.labels_in(model.class_names))),
            'median_contacts': float(np.median(at)), 'median_decision_s': float(np.median(when))}
    d, e = result['distance'], result['events']
    lines = [f'distance: {d["placed"]} of {d["touches"]} touches placed; error median {100 * d["median_error_frac"]:.1f} %, '
             f'p90 {100 * d["p90_error_frac"]:.1f} % of the shaft',
             f'events: {e["true"]} true, {e["missed"]} missed ({e["late"]} of them reported late); {e["unfelt"]} of the '
             f'true did not load the rod over the detector\'s threshold in time, and of the other '
             f'{e["true"] - e["unfelt"]} {e["missed_felt"]} were missed; {e["false"]} false, {e["pushes"]} pushes reported as new touches; onset latency median '
             f'{e["onset_latency_periods_median"]:g} periods, release {e["release_latency_periods_median"]:g}']
    for name in ('recognition', 'tip_distance'):
        if name in result:
            r = result[name]
            lines.append(f'{name:12s}: {100 * r["accuracy"]:.1f} % at a median of {r["median_contacts"]:g} contacts, '
                         f'{r["median_decision_s"]:.1f} s of sim time (threshold {threshold:g} from contact '
                         f'{min_contacts}, at most {contacts})')
    pairs = [p for s in scores for p in s['distances']]
    result['rule'] = {'contacts': contacts, 'confidence_threshold': threshold, 'min_contacts': min_contacts}
    return Report(result, f'sensed distances: {per} scenes per object, to {contacts} contacts', lines,
                  lambda path, title: plot_distance_errors(path, pairs, calibration.antenna_length, title))


@dataclass(frozen=True)
class Experiment:
    """A row of the table `contour-net evaluate --experiment NAME` runs: the experiment's function,
    its figure's file name, and what its progress bar counts (None: nothing)."""
    name: str
    png: str
    run: Callable
    counts: str | None = 'cross-validation fits'


EXPERIMENTS = {e.name: e for e in (
    Experiment('fig7c', 'fig7c_2d_hidden.png', fig7c),
    Experiment('fig8', 'fig8_weight_range.png', fig8),
    Experiment('fig10a', 'fig10a_3d_sizes.png', fig10a),
    Experiment('fig10b', 'fig10b_3d_components.png', fig10b),
    Experiment('fig11', 'fig11_algorithms.png', fig11),
    Experiment('beyond', 'beyond_the_paper.png', beyond),
    Experiment('recovery', 'beyond_recovery.png', recovery, counts='traces'),
    Experiment('contacts', 'beyond_contacts.png', contacts, counts=None),
    Experiment('unknown', 'beyond_unknown.png', unknown, counts=None),
    Experiment('pair', 'beyond_pair.png', pair, counts='heads traced'),
    Experiment('learn', 'beyond_learn.png', learn, counts='models taught'),
    Experiment('cluster', 'beyond_cluster.png', cluster, counts='clusterings'),
    Experiment('sensing', 'beyond_sensing.png', sensing, counts='scenes sensed'),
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
                   progress: bool = True) -> Report:
    """One experiment of EXPERIMENTS, as `contour-net evaluate --experiment NAME` runs it: its
    Report, the figure drawn (its path under the result's 'png'). ``data``: Datasets to use
    instead of tracing new ones where they fit (DatasetSource). The tasks run where the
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
            report = experiment.run(Protocol(DatasetSource(data, progress), quick, repeats, seed, bar.update))
    png = report.draw(os.path.join(out_dir, experiment.png), report.title)
    report.result.update({'png': png, 'quick': bool(quick), 'repeats': repeats, 'computed_on': where()})
    report.lines.append(f'figure: {png}')
    return report
