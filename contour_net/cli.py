"""`contour-net <verb>`: the package's command line, in the style of `ros2 <verb>`.

Every verb has --help; with --json the last line of stdout is one JSON object.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys

import yaml

from .npzio import NpzFileError
from .params import ContourNetParams, ParameterError, ParamsFileError, default_params
from .shapes import RECOGNITION_SHAPES, WORLD_SHAPES


def _params(args) -> ContourNetParams:
    if args.params_file:
        params = ContourNetParams.from_file(args.params_file)
    else:
        params = default_params(args.dims)
    if getattr(args, 'normal_phase', False):
        params = dataclasses.replace(params, normal_phase=True)
    if getattr(args, 'recover', False):
        params = dataclasses.replace(params, search_recovery=True)
    return params


def _emit(args, summary: dict, lines) -> None:
    for line in lines:
        print(line)
    if args.json:
        print(json.dumps(summary, sort_keys=True))


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected an integer, got {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {value}')
    return value


def _scale(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, got {text!r}') from None
    if not 0 < value < 1e3:
        raise argparse.ArgumentTypeError(f'must be in (0, 1000), got {value}')
    return value


def _place(args):
    """Where the independent tasks of a verb run: --workers local processes, or --scheduler's Dask cluster."""
    from .parallel import compute_on
    return compute_on(workers=args.workers, scheduler=args.scheduler)


def _add_place_options(p) -> None:
    p.add_argument('--workers', type=_positive_int, default=2, help='local processes (default 2: both cores)')
    p.add_argument('--scheduler', metavar='ADDRESS',
                   help='run the tasks on the Dask cluster whose scheduler is at ADDRESS (e.g. tcp://10.0.0.5:8786, '
                        'as `dask scheduler` prints it) instead of --workers local processes; same results')


def _recovery_text(summary: dict) -> str:
    if not summary['search_recovery']:
        return ''
    return (f' ({summary["stride_forwards"]} of them strides, +{summary["recovery_forwards"]} turns: '
            'search_recovery)')


def cmd_trace(args) -> int:
    if args.dims == 3:
        return _trace_3d(args)
    if args.shape not in WORLD_SHAPES[2]:
        print(f'contour-net trace: 2D shapes are {", ".join(WORLD_SHAPES[2])}; got {args.shape!r}',
              file=sys.stderr)
        return 2
    from .tracing import trace_planar_shape
    params = _params(args)
    summary, start, run = trace_planar_shape(args.shape, params, seed=args.seed,
                                             steps=args.steps, scale=args.scale,
                                             normal_source=args.normal_source)
    if args.png:
        from .plotting import plot_planar_trace
        _, points, _, _ = run.events.for_antenna(0)
        title = (f'{args.shape}, scale {start.scale:.2f}, seed {args.seed}, '
                 f'{params.forward_rule}: '
                 f'{summary["contacts"]} contacts')
        summary['png'] = plot_planar_trace(args.png, [start.contour], run.path[:, 0], points, title)
    lines = [
        f'traced {args.shape} (2D, scale {start.scale:.2f}, rotation {summary["rotation_deg"]:.0f} deg, '
        f'seed {args.seed}) for {summary["steps"]} steps = {summary["sim_time_s"]:.1f} s sim time',
        f'  contacts {summary["contacts"]}, phase forwards {summary["phase_forwards"]}'
        f'{_recovery_text(summary)}, perimeter coverage {summary["perimeter_coverage"]:.3f} '
        f'(within {summary["coverage_tolerance"]:.3g} of a contact), wall {summary["wall_s"]:.2f} s',
    ]
    if args.png:
        lines.append(f'  figure: {summary["png"]}')
    _emit(args, summary, lines)
    return 0


