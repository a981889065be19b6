"""The robustness sweep of figure 3B end to end, this tree against an earlier commit, one run.

Both are `contour-net robustness --json` (20 levels x 100 trials, 100 000-step budget) as a user
runs it, each a fresh process, start-up included; the earlier commit runs from a git worktree
made for the purpose. Prints every wall, the ratio of the best of each (a shared machine's
noise only ever adds time), and whether the success rates and median steps are the same.

    .venv/bin/python bench/bench_robustness.py [--baseline 15d330b] [--trials 100] [--workers 2] [--rounds 1]

Results: docs/BENCHMARKS.md ("Robustness sweep end to end").
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def sweep(tree: str, trials: int, extra) -> tuple[float, dict]:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, '-m', 'contour_net', 'robustness', '--trials', str(trials), '--json',
                           '--no-progress', *extra], cwd=tree, capture_output=True, text=True, check=True,
                          env={**os.environ, 'PYTHONPATH': tree})
    return time.perf_counter() - t0, json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--baseline', default='15d330b', help='the commit to compare against')
    parser.add_argument('--trials', type=int, default=100)
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--rounds', type=int, default=1, help='alternate the two this many times; the best of each counts')
    args = parser.parse_args()
    print(f'# {time.strftime("%Y-%m-%d")} {platform.node()} {platform.machine()}, {os.cpu_count()} cores, '
          f'Python {platform.python_version()}; {args.trials} trials x 20 levels, budget 100 000 steps')
    with tempfile.TemporaryDirectory() as tmp:
        old_tree = os.path.join(tmp, 'baseline')
        subprocess.run(['git', 'worktree', 'add', '--detach', old_tree, args.baseline], cwd=ROOT, check=True,
                       capture_output=True)
        try:
            new_walls, old_walls = [], []
            for _round in range(args.rounds):         # alternated, so both see the machine's moods alike
                new_wall, new = sweep(ROOT, args.trials, ['--workers', str(args.workers)])
                print(f'this tree ({args.workers} workers): {new_wall:7.1f} s', flush=True)
                old_wall, old = sweep(old_tree, args.trials, [])
                print(f'{args.baseline} (as it ran then): {old_wall:7.1f} s', flush=True)
                new_walls.append(new_wall)
                old_walls.append(old_wall)
        finally:
            subprocess.run(['git', 'worktree', 'remove', '--force', old_tree], cwd=ROOT, capture_output=True)
    same = (new['success_rate'] == old['success_rate']
            and new['median_steps_to_success'] == old['median_steps_to_success'])
    print(f'ratio of the best of {args.rounds}: {min(old_walls) / min(new_walls):.2f}x faster '
          f'({min(new_walls):.1f} s against {min(old_walls):.1f} s); success rates and median steps '
          f'{"identical" if same else "DIFFER"}')
    print('success %: ' + ' '.join(f'{100 * r:.0f}' for r in new['success_rate']))
    return 0 if same else 1


if __name__ == '__main__':
    raise SystemExit(main())
