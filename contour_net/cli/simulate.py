"""``contour-net trace | robustness | dataset``: the simulated worlds, traced."""
from __future__ import annotations

import sys
import time

from contour_net.cli.args import add_model_options, add_place_options, emit, model_params, place, positive_int, scale
from contour_net.model.pair import COORDINATION_MODES, SHAFT_RULES
from contour_net.model.shapes import WORLD_SHAPES
from contour_net.recognition.scans import SCAN_CONTACTS


def cmd_trace(args) -> int:
    from contour_net.experiments.pair import trace_pair
    from contour_net.experiments.tracing import TRACE_STEPS, trace_shape
    from contour_net.model.pair import PairParams
    try:
        if args.pair:
            if args.dims != 3:
                raise ValueError('a pair of feelers traces in 3D: give --dims 3')
            summary = trace_pair(args.shape, model_params(args),
                                 PairParams(coordination=args.coordination, shafts=args.shafts),
                                 seed=args.seed, steps=args.steps, png=args.png)
            emit(args, summary, pair_trace_lines(summary))
            return 0
        summary = trace_shape(args.dims, args.shape, model_params(args), seed=args.seed, steps=args.steps or TRACE_STEPS,
                              scale=args.scale, normal_source=args.normal_source, png=args.png)
    except ValueError as exc:
        print(f'contour-net trace: {exc}', file=sys.stderr)
        return 2
    emit(args, summary, trace_lines(summary))
    return 0


def pair_trace_lines(s: dict) -> list:
    lines = [f'traced {s["shape"]} with a pair of feelers ({s["coordination"]}, scale {s["scale"]:.2f}, seed '
             f'{s["seed"]}) for {s["steps"]} steps = {s["sim_time_s"]:.1f} s sim time',
             f'  contacts {" + ".join(f"{c} ({a})" for c, a in zip(s["contacts"], s["antennas"]))}, '
             f'{s["crossings"]} crossings, {s["partner_contacts"]} partner contacts (shafts {s["shafts"]}; told '
             f'{" + ".join(map(str, s["partner_touches"]))}), '
             f'closest shafts {s["min_clearance"]:.2f}, wall {s["wall_s"]:.2f} s']
    if 'png' in s:
        lines.append(f'  figure: {s["png"]}')
    return lines


def trace_lines(s: dict) -> list:
    recovery = (f' ({s["stride_forwards"]} of them strides, +{s["recovery_forwards"]} turns: search_recovery)'
                if s['search_recovery'] else '')
    if s['dims'] == 2:
        where = f'2D, scale {s["scale"]:.2f}, rotation {s["rotation_deg"]:.0f} deg'
        detail = (f'perimeter coverage {s["perimeter_coverage"]:.3f} (within {s["coverage_tolerance"]:.3g} of a '
                  'contact)')
    else:
        where = f'3D, scale {s["scale"]:.2f}, centre ({", ".join(f"{v:.1f}" for v in s["position"])})'
        d = s['contact_distance']
        detail = 'contact distance ' + (f'{d["min"]:.2f} / {d["mean"]:.2f} / {d["max"]:.2f} (min / mean / max)'
                                        if d['min'] is not None else 'none')
    lines = [f'traced {s["shape"]} ({where}, seed {s["seed"]}) for {s["steps"]} steps = {s["sim_time_s"]:.1f} s '
             'sim time',
             f'  contacts {s["contacts"]}, phase forwards {s["phase_forwards"]}{recovery}, {detail}, '
             f'wall {s["wall_s"]:.2f} s']
    if 'png' in s:
        lines.append(f'  figure: {s["png"]}')
    return lines


def cmd_robustness(args) -> int:
    from tqdm import tqdm

    from contour_net.experiments.robustness import parse_levels, robustness_sweep
    try:
        levels = parse_levels(args.levels)
    except ValueError as exc:
        print(f'contour-net robustness: {exc}', file=sys.stderr)
        return 2
    with place(args), tqdm(total=args.budget, desc=f'robustness ({len(levels)} levels x {args.trials} trials)',
                           unit='step', file=sys.stderr, disable=args.no_progress) as bar:
        result = robustness_sweep(model_params(args), levels, trials=args.trials, seed=args.seed,
                                  budget_steps=args.budget, progress=bar.update, png=args.png)
    lines = ['noise r   success']
    lines += [f'{level:7.2f}   {100 * rate:6.1f} %' for level, rate in zip(result['levels'], result['success_rate'])]
    if args.png:
        lines.append(f'figure: {result["png"]}')
    lines.append(f'{args.trials} trials per level, budget {args.budget} steps, wall {result["wall_s"]:.1f} s')
    emit(args, result, lines)
    return 0