def _trace_3d(args) -> int:
    if args.shape not in WORLD_SHAPES[3]:
        print(f'contour-net trace: 3D shapes are {", ".join(WORLD_SHAPES[3])}; got {args.shape!r}',
              file=sys.stderr)
        return 2
    if args.scale is not None and not 1.0 <= args.scale <= 1.5:
        print(f'contour-net trace: --scale for 3D must be in [1, 1.5] (section 3.3), got {args.scale}',
              file=sys.stderr)
        return 2
    from .tracing import trace_antenna_shape
    params = _params(args)
    summary, scene, run = trace_antenna_shape(args.shape, params, seed=args.seed, steps=args.steps,
                                              scale=args.scale)
    if args.png:
        from .plotting import plot_antenna_scan
        _, points, _, distances = run.events.for_antenna(0)
        title = (f'{args.shape}, scale {scene.scale:.2f}, seed {args.seed}, '
                 f'{params.forward_rule}: '
                 f'{summary["contacts"]} contacts')
        summary['png'] = plot_antenna_scan(args.png, scene, run.path[:, 0], points, distances, title)
    d = summary['contact_distance']
    lines = [
        f'traced {args.shape} (3D, scale {scene.scale:.2f}, centre '
        f'({", ".join(f"{v:.1f}" for v in scene.position)}), seed {args.seed}) for {summary["steps"]} '
        f'steps = {summary["sim_time_s"]:.1f} s sim time',
        f'  contacts {summary["contacts"]}, phase forwards {summary["phase_forwards"]}{_recovery_text(summary)}, '
        'contact distance '
        + (f'{d["min"]:.2f} / {d["mean"]:.2f} / {d["max"]:.2f} (min / mean / max)' if d['min'] is not None
           else 'none') + f', wall {summary["wall_s"]:.2f} s',
    ]
    if args.png:
        lines.append(f'  figure: {summary["png"]}')
    _emit(args, summary, lines)
    return 0


def cmd_robustness(args) -> int:
    from .robustness import parse_levels, robustness_sweep
    try:
        levels = parse_levels(args.levels)
    except ValueError as exc:
        print(f'contour-net robustness: {exc}', file=sys.stderr)
        return 2
    params = _params(args)
    from tqdm import tqdm
    with _place(args), tqdm(total=args.budget, desc=f'robustness ({len(levels)} levels x {args.trials} trials)',
                            unit='step', file=sys.stderr, disable=args.no_progress) as bar:
        result = robustness_sweep(params, levels, trials=args.trials, seed=args.seed,
                                  budget_steps=args.budget, progress=bar.update)
    lines = ['noise r   success']
    lines += [f'{level:7.2f}   {100 * rate:6.1f} %' for level, rate in
              zip(result['levels'], result['success_rate'])]
    if args.png:
        from .plotting import plot_success_rate
        result['png'] = plot_success_rate(args.png, result['levels'], result['success_rate'],
                                          args.trials, args.budget)
        lines.append(f'figure: {result["png"]}')
    lines.append(f'{args.trials} trials per level, budget {args.budget} steps, '
                 f'wall {result["wall_s"]:.1f} s')
    _emit(args, result, lines)
    return 0


def cmd_dataset(args) -> int:
    import time

    from tqdm import tqdm

    from .dataset import encircling_report, generate_dataset, scan_shapes
    params = _params(args)
    if args.normal_from_contacts and not params.normal_phase:
        print('contour-net dataset: --normal-from-contacts needs --normal-phase', file=sys.stderr)
        return 2
    try:
        shapes = scan_shapes(args.dims, args.shapes.split(',') if args.shapes else None)
    except ValueError as exc:
        print(f'contour-net dataset: --shapes: {exc}', file=sys.stderr)
        return 2
    total = args.per_shape * len(shapes)
    t0 = time.perf_counter()
    with _place(args), tqdm(total=total, desc=f'tracing {args.dims}D scans', unit='scan', file=sys.stderr,
                            disable=args.no_progress) as bar:
        dataset = generate_dataset(args.dims, args.per_shape, params, contacts=args.contacts,
                                   seed=args.seed, progress=bar.update,
                                   normal_from_contacts=args.normal_from_contacts, shapes=shapes)
    path = dataset.save(args.output)
    wall = time.perf_counter() - t0
    full = float((dataset.n_contacts >= args.contacts).mean())
    summary = {'output': path, 'samples': int(len(dataset.labels)), 'dims': args.dims,
               'classes': list(dataset.class_names), 'full_scans': full,
               'encircled': float(dataset.encircled.mean()), 'wall_s': wall}
    lines = [f'wrote {path}: {total} scans of {args.contacts} contacts x {", ".join(dataset.components)} '
             f'({wall:.1f} s)'] + encircling_report(dataset)
    if dataset.encircled.mean() < 1.0:
        lines.append(f'note: {100 * (1 - dataset.encircled.mean()):.1f} % of scans did not go once round '
                     'their object within the kept contacts (section 3.1 asks that all do)')
    _emit(args, summary, lines)
    return 0


