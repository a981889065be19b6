"""`contour-net <verb>`: the package's command line, in the style of `ros2 <verb>`.

Every verb has --help; with --json the last line of stdout is one JSON object. Each verb
parses, calls one function of a lower layer (one a Python user calls the same way) and prints.
"""
from __future__ import annotations

import argparse
import sys

from contour_net.cli import hardware, learn, simulate, system
from contour_net.model.params import ParameterError, ParamsFileError
from contour_net.recognition.npzio import NpzFileError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='contour-net', description=__doc__.splitlines()[0])
    verbs = parser.add_subparsers(dest='verb', metavar='VERB')
    verbs.required = True
    simulate.add_verbs(verbs)
    learn.add_verbs(verbs)
    system.add_verbs(verbs)
    hardware.add_verbs(verbs)
    p = verbs.add_parser('bag', help='record, play, inspect and recover MCAP bags (rosbag2 layout)')
    from contour_net.bag.cli import add_bag_verbs, run as run_bag
    add_bag_verbs(p)
    p.set_defaults(func=run_bag)
    return parser


def main(argv=None, started=None) -> int:
    """started: called once the command line is parsed, before a verb runs, unless the verb
    keeps a quiet exit on Ctrl-C until it takes the stop signals itself (``up``: its supervisor
    holds them from its first moment, so a Ctrl-C before that must not be an exception)."""
    args = build_parser().parse_args(argv)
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
