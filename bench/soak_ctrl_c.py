"""Ctrl-C soak: `contour-net up config/system_3d.yaml`, SIGINT at a random moment, many times.

Each cycle starts the supervisor as a terminal user would, sends SIGINT at a moment drawn
uniformly from the first --window seconds (so it lands in Python's start-up, in the imports,
in a node's construction, in discovery, while tracing or just after the decision) or, every
--after-up-every'th cycle, in the first --up-window seconds after the last node is up (how long
the start takes depends on the machine's load, so this phase is reached by its event), and checks
what a user must see: exit 0, every node "stopped: code 0" or never started, no traceback
anywhere in the output, and every bag the recorder started finished (read back with mcap's
own reader). --busy N runs N CPU-hogging processes beside it for the whole soak.

    .venv/bin/python bench/soak_ctrl_c.py [--cycles 100] [--window 15] [--after-up-every 0] [--up-window 3]
                                          [--busy 2] [--seed 1] [--png F]

test/test_soak.py runs the short form (6 cycles) in `make test`.
"""
from __future__ import annotations

import argparse
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SYSTEM = ROOT / 'config' / 'system_3d.yaml'
STOPPED = re.compile(r'^\[supervisor\] (\w+) \(pid \d+\) (stopped|stopped before it came up|exited with): (.*)$')
STARTED = re.compile(r'^\[supervisor\] started (\w+) ')
UP = re.compile(r'^\[supervisor\] (\w+) is up ')


@dataclass
class Cycle:
    """One start and Ctrl-C, and what came of it."""
    index: int
    sigint_at: float                 # s after the supervisor was started (after_up: after the last node was up)
    after_up: bool = False
    sent_s: float | None = None      # s after the supervisor was started, whichever the phase
    exit_code: int | None = None
    stop_s: float | None = None      # SIGINT to the supervisor's exit
    started: list = field(default_factory=list)
    up: list = field(default_factory=list)
    endings: dict = field(default_factory=dict)    # node -> "code 0", "signal SIGKILL", ...
    problems: list = field(default_factory=list)
    output: str = ''

    @property
    def clean(self) -> bool:
        return not self.problems


def _bag_problems(workdir: Path) -> list:
    """Every bag folder the recorder made must be finished: metadata.yaml and readable summaries."""
    from mcap.reader import make_reader
    problems = []
    for folder in sorted(workdir.glob('rosbag2_*')):
        if not (folder / 'metadata.yaml').is_file():
            problems.append(f'{folder.name}: no metadata.yaml (bag not finished)')
        for file in sorted(folder.glob('*.mcap')):
            try:
                with open(file, 'rb') as stream:
                    if make_reader(stream).get_summary() is None:
                        problems.append(f'{file.name}: no summary (file not finished)')
            except Exception as exc:       # any reader failure is the finding, named
                problems.append(f'{file.name}: unreadable: {exc}')
    return problems


def _node_count() -> int:
    from contour_net.system.system_file import load_system
    return len(load_system(SYSTEM).nodes)


def run_cycle(index: int, sigint_at: float, domain_id: int, workdir: Path, timeout: float = 90.0,
              after_up: bool = False, up_timeout: float = 120.0) -> Cycle:
    cycle = Cycle(index, sigint_at, after_up=after_up)
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain_id), 'PYTHONUNBUFFERED': '1'}
    lines = []
    all_up = threading.Event()
    nodes = _node_count()

    def read():
        up = 0
        for line in proc.stdout:
            lines.append(line)
            up += bool(UP.match(line))
            if up == nodes:
                all_up.set()
        all_up.set()                            # the supervisor ended: nothing more to wait for

    launched = started = time.monotonic()
    proc = subprocess.Popen([sys.executable, '-m', 'contour_net', 'up', str(SYSTEM)], cwd=workdir, env=env,
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, errors='replace')
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    if after_up:
        if not all_up.wait(timeout=up_timeout):
            cycle.problems.append(f'the system was not up within {up_timeout:g} s')
        started = time.monotonic()
    # The stimulus is the moment itself, so this waits on the clock (not on an event) by design.
    remaining = sigint_at - (time.monotonic() - started)
    if remaining > 0 and proc.poll() is None:
        try:
            proc.wait(timeout=remaining)
        except subprocess.TimeoutExpired:
            pass
    sent = time.monotonic()
    cycle.sent_s = sent - launched
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    else:
        cycle.problems.append(f'the supervisor had exited before the SIGINT (code {proc.returncode})')
    try:
        cycle.exit_code = proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGUSR1)        # the supervisor prints every thread's stack (faulthandler)
        try:
            proc.wait(timeout=3.0)
        except subprocess.TimeoutExpired:
            pass
        proc.kill()
        cycle.exit_code = proc.wait()
        cycle.problems.append(f'the supervisor did not exit within {timeout:g} s of the SIGINT')
    cycle.stop_s = time.monotonic() - sent
    reader.join(timeout=10)
    cycle.output = ''.join(lines)
    for line in cycle.output.splitlines():
        if match := STARTED.match(line):
            cycle.started.append(match.group(1))
        elif match := UP.match(line):
            cycle.up.append(match.group(1))
        elif match := STOPPED.match(line):
            cycle.endings[match.group(1)] = f'{match.group(2)}: {match.group(3)}'
    if cycle.exit_code != 0:
        cycle.problems.append(f'exit code {cycle.exit_code}')
    if 'Traceback' in cycle.output:
        cycle.problems.append('a traceback in the output')
    for name in cycle.started:
        ending = cycle.endings.get(name)
        if ending != 'stopped: code 0':
            cycle.problems.append(f'{name}: {ending or "no stop reported"}')
    cycle.problems += _bag_problems(workdir)
    return cycle