def _contact_counts(text: str):
    """``5:35:5`` (start:stop:step, stop included) or ``10,20,35``."""
    try:
        if ':' in text:
            start, stop, step = (int(v) for v in text.split(':'))
            counts = list(range(start, stop + 1, step))
        else:
            counts = [int(v) for v in text.split(',')]
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected start:stop:step or a list of contact counts, got {text!r}') from None
    if not counts or min(counts) < 1:
        raise argparse.ArgumentTypeError(f'contact counts must be >= 1, got {text!r}')
    return tuple(counts)


def _components(text: str):
    try:
        components = tuple(int(v) for v in text.split(','))
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a comma-separated list of 0, 1, 2; got {text!r}') from None
    if not components or any(c not in (0, 1, 2) for c in components) or len(set(components)) != len(components):
        raise argparse.ArgumentTypeError(f'components must be distinct values of 0, 1, 2; got {text!r}')
    return components


def cmd_train(args) -> int:
    import time

    from .calibration import CALIBRATION_FIRST_CONTACT
    from .classifier import ShapeModel
    from .scans import Dataset
    if args.novelty and not args.calibrate:
        print('contour-net train: --novelty sets its threshold on held-out scans: give --calibrate FILE.npz',
              file=sys.stderr)
        return 2
    dataset = Dataset.load(args.data)
    heldout = Dataset.load(args.calibrate) if args.calibrate else None
    if heldout is not None and tuple(heldout.class_names) != tuple(dataset.class_names):
        print(f'contour-net train: {args.calibrate} has classes {list(heldout.class_names)}, '
              f'{args.data} {list(dataset.class_names)}', file=sys.stderr)
        return 2
    if args.tip_distance:
        dataset = dataset.with_tip_distance(args.tip_distance)
        heldout = heldout.with_tip_distance(args.tip_distance) if heldout is not None else None
    t0 = time.perf_counter()
    from .features import InvariantFeatures, PaperFeatures
    features = PaperFeatures(args.components) if args.features == 'paper' else InvariantFeatures()
    model = ShapeModel.train(dataset, features=features, prefixes=args.prefixes, n_hidden=args.hidden,
                             weight_range=args.weight_range, ridge=args.ridge, random_state=args.seed)
    train_s = time.perf_counter() - t0
    model.meta['trained_from'] = str(args.data)
    lines = []
    if heldout is not None:
        contacts = dataset.samples.shape[1]
        calibration = model.calibrate(heldout, range(min(CALIBRATION_FIRST_CONTACT, contacts), contacts + 1))
        lines.append(f'calibrated on {len(heldout.labels)} held-out scans ({args.calibrate}): temperature '
                     f'{calibration["temperature_before"]:g} -> {calibration["temperature"]:.4f}, expected '
                     f'calibration error {100 * calibration["ece_before"]:.2f} % -> {100 * calibration["ece_after"]:.2f} %')
    if args.novelty:
        novelty = model.fit_novelty(dataset, heldout)
        lines.append(f'unknown-object detector: threshold {novelty.threshold:.2f} (the {100 * novelty.quantile:g}th '
                     'percentile of the held-out scans\' novelty)')
    path = model.save(args.output)
    train_accuracy = float((model.predict_index(dataset) == dataset.labels).mean())
    summary = {'output': path, 'samples': int(len(dataset.labels)), 'n_hidden': args.hidden, 'features': args.features,
               'weight_range': args.weight_range, 'train_s': train_s, 'train_accuracy': train_accuracy,
               'classes': list(dataset.class_names), 'prefixes': model.meta.get('prefixes'),
               'calibration': model.meta.get('calibration'),
               'novelty_threshold': model.novelty.threshold if model.novelty is not None else None}
    _emit(args, summary, [f'trained No-Prop-fast ({args.hidden} hidden, ±{args.weight_range:g}) on '
                          f'{len(dataset.labels)} scans in {train_s:.2f} s; training accuracy '
                          f'{100 * train_accuracy:.1f} %; wrote {path}'] + lines)
    return 0


