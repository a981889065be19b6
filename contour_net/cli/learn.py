"""``contour-net train | learn | cluster | score | evaluate``: shape models trained, taught more,
scans grouped without labels, models scored, and the paper's experiments run."""
from __future__ import annotations

import sys
import time

from contour_net.cli.args import (NamesFrom, add_json_option, add_place_options, components, contact_counts, emit,
                                  place, positive_int, scale)


def cmd_train(args) -> int:
    from contour_net.recognition.classifier import fit_shape_model
    from contour_net.recognition.scans import Dataset, concatenate
    if args.novelty and not args.calibrate:
        print('contour-net train: --novelty sets its threshold on held-out scans: give --calibrate HELDOUT.npz',
              file=sys.stderr)
        return 2
    parts = [Dataset.load(path) for path in args.data]
    heldout = Dataset.load(args.calibrate) if args.calibrate else None
    if args.tip_distance:               # as contact_node reports a contact: at the tip
        parts = [part.with_tip_distance(args.tip_distance) for part in parts]
        heldout = heldout.with_tip_distance(args.tip_distance) if heldout is not None else None
    t0 = time.perf_counter()
    try:
        network_params = ({'max_iter': args.rounds} if args.network == 'trees' else
                          {'n_hidden': args.hidden, 'weight_range': args.weight_range, 'ridge': args.ridge})
        model = fit_shape_model(parts, heldout, novelty=args.novelty, features=args.features,
                                components=args.components, prefixes=args.prefixes, merge=args.merge,
                                network=args.network, random_state=args.seed, **network_params)
    except ValueError as exc:
        print(f'contour-net train: {exc} (--data {" ".join(args.data)}, --calibrate {args.calibrate})', file=sys.stderr)
        return 2
    train_s = time.perf_counter() - t0
    model.meta['trained_from'] = ' '.join(args.data)
    dataset = concatenate(parts)
    path = model.save(args.output)
    train_accuracy = float((model.predict_index(dataset) == dataset.labels).mean())
    calibration = model.meta.get('calibration')
    summary = {'output': path, 'samples': int(len(dataset.labels)), 'n_hidden': args.hidden, 'features': args.features,
               'weight_range': args.weight_range, 'train_s': train_s, 'train_accuracy': train_accuracy,
               'classes': list(dataset.class_names), 'prefixes': model.meta.get('prefixes'),
               'calibration': calibration,
               'novelty_threshold': model.novelty.threshold_ if model.novelty is not None else None}
    summary['network'] = args.network
    network = (f'boosted trees ({args.rounds} rounds)' if args.network == 'trees' else
               f'No-Prop-fast ({args.hidden} hidden, ±{args.weight_range:g})')
    lines = [f'trained {network} on {len(dataset.labels)} scans '
             f'in {train_s:.2f} s; training accuracy {100 * train_accuracy:.1f} %; wrote {path}']
    if calibration:
        lines.append(f'calibrated on {calibration["scans"]} held-out scans ({args.calibrate}): temperature '
                     f'{calibration["temperature_before"]:g} -> {calibration["temperature"]:.4f}, expected calibration '
                     f'error {100 * calibration["ece_before"]:.2f} % -> {100 * calibration["ece_after"]:.2f} %')
    if model.novelty is not None:
        lines.append(f'unknown-object detector: threshold {model.novelty.threshold_:.2f} (the '
                     f'{100 * model.novelty.quantile_:g}th percentile of the held-out scans\' novelty)')
    emit(args, summary, lines)
    return 0