class BusyLoops:
    """N processes that keep a core each busy (the CI machine is loaded like this)."""

    def __init__(self, count: int):
        self.procs = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(count)]

    def __enter__(self):
        return self

    def __exit__(self, *_exc):
        for proc in self.procs:
            proc.kill()
            proc.wait()


def soak(cycles: int, window: float, seed: int, domain_base: int = 101, progress=None,
         after_up_every: int = 0, up_window: float = 3.0) -> list:
    """``cycles`` cycles, SIGINT moments uniform in [0, window) s from the start or, every
    ``after_up_every``'th cycle (0: never), in [0, up_window) s after every node is up; each cycle
    in an empty folder."""
    import numpy as np
    rng = np.random.default_rng(seed)
    results = []
    for index in range(cycles):
        after_up = after_up_every > 0 and index % after_up_every == after_up_every - 1
        moment = float(rng.uniform(0.0, up_window if after_up else window))
        workdir = Path(tempfile.mkdtemp(prefix='soak_'))
        try:
            cycle = run_cycle(index, moment, domain_base + index % 100, workdir, after_up=after_up)
        finally:
            shutil.rmtree(workdir, ignore_errors=True)
        results.append(cycle)
        if progress is not None:
            progress(cycle)
    return results


def plot(results: list, path: Path, title: str) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.2))
    order = ['recorder', 'classifier_node', 'cpg_node', 'sim_node']
    for clean, colour, label in ((True, 'tab:green', 'clean stop'), (False, 'tab:red', 'problem')):
        chosen = [c for c in results if c.clean == clean]
        if chosen:
            ax.scatter([c.sent_s for c in chosen], [c.stop_s for c in chosen], c=colour, s=22, label=label,
                       edgecolors='none')
    for c in results:
        ax.annotate(str(sum(name in c.up for name in order)), (c.sent_s, c.stop_s), fontsize=6,
                    xytext=(2, 2), textcoords='offset points', color='0.35')
    ax.set_xlabel('SIGINT sent at (s after `contour-net up` started)')
    ax.set_ylabel('SIGINT to supervisor exit (s)')
    ax.set_title(title, fontsize=9)
    ax.legend(loc='upper right', fontsize=8)
    ax.grid(alpha=0.3)
    fig.text(0.01, 0.01, 'small numbers: nodes up (of 4) when the SIGINT came', fontsize=7, color='0.35')
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--cycles', type=int, default=100)
    parser.add_argument('--window', type=float, default=15.0, help='SIGINT within the first S seconds')
    parser.add_argument('--after-up-every', type=int, default=0,
                        help="every N'th cycle sends SIGINT after the whole system is up (0: never)")
    parser.add_argument('--up-window', type=float, default=3.0, help='... within S seconds of the last node up')
    parser.add_argument('--busy', type=int, default=2, help='CPU-hogging processes beside the soak')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--png', default=str(ROOT / 'docs' / 'figures' / 'soak_ctrl_c.png'))
    args = parser.parse_args()
    print(f'{args.cycles} cycles of contour-net up {SYSTEM.relative_to(ROOT)} + SIGINT in [0, {args.window:g}) s, '
          f'{args.busy} busy loops; {platform.processor() or platform.machine()}, {os.cpu_count()} cores, '
          f'{time.strftime("%Y-%m-%d")}', flush=True)

    def progress(cycle):
        state = 'ok' if cycle.clean else 'PROBLEM: ' + '; '.join(cycle.problems)
        moment = f'{cycle.sigint_at:5.2f} s after all up' if cycle.after_up else f'{cycle.sigint_at:5.2f} s'
        print(f'[{cycle.index + 1:3d}/{args.cycles}] SIGINT at {moment}, up: '
              f'{",".join(cycle.up) or "-"}; exit {cycle.exit_code} after {cycle.stop_s:.2f} s: {state}', flush=True)
        if not cycle.clean:
            print(cycle.output[-4000:], flush=True)

    t0 = time.monotonic()
    with BusyLoops(args.busy):
        results = soak(args.cycles, args.window, args.seed, progress=progress,
                       after_up_every=args.after_up_every, up_window=args.up_window)
    clean = sum(c.clean for c in results)
    stops = sorted(c.stop_s for c in results)
    print(f'{clean} of {len(results)} cycles clean; stop time median {stops[len(stops) // 2]:.2f} s, '
          f'max {stops[-1]:.2f} s; {time.monotonic() - t0:.0f} s in all')
    by_phase = {}
    for c in results:
        key = len(c.up)
        by_phase.setdefault(key, [0, 0])
        by_phase[key][0] += 1
        by_phase[key][1] += c.clean
    for key in sorted(by_phase):
        total, ok = by_phase[key]
        print(f'  SIGINT with {key} of 4 nodes up: {ok} of {total} clean')
    plot(results, Path(args.png), f'Ctrl-C soak: {clean} of {len(results)} clean, {args.busy} busy loops, '
         f'{time.strftime("%Y-%m-%d")}')
    print(f'figure: {args.png}')
    return 0 if clean == len(results) else 1


if __name__ == '__main__':
    raise SystemExit(main())