def cmd_score(args) -> int:
    """Accuracy and confusion matrix of a trained model on a dataset."""
    import numpy as np

    from .classifier import ShapeModel
    from .scans import Dataset
    from .models import model_path
    path = model_path(args.model)
    model = ShapeModel.load(path)
    dataset = Dataset.load(args.data)
    if args.tip_distance:
        dataset = dataset.with_tip_distance(args.tip_distance)
    if tuple(dataset.class_names) != tuple(model.class_names):
        print(f'contour-net score: {args.data} has classes {list(dataset.class_names)}, the model '
              f'{path} knows {list(model.class_names)}', file=sys.stderr)
        return 2
    predicted = model.predict_index(dataset)
    k = len(model.class_names)
    confusion = np.zeros((k, k), dtype=int)
    np.add.at(confusion, (dataset.labels, predicted), 1)
    accuracy = float(np.mean(predicted == dataset.labels))
    summary = {'model': str(path), 'data': str(args.data), 'accuracy': accuracy, 'n': int(len(predicted)),
               'class_names': list(model.class_names), 'confusion': confusion.tolist()}
    lines = [f'{path} on {args.data}: accuracy {100 * accuracy:.1f} % of {len(predicted)} scans',
             'confusion (rows: true, columns: predicted): ' + ', '.join(model.class_names)]
    lines += [f'  {name:12s} ' + ' '.join(f'{v:6d}' for v in row) for name, row in zip(model.class_names, confusion)]
    _emit(args, summary, lines)
    return 0


def cmd_evaluate(args) -> int:
    """One experiment of the table in contour_net.experiments: run it, draw it, print it."""
    import dataclasses
    import os
    import warnings

    from sklearn.exceptions import ConvergenceWarning
    from tqdm import tqdm

    from .dataset import generate_dataset
    from .experiments import EXPERIMENTS, PAPER, QUICK
    from .parallel import where
    from .scans import Dataset
    warnings.filterwarnings('ignore', category=ConvergenceWarning)
    sizes = QUICK if args.quick else PAPER
    repeats = args.repeats or (1 if args.quick else 25)
    given = [Dataset.load(path) for path in (args.data or [])]

    def scans(dims, per_shape, normal_phase=False, seed=0, shapes=None, held_out=False):
        """A --data file made with these settings (its seed first; only that seed if ``held_out``,
        where the seed keeps test scans apart from training), else a freshly traced one."""
        shapes = tuple(shapes or RECOGNITION_SHAPES[dims])
        fitting = [ds for ds in given if (ds.meta['dims'], ds.meta['per_shape'], bool(ds.meta['params']['normal_phase']),
                                          tuple(ds.class_names)) == (dims, per_shape, normal_phase, shapes)]
        fitting.sort(key=lambda ds: ds.meta['seed'] != seed)
        if fitting and (fitting[0].meta['seed'] == seed or not held_out):
            return fitting[0]
        params = dataclasses.replace(default_params(dims), normal_phase=normal_phase)
        with tqdm(total=per_shape * len(shapes), desc=f'tracing {dims}D scans', unit='scan',
                  file=sys.stderr, disable=args.no_progress) as bar:
            return generate_dataset(dims, per_shape, params, seed=seed, progress=bar.update, shapes=shapes)

    name = args.experiment or ('fig7c' if args.dims == 2 else 'fig11')
    if name not in EXPERIMENTS:
        print(f'contour-net evaluate: no experiment {name!r}; one of {", ".join(EXPERIMENTS)}', file=sys.stderr)
        return 2
    experiment = EXPERIMENTS[name]
    with _place(args), tqdm(desc=f'{experiment.name}: {experiment.counts}', unit='', file=sys.stderr,
                            disable=args.no_progress or experiment.counts is None) as bar:
        result, title = experiment.run(scans, sizes, args.quick, repeats, args.seed, bar.update)
        computed_on = where()
    png = experiment.plot(os.path.join(args.out_dir, experiment.png), result, title)
    result.update({'png': png, 'quick': bool(args.quick), 'repeats': repeats, 'computed_on': computed_on})
    _emit(args, result, experiment.lines(result) + [f'figure: {png}'])
    return 0


