"""`contour-net <verb>`: the package's command line, in the style of `ros2 <verb>`.

Every verb has --help; with --json the last line of stdout is one JSON object.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from .params import ContourNetParams, ParameterError, ParamsFileError, default_params

SHAPES_2D = ('triangle', 'square', 'star', 'circle')


def _params(args) -> ContourNetParams:
    if args.params_file:
        params = ContourNetParams.from_file(args.params_file)
    else:
        params = default_params(args.dims)
    if getattr(args, 'normal_phase', False):
        params = dataclasses.replace(params, normal_phase=True)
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


def cmd_trace(args) -> int:
    if args.dims == 3:
        return _trace_3d(args)
    if args.shape not in SHAPES_2D:
        print(f'contour-net trace: 2D shapes are {", ".join(SHAPES_2D)}; got {args.shape!r}',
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
                 f'{"surface-normal" if params.normal_phase else "fixed 180°"} phase: '
                 f'{summary["contacts"]} contacts')
        summary['png'] = plot_planar_trace(args.png, [start.contour], run.path[:, 0], points, title)
    lines = [
        f'traced {args.shape} (2D, scale {start.scale:.2f}, rotation {summary["rotation_deg"]:.0f} deg, '
        f'seed {args.seed}) for {summary["steps"]} steps = {summary["sim_time_s"]:.1f} s sim time',
        f'  contacts {summary["contacts"]}, phase forwards {summary["phase_forwards"]}, '
        f'perimeter coverage {summary["perimeter_coverage"]:.3f} '
        f'(within {summary["coverage_tolerance"]:.3g} of a contact), wall {summary["wall_s"]:.2f} s',
    ]
    if args.png:
        lines.append(f'  figure: {summary["png"]}')
    _emit(args, summary, lines)
    return 0


def _trace_3d(args) -> int:
    from sim_bridge.shapes3d import SHAPES_3D

    if args.shape not in SHAPES_3D:
        print(f'contour-net trace: 3D shapes are {", ".join(SHAPES_3D)}; got {args.shape!r}',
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
        import numpy as np

        from sim_bridge.antenna import AntennaModel
        from .plotting import plot_antenna_trace
        antenna = AntennaModel()
        _, points, _, distances = run.events.for_antenna(0)
        directions = antenna.direction(run.path[:, 0])
        depth = float(np.mean(distances)) if len(distances) else antenna.length
        vertices, triangles = scene.mesh()
        title = (f'{args.shape}, scale {scene.scale:.2f}, seed {args.seed}, '
                 f'{"surface-normal" if params.normal_phase else "fixed 180°"} phase: '
                 f'{summary["contacts"]} contacts')
        summary['png'] = plot_antenna_trace(args.png, vertices, triangles, np.zeros(3),
                                            antenna.length * directions, points,
                                            depth_path=depth * directions,
                                            antenna_end=depth * directions[-1], title=title)
    d = summary['contact_distance']
    lines = [
        f'traced {args.shape} (3D, scale {scene.scale:.2f}, centre '
        f'({", ".join(f"{v:.1f}" for v in scene.position)}), seed {args.seed}) for {summary["steps"]} '
        f'steps = {summary["sim_time_s"]:.1f} s sim time',
        f'  contacts {summary["contacts"]}, phase forwards {summary["phase_forwards"]}, contact distance '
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
    with tqdm(total=args.budget, desc=f'robustness ({len(levels)} levels x {args.trials} trials)',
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


def cmd_demo(args) -> int:
    """Offline 2D demo until the ROS nodes exist: trace the star, write the figure."""
    ns = argparse.Namespace(dims=2, shape='star', seed=args.seed, steps=4000, scale=None,
                            normal_phase=False, normal_source='subsample', params_file=None,
                            png=args.png, json=False)
    return cmd_trace(ns)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='contour-net', description=__doc__.splitlines()[0])
    verbs = parser.add_subparsers(dest='verb', metavar='VERB')
    verbs.required = True

    def common(p):
        p.add_argument('--params-file', metavar='YAML',
                       help='ROS params file with a cpg_node section (default: config/contour_net_<dims>d.yaml)')
        p.add_argument('--normal-phase', action='store_true',
                       help='leave each contact along the surface normal (paper section 3.2)')
        p.add_argument('--json', action='store_true', help='print one JSON object as the last line')

    p = verbs.add_parser('trace', help='trace one object and summarise the contacts (figure 2B)')
    p.add_argument('--dims', type=int, choices=(2, 3), default=2)
    p.add_argument('--shape', default='star', help='2D: ' + ', '.join(SHAPES_2D) + '; 3D: torus, '
                   'octahedron, soccer_ball, cube, tetrahedron')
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
    common(p)
    p.set_defaults(func=cmd_robustness, dims=2)

    p = verbs.add_parser('demo', help='the demo run by `make demo`')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--png', default='out/demo_star.png', help='figure path (default out/demo_star.png)')
    p.set_defaults(func=cmd_demo)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ParameterError, ParamsFileError, FileNotFoundError) as exc:
        print(f'contour-net {args.verb}: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'contour-net {args.verb}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
