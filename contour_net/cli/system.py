"""``contour-net demo | up``: whole systems under the supervisor."""
from __future__ import annotations

import sys

from contour_net.model.pair import COORDINATION_MODES, SHAFT_RULES


def cmd_demo(args) -> int:
    """The whole simulated system under the supervisor on a random object (``make demo``)."""
    from contour_net.system.demo import run_demo
    return run_demo(seed=args.seed, out_dir=args.out_dir, timeout=args.timeout, recover=args.recover,
                    pair=args.pair, coordination=args.coordination, compose=not args.processes, shafts=args.shafts)


def cmd_up(args) -> int:
    """Run a system file under the supervisor until Ctrl-C (``ros2 launch`` for contour_net)."""
    from contour_net.system.supervisor import run_system
    from contour_net.system.system_file import parameter_overrides
    try:
        overrides = parameter_overrides(args.param)
    except ValueError as exc:
        print(f'contour-net up: {exc}', file=sys.stderr)
        return 2
    return run_system(args.system, overrides, compose=args.compose)


def add_verbs(verbs) -> None:
    p = verbs.add_parser('demo', help='the demo run by `make demo`: the simulated 3D system on a random object')
    p.add_argument('--seed', type=int, default=None, help='picks the object and its scene (default: random)')
    p.add_argument('--out-dir', default='out', help='where the trace figure goes (default out/)')
    p.add_argument('--timeout', type=float, default=120.0, help='give up after this many seconds (default 120)')
    p.add_argument('--recover', action='store_true',
                   help='beyond the paper: cpg_node with search_recovery, classifier_node with the model trained on '
                        'its scans (the packaged search_recovery model)')
    p.add_argument('--pair', action='store_true',
                   help='beyond the paper: a head of two antennae (config/system_pair_3d.yaml), recognising together')
    p.add_argument('--coordination', choices=COORDINATION_MODES, default='independent',
                   help='with --pair: how its two cpg_nodes are coupled (docs/MODEL.md, "A pair of feelers"; '
                        'default independent, the fastest to a right decision)')
    p.add_argument('--shafts', choices=SHAFT_RULES, default='pass_through',
                   help='with --pair: pass_through, the shafts pass through each other (counted; the default); '
                        'obstacles, they stop each other as a real head\'s do, and both CPGs tell the partner\'s '
                        'shaft from the object')
    p.add_argument('--processes', action='store_true',
                   help='every node a process of its own (default: the system composed in one process, which gives '
                        'the same run and is faster; docs/SUPERVISOR.md, "Composition")')
    p.set_defaults(func=cmd_demo)

    p = verbs.add_parser('up', help='run a system of nodes under the supervisor (config/system_*.yaml)')
    p.add_argument('system', help='system file, e.g. config/system_3d.yaml')
    p.add_argument('-p', '--param', action='append', metavar='NODE.NAME:=VALUE',
                   help='set a node\'s parameter after its files, e.g. -p dynamixel_emulator.seed:=3 (repeatable)')
    p.add_argument('--compose', action='store_true',
                   help='every node that can be composed in one process, on one executor (docs/SUPERVISOR.md, '
                        '"Composition"), whatever the file\'s process keys say')
    p.set_defaults(func=cmd_up, stops_quietly=True)