def cmd_demo(args) -> int:
    """The whole simulated system under the supervisor on a random object (``make demo``)."""
    from .demo import run_demo
    return run_demo(seed=args.seed, out_dir=args.out_dir, timeout=args.timeout, recover=args.recover)


def parameter_overrides(settings) -> dict:
    """``NODE.NAME:=VALUE`` strings as {node: {name: value}}; VALUE is YAML, as after ``-p``."""
    overrides = {}
    for setting in settings or ():
        target, sep, text = setting.partition(':=')
        node, dot, name = target.partition('.')
        if not sep or not dot or not node or not name:
            raise ValueError(f'expected NODE.PARAMETER:=VALUE, got {setting!r}')
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ValueError(f'{setting!r}: the value is not YAML: {exc}') from None
        overrides.setdefault(node, {})[name] = value
    return overrides


def cmd_up(args) -> int:
    """Run a system file under the supervisor until Ctrl-C (``ros2 launch`` for contour_net)."""
    from .supervisor import run_system
    try:
        overrides = parameter_overrides(args.param)
    except ValueError as exc:
        print(f'contour-net up: {exc}', file=sys.stderr)
        return 2
    return run_system(args.system, overrides)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='contour-net', description=__doc__.splitlines()[0])
    verbs = parser.add_subparsers(dest='verb', metavar='VERB')
    verbs.required = True

    def common(p):
        p.add_argument('--params-file', metavar='YAML',
                       help='ROS params file with a cpg_node section (default: config/contour_net_<dims>d.yaml)')
        p.add_argument('--normal-phase', action='store_true',
                       help='leave each contact along the surface normal (paper section 3.2)')
        p.add_argument('--recover', action='store_true',
                       help='beyond the paper: search_recovery, stride along the surface and turn the sampling '
                            'circle about the last contact when the surface is lost (docs/MODEL.md)')
        p.add_argument('--json', action='store_true', help='print one JSON object as the last line')

    p = verbs.add_parser('trace', help='trace one object and summarise the contacts (figure 2B)')
    p.add_argument('--dims', type=int, choices=(2, 3), default=2)
    p.add_argument('--shape', default='star', help=f'2D: {", ".join(WORLD_SHAPES[2])}; 3D: {", ".join(WORLD_SHAPES[3])}')
    p.add_argument('--seed', type=int, default=0, help='seeds the pose and the start (default 0)')
    p.add_argument('--steps', type=_positive_int, default=4000,
                   help='control steps of dt to run (default 4000 = 80 s)')
    p.add_argument('--scale', type=_scale, default=None,
                   help='object scale (default: random from the seed, in [1, 2] for 2D '
                        '(section 3.1) and [1, 1.5] for 3D (section 3.3))')
    p.add_argument('--normal-source', choices=('subsample', 'ray'), default='subsample',
                   help='surface normal for --normal-phase: 360 degree sub-sampling as in the '
                        "paper's footnote, or the ray hit's face normal")
    p.add_argument('--png', metavar='FILE', help='write the trace as a figure like figure 2B (2D) or 4 (3D)')
    common(p)
    p.set_defaults(func=cmd_trace)

    p = verbs.add_parser('robustness', help='rough-surface robustness sweep (section 2.3, figure 3B)')
    p.add_argument('--trials', type=_positive_int, default=100, help='trials per noise level (default 100)')
    p.add_argument('--levels', default='0.5:10:0.5', help='noise levels r, start:stop:step (default 0.5:10:0.5)')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--budget', type=_positive_int, default=100000,
                   help='step budget per trial (default 100000 = 2000 s sim time; docs/MODEL.md)')
    p.add_argument('--png', metavar='FILE', help='write the success rates as a figure like figure 3B')
    p.add_argument('--no-progress', action='store_true', help='no progress bar on stderr')
    _add_place_options(p)
    common(p)
    p.set_defaults(func=cmd_robustness, dims=2)

    p = verbs.add_parser('dataset', help='trace random scenes into a shape-recognition dataset (sections 3.1, 3.3)')
    p.add_argument('--dims', type=int, choices=(2, 3), required=True)
    p.add_argument('--per-shape', type=_positive_int, required=True, help='scans per class')
    p.add_argument('--contacts', type=_positive_int, default=35, help='contacts kept per scan (default 35)')
    p.add_argument('--shapes', metavar='A,B,...',
                   help='objects to scan, as the classes in this order (default: the recognition classes; '
                        'e.g. torus,octahedron for objects a model never saw)')
    p.add_argument('--seed', type=int, default=0)
    _add_place_options(p)
    p.add_argument('-o', '--output', required=True, metavar='FILE.npz')
    p.add_argument('--no-progress', action='store_true', help='no progress bar on stderr')
    p.add_argument('--normal-from-contacts', action='store_true',
                   help='with --normal-phase: estimate the surface normal from the contact history, as on '
                        'hardware, instead of taking the simulator\'s')
    common(p)
    p.set_defaults(func=cmd_dataset)

    p = verbs.add_parser('train', help='train the No-Prop-fast shape model on a dataset')
    p.add_argument('--data', required=True, metavar='FILE.npz')
    p.add_argument('--tip-distance', type=_scale, default=None, metavar='LENGTH',
                   help='train on every contact distance replaced by LENGTH (the antenna tip: 38), as contact_node '
                        'reports it for contact sensed by current or accelerometer')
    p.add_argument('-o', '--output', required=True, metavar='MODEL.npz')
    p.add_argument('--hidden', type=_positive_int, default=3000, help='hidden units (default 3000)')
    p.add_argument('--weight-range', type=_scale, default=0.5, help='hidden weights ~ U(-w, w) (default 0.5)')
    p.add_argument('--ridge', type=_scale, default=1e-3, help='ridge term (default 1e-3)')
    p.add_argument('--components', type=_components, default=(0, 1, 2),
                   help='contact components used, of 0 (xdot), 1 (ydot), 2 (size or distance)')
    p.add_argument('--features', choices=('paper', 'invariant'), default='paper',
                   help="the paper's 105 raw inputs, or position/size/rotation-invariant descriptors")
    p.add_argument('--prefixes', type=_contact_counts, metavar='K,...',
                   help='beyond the paper: learn every scan also as it stood after its first K contacts, for early '
                        'decisions (e.g. 5:35:5)')
    p.add_argument('--calibrate', metavar='HELDOUT.npz',
                   help='fit the softmax temperature on these held-out scans (a seed never used for --data), so that '
                        'the confidence is a calibrated probability')
    p.add_argument('--novelty', action='store_true',
                   help='add the unknown-object detector, its threshold set on the --calibrate scans (reject_unknown)')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--json', action='store_true', help='print one JSON object as the last line')
    p.set_defaults(func=cmd_train)

    p = verbs.add_parser('evaluate', help="reproduce the paper's classification figures (10-fold CV)")
    p.add_argument('--experiment', metavar='NAME',
                   help='a figure of docs/REPRODUCTION.md (fig7c, fig8, ..., fig11; beyond: invariant descriptors); '
                        'default: fig11 for --dims 3, fig7c for --dims 2')
    p.add_argument('--dims', type=int, choices=(2, 3), default=3)
    p.add_argument('--quick', action='store_true', help='small datasets, one repetition, small grids (CI)')
    p.add_argument('--repeats', type=_positive_int, help='repetitions of 10-fold CV (default 25; --quick 1)')
    p.add_argument('--data', metavar='FILE.npz', nargs='+',
                   help='datasets to use instead of tracing new ones (matched by dims, per-shape, phase and shapes, '
                        'and seed where it keeps held-out scans apart)')
    p.add_argument('--seed', type=int, default=0)
    _add_place_options(p)
    p.add_argument('--out-dir', default='out', help='where the PNGs go (default out/)')
    p.add_argument('--no-progress', action='store_true')
    p.add_argument('--json', action='store_true', help='print one JSON object as the last line')
    p.set_defaults(func=cmd_evaluate)

    p = verbs.add_parser('score', help='accuracy and confusion matrix of a trained model on a dataset')
    p.add_argument('--model', required=True, metavar='MODEL.npz|default', help='a trained model, or the shipped one')
    p.add_argument('--data', required=True, metavar='FILE.npz', help='a dataset (contour-net dataset)')
    p.add_argument('--tip-distance', type=_scale, default=None, metavar='LENGTH',
                   help='score on every contact distance replaced by LENGTH (as contact_node reports it)')
    p.add_argument('--json', action='store_true', help='print one JSON object as the last line')
    p.set_defaults(func=cmd_score)

    p = verbs.add_parser('demo', help='the demo run by `make demo`: the simulated 3D system on a random object')
    p.add_argument('--seed', type=int, default=None, help='picks the object and its scene (default: random)')
    p.add_argument('--out-dir', default='out', help='where the trace figure goes (default out/)')
    p.add_argument('--timeout', type=float, default=120.0, help='give up after this many seconds (default 120)')
    p.add_argument('--recover', action='store_true',
                   help='beyond the paper: cpg_node with search_recovery, classifier_node with the model trained on '
                        'its scans (the packaged search_recovery model)')
    p.set_defaults(func=cmd_demo)

    p = verbs.add_parser('bag', help='record, play, inspect and recover MCAP bags (rosbag2 layout)')
    from .bag.cli import add_bag_verbs, run as run_bag
    add_bag_verbs(p)
    p.set_defaults(func=run_bag)

    p = verbs.add_parser('up', help='run a system of nodes under the supervisor (config/system_*.yaml)')
    p.add_argument('system', help='system file, e.g. config/system_3d.yaml')
    p.add_argument('-p', '--param', action='append', metavar='NODE.NAME:=VALUE',
                   help='set a node\'s parameter after its files, e.g. -p dynamixel_emulator.seed:=3 (repeatable)')
    p.set_defaults(func=cmd_up, stops_quietly=True)
    return parser


def main(argv=None, started=None) -> int:
    """started: called once the command line is parsed, before a verb runs, unless the verb
    keeps a quiet exit on Ctrl-C until it takes the stop signals itself (``up``: its supervisor
    holds them from its first moment, so a Ctrl-C before that must not be an exception)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if started is not None and not getattr(args, 'stops_quietly', False):
        started()
    try:
        return args.func(args)
    except (ParameterError, ParamsFileError, FileNotFoundError, NpzFileError, ConnectionError) as exc:
        print(f'contour-net {args.verb}: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'contour-net {args.verb}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
