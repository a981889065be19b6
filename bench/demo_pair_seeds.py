"""`contour-net demo --seed S` against `contour-net demo --pair --seed S` over seeds: the table of
docs/BENCHMARKS.md ("A head of two antennae on ROS") and issue 25's check (>= 9 of 10 correct,
the pair's median sim time to the decision <= 0.55x one antenna's).

Each demo is the whole system under the supervisor, as a user runs it; the sim time to the
decision is what the demo prints, read from its bag.

    .venv/bin/python bench/demo_pair_seeds.py [--seeds 0-9] [--coordination independent] [--shafts obstacles]
                                              [--out-dir out/seeds]
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DECISION = re.compile(r'recognised:\s+(\w+), confidence ([\d.]+) \((correct|WRONG)\)\n.*decided at contact (\d+) '
                      r'\((?:early, )?of \d+(?:, ([\d.]+) s of sim time)?\)')
TRUTH = re.compile(r'true object:\s+(\w+)')
PER_ANTENNA = re.compile(r'per antenna:\s+left (\d+), right (\d+)')


def demo(seed: int, out_dir: str, *extra: str) -> dict:
    proc = subprocess.run([sys.executable, '-m', 'contour_net', 'demo', '--seed', str(seed), '--out-dir', out_dir,
                           *extra], cwd=ROOT, capture_output=True, text=True, timeout=600)
    said, truth = DECISION.search(proc.stdout), TRUTH.search(proc.stdout)
    if proc.returncode != 0 or not said:
        return {'ok': False, 'why': f'exit {proc.returncode}: {(proc.stdout + proc.stderr)[-400:]}'}
    label, confidence, verdict, contact, seconds = said.groups()
    split = PER_ANTENNA.search(proc.stdout)
    return {'ok': True, 'object': truth.group(1), 'label': label, 'correct': verdict == 'correct',
            'contact': int(contact), 'seconds': float(seconds) if seconds else None,
            'split': f' ({split.group(1)} + {split.group(2)})' if split else ''}


def seeds_of(text: str) -> list:
    low, _, high = text.partition('-')
    return list(range(int(low), int(high or low) + 1))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', default='0-9', help='a range, e.g. 0-9')
    parser.add_argument('--coordination', default='independent', help='the pair\'s mode (demo --coordination)')
    parser.add_argument('--shafts', default='pass_through', help='the head\'s shafts (demo --shafts)')
    parser.add_argument('--out-dir', default=os.path.join('out', 'seeds'))
    args = parser.parse_args()
    rows, single_s, pair_s, right = [], [], [], {'single': 0, 'pair': 0}
    print('| seed | object | `demo` decided at | `demo --pair` decided at (left + right) | ratio |')
    print('|---|---|---|---|---|')
    for seed in seeds_of(args.seeds):
        one = demo(seed, args.out_dir)
        two = demo(seed, args.out_dir, '--pair', '--coordination', args.coordination, '--shafts', args.shafts)
        cells = []
        for name, run in (('single', one), ('pair', two)):
            if not run['ok']:
                cells.append(f'failed: {run["why"]!r}')
                continue
            right[name] += run['correct']
            when = f'{run["seconds"]:.1f} s' if run['seconds'] is not None else 'no time'
            cells.append(f'contact {run["contact"]}{run.get("split", "")}, {when} '
                         f'({"correct" if run["correct"] else "WRONG: " + run["label"]})')
        ratio = ''
        if one['ok'] and two['ok'] and one['seconds'] and two['seconds']:
            single_s.append(one['seconds'])
            pair_s.append(two['seconds'])
            ratio = f'{two["seconds"] / one["seconds"]:.2f}'
        obj = one.get('object') or two.get('object', '?')
        print(f'| {seed} | {obj} | {cells[0]} | {cells[1]} | {ratio} |', flush=True)
        rows.append((one, two))
    n = len(rows)
    print(f'\ncorrect: demo {right["single"]}/{n}, demo --pair {right["pair"]}/{n}')
    if single_s:
        print(f'median sim time to the decision: pair {np.median(pair_s):.1f} s, one antenna {np.median(single_s):.1f} s: '
              f'{np.median(pair_s) / np.median(single_s):.2f}x (over the {len(single_s)} seeds both timed)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