def cmd_learn(args) -> int:
    """Teach a model more scans (and their class, if new), exactly as if it had been trained on them."""
    from contour_net.recognition.classifier import ShapeModel
    from contour_net.recognition.models import model_path
    from contour_net.recognition.npzio import NpzFileError
    from contour_net.recognition.scans import Dataset
    try:
        path = model_path(args.model)
        model = ShapeModel.load(path)
        dataset = Dataset.load(args.data)
    except NpzFileError as exc:
        print(f'contour-net learn: {exc}', file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    try:
        record = model.learn(dataset, label=args.label, scan_weight=args.scan_weight)
    except ValueError as exc:
        print(f'contour-net learn: {path} cannot learn {args.data}: {exc}', file=sys.stderr)
        return 2
    learn_s = time.perf_counter() - t0
    record['from_file'] = str(args.data)
    out = model.save(args.output)
    summary = {'output': out, 'model': str(path), 'data': str(args.data), 'learn_s': learn_s,
               'classes': list(model.class_names), **record}
    lines = [f'learnt {record["scans"]} scans ('
             + ', '.join(f'{n} {name}' for name, n in record['per_class'].items()) + f') in {learn_s:.2f} s; '
             + (f'new classes: {", ".join(record["new_classes"])}; ' if record['new_classes'] else '')
             + f'wrote {out} ({len(model.class_names)} classes: {", ".join(model.class_names)})']
    emit(args, summary, lines)
    return 0


def cmd_cluster(args) -> int:
    """Group a dataset's scans without their labels; name each cluster from one of its scans and
    score both against the labels the file has."""
    from contour_net.recognition.clustering import CLUSTERS_PER_OBJECT, clustering_scores
    from contour_net.recognition.npzio import NpzFileError
    from contour_net.recognition.scans import Dataset
    try:
        dataset = Dataset.load(args.data)
    except NpzFileError as exc:
        print(f'contour-net cluster: {exc}', file=sys.stderr)
        return 2
    clusters = args.clusters or CLUSTERS_PER_OBJECT * len(dataset.class_names)
    t0 = time.perf_counter()
    try:
        scores = clustering_scores(dataset, clusters, args.method, args.seed)
    except ValueError as exc:
        print(f'contour-net cluster: {args.data}: {exc}', file=sys.stderr)
        return 2
    summary = {'data': str(args.data), 'objects': list(dataset.class_names), 'cluster_s': time.perf_counter() - t0,
               **scores}
    lines = [f'{scores["scans"]} scans of {args.data} in {clusters} clusters ({args.method}), found without their '
             f'labels: adjusted Rand index {scores["ari_clusters"]:.3f} against the {len(dataset.class_names)} objects',
             f'each cluster named from one of its scans ({scores["labelled_scans"]} labelled): adjusted Rand index '
             f'{scores["ari_named"]:.3f}, {100 * scores["named_accuracy"]:.1f} % of scans named right; clusters '
             f'{100 * scores["purity"]:.1f} % pure']
    emit(args, summary, lines)
    return 0


def cmd_score(args) -> int:
    """Accuracy and confusion matrix of a trained model on a dataset."""
    from contour_net.experiments.evaluation import score_model
    from contour_net.recognition.classifier import ShapeModel
    from contour_net.recognition.models import model_path
    from contour_net.recognition.scans import Dataset
    path = model_path(args.model)
    model = ShapeModel.load(path)
    dataset = Dataset.load(args.data)
    if args.tip_distance:
        dataset = dataset.with_tip_distance(args.tip_distance)
    try:
        score = score_model(model, dataset)
    except ValueError as exc:
        print(f'contour-net score: {args.data} against {path}: {exc}', file=sys.stderr)
        return 2
    summary = {'model': str(path), 'data': str(args.data), **score}
    lines = [f'{path} on {args.data}: accuracy {100 * score["accuracy"]:.1f} % of {score["n"]} scans',
             'confusion (rows: true, columns: predicted): ' + ', '.join(model.class_names)]
    lines += [f'  {name:12s} ' + ' '.join(f'{v:6d}' for v in row)
              for name, row in zip(model.class_names, score['confusion'])]
    emit(args, summary, lines)
    return 0


def cmd_evaluate(args) -> int:
    """One experiment of contour_net.experiments.registry: run it, draw it, print it."""
    from contour_net.experiments.registry import DEFAULT_EXPERIMENT, EXPERIMENTS, run_experiment
    from contour_net.recognition.scans import Dataset
    name = args.experiment or DEFAULT_EXPERIMENT[args.dims]
    if name not in EXPERIMENTS:
        print(f'contour-net evaluate: no experiment {name!r}; one of {", ".join(EXPERIMENTS)}', file=sys.stderr)
        return 2
    given = [Dataset.load(path) for path in (args.data or [])]
    with place(args):
        report = run_experiment(name, out_dir=args.out_dir, quick=args.quick, repeats=args.repeats, seed=args.seed,
                                data=given, progress=not args.no_progress)
    emit(args, report.result, report.lines)
    return 0


def add_verbs(verbs) -> None:
    CLUSTER_METHODS = NamesFrom('contour_net.recognition.clustering', 'CLUSTER_METHODS')
    FEATURE_KINDS = NamesFrom('contour_net.recognition.features', 'FEATURE_KINDS')
    NETWORK_KINDS = NamesFrom('contour_net.recognition.classifier', 'NETWORK_KINDS')
    p = verbs.add_parser('train', help='train a shape model (the paper\'s No-Prop-fast, or boosted trees) on a dataset')
    p.add_argument('--data', required=True, nargs='+', metavar='FILE.npz',
                   help='the training scans; several files are joined, each learnt at the --prefixes up to its '
                        'own length (scans of 35 contacts beside scans traced on to 70)')
    p.add_argument('--tip-distance', type=scale, default=None, metavar='LENGTH',
                   help='train on every contact distance replaced by LENGTH (the antenna tip: 38), as contact_node '
                        'reports it for contact sensed by current or accelerometer')
    p.add_argument('-o', '--output', required=True, metavar='MODEL.npz')
    p.add_argument('--network', choices=NETWORK_KINDS, default='noprop', metavar='KIND',
                   help='noprop: the paper\'s No-Prop-fast (default); trees: gradient-boosted trees on the invariant '
                        'descriptors, beyond the paper (the sensed model: better on scans as the servos sense them, '
                        'cannot learn on the robot)')
    p.add_argument('--rounds', type=positive_int, default=300, help='--network trees: boosting rounds (default 300)')
    p.add_argument('--hidden', type=positive_int, default=3000, help='hidden units (default 3000)')
    p.add_argument('--weight-range', type=scale, default=0.5, help='hidden weights ~ U(-w, w) (default 0.5)')
    p.add_argument('--ridge', type=scale, default=1e-3, help='ridge term (default 1e-3)')
    p.add_argument('--components', type=components, default=(0, 1, 2),
                   help='contact components used, of 0 (xdot), 1 (ydot), 2 (size or distance)')
    p.add_argument('--features', choices=FEATURE_KINDS, default='paper', metavar='KIND',
                   help="the paper's 105 raw inputs, or position/size/rotation-invariant descriptors "
                        "(one of: %(choices)s)")
    p.add_argument('--merge', type=float, default=0.0, metavar='FRACTION',
                   help='invariant features: drop each contact within FRACTION of the scan\'s RMS pose radius of the '
                        'last one kept (a flexible shaft reports one place more than once; the sensed model: 0.2)')
    p.add_argument('--prefixes', type=contact_counts, metavar='K,...',
                   help='beyond the paper: learn every scan also as it stood after its first K contacts, for early '
                        'decisions (e.g. 5:35:5)')
    p.add_argument('--calibrate', metavar='HELDOUT.npz',
                   help='fit the softmax temperature on these held-out scans (a seed never used for --data), so that '
                        'the confidence is a calibrated probability')
    p.add_argument('--novelty', action='store_true',
                   help='add the unknown-object detector, its threshold set on the --calibrate scans (reject_unknown)')
    p.add_argument('--seed', type=int, default=0)
    add_json_option(p)
    p.set_defaults(func=cmd_train)

    p = verbs.add_parser('evaluate', help="reproduce the paper's classification figures (10-fold CV)")
    p.add_argument('--experiment', metavar='NAME',
                   help='a figure of docs/REPRODUCTION.md (fig7c, fig8, ..., fig11; beyond: invariant descriptors); '
                        'default: fig11 for --dims 3, fig7c for --dims 2')
    p.add_argument('--dims', type=int, choices=(2, 3), default=3)
    p.add_argument('--quick', action='store_true', help='small datasets, one repetition, small grids (CI)')
    p.add_argument('--repeats', type=positive_int, help='repetitions of 10-fold CV (default 25; --quick 1)')
    p.add_argument('--data', metavar='FILE.npz', nargs='+',
                   help='datasets to use instead of tracing new ones (matched by dims, per-shape, phase and shapes, '
                        'and seed where it keeps held-out scans apart)')
    p.add_argument('--seed', type=int, default=0)
    add_place_options(p)
    p.add_argument('--out-dir', default='out', help='where the PNGs go (default out/)')
    p.add_argument('--no-progress', action='store_true')
    add_json_option(p)
    p.set_defaults(func=cmd_evaluate)

    p = verbs.add_parser('learn', help='teach a trained model more scans, and new objects, without its training data')
    p.add_argument('--model', required=True, metavar='MODEL.npz|default', help='a trained model (format 2), or the '
                   'shipped one')
    p.add_argument('--data', required=True, metavar='NEW.npz', help='the scans to learn (contour-net dataset)')
    p.add_argument('--label', metavar='NAME', help='learn every scan as this object (default: each under its own '
                   'class name); a name the model does not know becomes a new class')
    p.add_argument('--scan-weight', type=scale, default=None, metavar='W',
                   help='how many times each learnt scan counts in the network\'s least squares (default 30: a few '
                        'scans of a new object against thousands of each trained one)')
    p.add_argument('-o', '--output', required=True, metavar='MODEL2.npz')
    add_json_option(p)
    p.set_defaults(func=cmd_learn)

    p = verbs.add_parser('cluster', help='group scans without labels, each cluster named later from one scan')
    p.add_argument('--data', required=True, metavar='FILE.npz', help='scans (contour-net dataset); their labels are '
                   'used only to score the clusters and to name each from one of its scans')
    p.add_argument('--clusters', type=positive_int, metavar='K',
                   help='clusters to find (default: 10 per object of the file: one object traces several outlines)')
    p.add_argument('--method', choices=CLUSTER_METHODS, default='kmeans', metavar='METHOD',
                   help='kmeans (default, the best measured), gmm (a Gaussian mixture), rbm (a Bernoulli restricted '
                        'Boltzmann machine, then k-means)')
    p.add_argument('--seed', type=int, default=0, help='for the clustering and the scan that names each cluster')
    add_json_option(p)
    p.set_defaults(func=cmd_cluster)

    p = verbs.add_parser('score', help='accuracy and confusion matrix of a trained model on a dataset')
    p.add_argument('--model', required=True, metavar='MODEL.npz|default', help='a trained model, or the shipped one')
    p.add_argument('--data', required=True, metavar='FILE.npz', help='a dataset (contour-net dataset)')
    p.add_argument('--tip-distance', type=scale, default=None, metavar='LENGTH',
                   help='score on every contact distance replaced by LENGTH (as contact_node reports it)')
    add_json_option(p)
    p.set_defaults(func=cmd_score)