def cmd_sensed_dataset(args) -> int:
    """``dataset --sensed``: scans through the sensed chain (the emulated servos and contact_node's sensing)."""
    from tqdm import tqdm

    from contour_net.experiments.sensing import sensed_dataset
    from contour_net.hardware.contact_distance import CalibrationError, ShaftCalibration
    if args.dims != 3 or args.shapes:
        print('contour-net dataset: --sensed scans the 3D recognition objects', file=sys.stderr)
        return 2
    try:
        calibration = ShaftCalibration.read(args.sensed)
    except CalibrationError as exc:
        print(f'contour-net dataset: {exc}', file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    with tqdm(total=3 * args.per_shape, desc='sensing 3D scans', unit='scan', file=sys.stderr,
              disable=args.no_progress) as bar:
        dataset = sensed_dataset(args.per_shape, args.seed, calibration, contacts=args.contacts, progress=bar.update)
    path = dataset.save(args.output)
    short = int((dataset.n_contacts < args.contacts).sum())
    print(f'wrote {path}: {len(dataset.labels)} sensed scans of up to {args.contacts} contacts '
          f'({time.perf_counter() - t0:.1f} s; {short} ended short of {args.contacts})')
    return 0


def cmd_dataset(args) -> int:
    from tqdm import tqdm

    from contour_net.experiments.dataset import dataset_summary, encircling_report, generate_dataset, scan_shapes
    params = model_params(args)
    if args.pair:
        return cmd_pair_dataset(args, params)
    if args.sensed:
        return cmd_sensed_dataset(args)
    try:
        if args.normal_from_contacts and not params.normal_phase:
            raise ValueError('--normal-from-contacts needs --normal-phase')
        shapes = scan_shapes(args.dims, args.shapes.split(',') if args.shapes else None)
    except ValueError as exc:
        print(f'contour-net dataset: {exc}', file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    with place(args), tqdm(total=args.per_shape * len(shapes), desc=f'tracing {args.dims}D scans', unit='scan',
                           file=sys.stderr, disable=args.no_progress) as bar:
        dataset = generate_dataset(args.dims, args.per_shape, params, contacts=args.contacts, seed=args.seed,
                                   progress=bar.update, normal_from_contacts=args.normal_from_contacts, shapes=shapes)
    path = dataset.save(args.output)
    summary = dataset_summary(dataset, args.contacts, path, time.perf_counter() - t0)
    lines = [f'wrote {path}: {summary["samples"]} scans of {args.contacts} contacts x '
             f'{", ".join(dataset.components)} ({summary["wall_s"]:.1f} s)'] + encircling_report(dataset)
    if summary['encircled'] < 1.0:
        lines.append(f'note: {100 * (1 - summary["encircled"]):.1f} % of scans did not go once round their object '
                     'within the kept contacts (section 3.1 asks that all do)')
    emit(args, summary, lines)
    return 0


def cmd_pair_dataset(args, params) -> int:
    """`contour-net dataset --dims 3 --pair`: pair scans (both antennae's contacts, tagged), early fusion's data."""
    from tqdm import tqdm

    from contour_net.experiments.pair import pair_training_scans, trace_training_pairs
    if args.dims != 3 or args.shapes or args.normal_from_contacts:
        print('contour-net dataset: --pair scans the 3D recognition objects: give --dims 3, no --shapes or '
              '--normal-from-contacts', file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    with place(args), tqdm(total=3 * args.per_shape, desc='tracing pair scans', unit='head', file=sys.stderr,
                           disable=args.no_progress) as bar:
        scans, _ = pair_training_scans(*trace_training_pairs(args.per_shape, args.seed, params, args.coordination,
                                                             contacts=args.contacts, progress=bar.update))
    path = scans.save(args.output)
    per_antenna = [float(((scans.antenna == side) & (scans.antenna >= 0)).sum(axis=1).mean()) for side in (0, 1)]
    summary = {'output': path, 'samples': int(len(scans.labels)), 'pair': True, 'coordination': args.coordination,
               'contacts': args.contacts, 'contacts_per_antenna': per_antenna, 'wall_s': time.perf_counter() - t0}
    emit(args, summary, [f'wrote {path}: {summary["samples"]} pair scans of {args.contacts} contacts '
                         f'({per_antenna[0]:.1f} left + {per_antenna[1]:.1f} right on average, {args.coordination}; '
                         f'{summary["wall_s"]:.1f} s)'])
    return 0


def add_verbs(verbs) -> None:
    p = verbs.add_parser('trace', help='trace one object and summarise the contacts (figure 2B)')
    p.add_argument('--dims', type=int, choices=(2, 3), default=2)
    p.add_argument('--shape', default='star', help=f'2D: {", ".join(WORLD_SHAPES[2])}; 3D: {", ".join(WORLD_SHAPES[3])}')
    p.add_argument('--seed', type=int, default=0, help='seeds the pose and the start (default 0)')
    p.add_argument('--steps', type=positive_int, default=None,
                   help="control steps of dt to run (default: figure 2B's length, 80 s)")
    p.add_argument('--scale', type=scale, default=None,
                   help='object scale (default: random from the seed, in [1, 2] for 2D '
                        '(section 3.1) and [1, 1.5] for 3D (section 3.3))')
    p.add_argument('--normal-source', choices=('subsample', 'ray'), default='subsample',
                   help='surface normal for --normal-phase: 360 degree sub-sampling as in the '
                        "paper's footnote, or the ray hit's face normal")
    p.add_argument('--png', metavar='FILE', help='write the trace as a figure like figure 2B (2D) or 4 (3D)')
    p.add_argument('--pair', action='store_true',
                   help='3D, beyond the paper: a head with two antennae (docs/MODEL.md, "A pair of feelers")')
    p.add_argument('--coordination', choices=COORDINATION_MODES, default='attention_beside',
                   help='--pair: how the two are coupled (default attention_beside)')
    p.add_argument('--shafts', choices=SHAFT_RULES, default='pass_through',
                   help='--pair: pass_through, the shafts pass through each other and are counted (the default, '
                        'for studies); obstacles, they stop each other as a real head\'s do (partner contacts), and the CPGs tell '
                        'the partner\'s shaft from the object')
    add_model_options(p)
    p.set_defaults(func=cmd_trace)

    p = verbs.add_parser('robustness', help='rough-surface robustness sweep (section 2.3, figure 3B)')
    p.add_argument('--trials', type=positive_int, default=100, help='trials per noise level (default 100)')
    p.add_argument('--levels', default='0.5:10:0.5', help='noise levels r, start:stop:step (default 0.5:10:0.5)')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--budget', type=positive_int, default=100000,
                   help='step budget per trial (default 100000 = 2000 s sim time; docs/MODEL.md)')
    p.add_argument('--png', metavar='FILE', help='write the success rates as a figure like figure 3B')
    p.add_argument('--no-progress', action='store_true', help='no progress bar on stderr')
    add_place_options(p)
    add_model_options(p)
    p.set_defaults(func=cmd_robustness, dims=2)

    p = verbs.add_parser('dataset', help='trace random scenes into a shape-recognition dataset (sections 3.1, 3.3)')
    p.add_argument('--dims', type=int, choices=(2, 3), required=True)
    p.add_argument('--per-shape', type=positive_int, required=True, help='scans per class')
    p.add_argument('--contacts', type=positive_int, default=SCAN_CONTACTS,
                   help=f'contacts kept per scan (default {SCAN_CONTACTS})')
    p.add_argument('--shapes', metavar='A,B,...',
                   help='objects to scan, as the classes in this order (default: the recognition classes; '
                        'e.g. torus,octahedron for objects a model never saw)')
    p.add_argument('--seed', type=int, default=0)
    add_place_options(p)
    p.add_argument('-o', '--output', required=True, metavar='FILE.npz')
    p.add_argument('--no-progress', action='store_true', help='no progress bar on stderr')
    p.add_argument('--normal-from-contacts', action='store_true',
                   help='with --normal-phase: estimate the surface normal from the contact history, as on '
                        'hardware, instead of taking the simulator\'s')
    p.add_argument('--pair', action='store_true', help='3D, beyond the paper: pair scans of a head with two antennae')
    p.add_argument('--coordination', choices=COORDINATION_MODES, default='attention_beside',
                   help='--pair: how the two are coupled (default attention_beside)')
    p.add_argument('--sensed', metavar='CALIBRATION.yaml',
                   help='3D: scans as the robot senses them, through the emulated servos on a flexible shaft and '
                        'contact_node\'s sensing with this calibration (contour_net.experiments.sensing; Table 1 '
                        'only, the emulator\'s scenes)')
    add_model_options(p)
    p.set_defaults(func=cmd_dataset)
