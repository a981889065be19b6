"""What every verb's parser shares: argument types that refuse with the reason, the options
most verbs take, and how a verb prints (its lines, then with --json one JSON object)."""
from __future__ import annotations

import argparse
import dataclasses
import json


def bounded(kind, low=None, high=None, low_open: bool = False, high_open: bool = False):
    """An argparse type: the text as ``kind``, refused outside its bounds with the bound named."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'expected {"an integer" if kind is int else "a number"}, '
                                             f'got {text!r}') from None
        too_low = low is not None and (value <= low if low_open else not value >= low)
        too_high = high is not None and (value >= high if high_open else not value <= high)
        if too_low or too_high:
            if high is None:
                raise argparse.ArgumentTypeError(f'must be {">" if low_open else ">="} {low:g}, got {value:g}')
            ends = ('(' if low_open else '[', ')' if high_open else ']')
            raise argparse.ArgumentTypeError(f'must be in {ends[0]}{low:g}, {high:g}{ends[1]}, got {value:g}')
        return value
    return parse


positive_int = bounded(int, 1)
scale = bounded(float, 0.0, 1e3, low_open=True, high_open=True)
non_negative_int = bounded(int, 0)
non_negative_seconds = bounded(float, 0.0)


def contact_counts(text: str) -> tuple:
    """``5:35:5`` (start:stop:step, stop included) or ``10,20,35``: contact counts, each >= 1."""
    try:
        if ':' in text:
            start, stop, step = (int(v) for v in text.split(':'))
            if step < 1 or start > stop:
                raise argparse.ArgumentTypeError(f'start:stop:step needs start <= stop and step >= 1, got {text!r}')
            counts = list(range(start, stop + 1, step))
        else:
            counts = [int(v) for v in text.split(',')]
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected start:stop:step or a list of contact counts, got {text!r}') from None
    if not counts or min(counts) < 1:
        raise argparse.ArgumentTypeError(f'contact counts must be >= 1, got {text!r}')
    return tuple(counts)


def components(text: str) -> tuple:
    """Contact components as ``0,1,2`` (xdot, ydot, size or distance), distinct."""
    try:
        chosen = tuple(int(v) for v in text.split(','))
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a comma-separated list of 0, 1, 2; got {text!r}') from None
    if not chosen or any(c not in (0, 1, 2) for c in chosen) or len(set(chosen)) != len(chosen):
        raise argparse.ArgumentTypeError(f'components must be distinct values of 0, 1, 2; got {text!r}')
    return chosen


def add_model_options(p) -> None:
    """The controller's options: its params file and the two behaviours beyond Table 1's defaults."""
    p.add_argument('--params-file', metavar='YAML',
                   help='ROS params file with a cpg_node section (default: config/contour_net_<dims>d.yaml)')
    p.add_argument('--normal-phase', action='store_true',
                   help='leave each contact along the surface normal (paper section 3.2)')
    p.add_argument('--recover', action='store_true',
                   help='beyond the paper: search_recovery, stride along the surface and turn the sampling '
                        'circle about the last contact when the surface is lost (docs/MODEL.md)')
    add_json_option(p)


def add_json_option(p) -> None:
    p.add_argument('--json', action='store_true', help='print one JSON object as the last line')


def add_place_options(p) -> None:
    p.add_argument('--workers', type=positive_int, default=2, help='local processes (default 2: both cores)')
    p.add_argument('--scheduler', metavar='ADDRESS',
                   help='run the tasks on the Dask cluster whose scheduler is at ADDRESS (e.g. tcp://10.0.0.5:8786, '
                        'as `dask scheduler` prints it) instead of --workers local processes; same results')


def model_params(args):
    """The controller's parameters the options chose."""
    from contour_net.model.params import ContourNetParams, default_params
    params = ContourNetParams.from_file(args.params_file) if args.params_file else default_params(args.dims)
    if getattr(args, 'normal_phase', False):
        params = dataclasses.replace(params, normal_phase=True)
    if getattr(args, 'recover', False):
        params = dataclasses.replace(params, search_recovery=True)
    return params


def place(args):
    """Where the verb's independent tasks run: --workers local processes, or --scheduler's Dask cluster."""
    from contour_net.experiments.parallel import compute_on
    return compute_on(workers=args.workers, scheduler=args.scheduler)


def emit(args, summary: dict, lines) -> None:
    for line in lines:
        print(line)
    if args.json:
        print(json.dumps(summary, sort_keys=True))


class NamesFrom:
    """A list of names (argparse ``choices``, with a ``metavar``: argparse would read the list to
    check it) read from a module only when it is looked at: a choice given or the help printed. The recognition modules load scikit-learn, which would
    otherwise cost every command (``up``, ``demo``) a second before it starts."""

    def __init__(self, module: str, name: str):
        self.module, self.name = module, name

    def _names(self) -> tuple:
        import importlib
        return tuple(getattr(importlib.import_module(self.module), self.name))

    def __contains__(self, value) -> bool:
        return value in self._names()

    def __iter__(self):
        return iter(self._names())

    def __len__(self) -> int:
        return len(self._names())

    def __getitem__(self, index):
        return self._names()[index]

    def __str__(self) -> str:            # argparse's %(choices)s in a help text
        return ', '.join(self._names())
