"""Hardware in the loop without hardware: seeded runs of `contour-net up config/system_dynamixel_emulated.yaml`.

Each run starts the whole emulated system as a user would (emulator, dynamixel_node,
contact_node, cpg_node, classifier_node; start-up included), waits for the classifier's
"recognised ..." line, sends SIGINT, and reads what the nodes said on their way out: the
driver's control period (p50/p99/max over the run, at 50 Hz and 1 Mbaud on the pty), its
torque-off, the contact periods sensed from current against the emulator's true contact
ticks, and every exit code. Objects alternate soccer ball / cube / tetrahedron.

    .venv/bin/python bench/hil_dynamixel.py [--runs 10] [--seed 100] [--timeout 240] [--busy N] [--json] [--pair]
                                            [-p NODE.NAME:=VALUE ...]

``--pair``: config/system_pair_dynamixel_emulated.yaml, a head of two antennae on four servos
(a contact_node and a cpg_node per antenna, one classifier fusing both).

Results: docs/BENCHMARKS.md ("Hardware in the loop").
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SYSTEMS = {False: ROOT / 'config' / 'system_dynamixel_emulated.yaml',
           True: ROOT / 'config' / 'system_pair_dynamixel_emulated.yaml'}
SHAPES = ('soccer_ball', 'cube', 'tetrahedron')
RECOGNISED = re.compile(r'\[classifier_node\]: recognised (\w+) \(confidence ([\d.]+)[^;]*; (?:early, )?at contact (\d+)')
PERIOD = re.compile(r'\[dynamixel_node\]: torque off on servos \[([\d, ]*)\].*period p50 ([\d.]+) ms, '
                    r'p99 ([\d.]+) ms, max ([\d.]+) ms')
# a process of one node, or a composed one: 'process head (classifier_node, left/contact_node, ...)'
STOPPED = re.compile(r'^\[supervisor\] (?:process \w+ \(([^)]*)\)|([\w/]+)) \(pid \d+\) stopped: code (-?\d+)')
TRUE_CONTACTS = re.compile(r'\[dynamixel_emulator\]: bus closed after (\d+) ticks, (\d+) writes, (\d+) contact ticks')
SENSED = re.compile(r'\[(?:[\w/]+/)?contact_node\]: stopped after (\d+) periods, (\d+) in contact')   # a head's: left/contact_node


def one_run(index: int, shape: str, seed: int, timeout: float, workdir: Path, pair: bool = False,
            params=()) -> dict:
    env = {**os.environ, 'ROS_DOMAIN_ID': str(100 + (os.getpid() + index) % 100), 'PYTHONUNBUFFERED': '1'}
    link = workdir / f'bus{index}'
    command = [sys.executable, '-m', 'contour_net', 'up', str(SYSTEMS[pair]),
               '-p', f'dynamixel_emulator.seed:={seed}', '-p', f'dynamixel_emulator.shape:={shape}',
               '-p', f'dynamixel_emulator.link:={link}', '-p', f'dynamixel_node.port:={link}',
               *(arg for param in params for arg in ('-p', param))]
    start = time.monotonic()
    proc = subprocess.Popen(command, cwd=workdir, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines, found = [], threading.Event()
    result = {'run': index, 'shape': shape, 'seed': seed}

    def read():
        for line in proc.stdout:
            lines.append(line.rstrip('\n'))
            match = RECOGNISED.search(line)
            if match and 'label' not in result:
                result.update(label=match.group(1), confidence=float(match.group(2)), contacts=int(match.group(3)),
                              decided_s=round(time.monotonic() - start, 1))
                found.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    deadline = time.monotonic() + timeout
    try:
        while not found.wait(0.5) and proc.poll() is None and time.monotonic() < deadline:
            pass
    finally:                                   # also on Ctrl-C of the bench: the system stops with it
        proc.send_signal(signal.SIGINT)
    try:
        result['exit_code'] = proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        result['exit_code'] = proc.wait()
    reader.join(timeout=5)
    codes = {}
    for line in lines:
        if (m := PERIOD.search(line)):
            result.update(torque_off=m.group(1), period_p50_ms=float(m.group(2)), period_p99_ms=float(m.group(3)),
                          period_max_ms=float(m.group(4)))
        if (m := STOPPED.search(line)):
            for node in (m.group(1).split(', ') if m.group(1) else [m.group(2)]):
                codes[node] = int(m.group(3))
        if (m := TRUE_CONTACTS.search(line)):
            result['true_contact_ticks'] = int(m.group(3))
        if (m := SENSED.search(line)):                      # a head: one contact_node per antenna
            result['sensed_contact_periods'] = result.get('sensed_contact_periods', 0) + int(m.group(2))
    result['node_codes'] = codes
    result['correct'] = result.get('label') == shape
    result['clean'] = result['exit_code'] == 0 and len(codes) == (7 if pair else 5) and not any(codes.values()) \
        and not any('Traceback' in line for line in lines)
    if not result['correct'] or not result['clean']:
        result['tail'] = lines[-25:]
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=10)
    parser.add_argument('--seed', type=int, default=100, help='scene seed of the first run (then +1 each)')
    parser.add_argument('--timeout', type=float, default=240.0, help='s to wait for a decision per run')
    parser.add_argument('--busy', type=int, default=0, help='CPU-hogging processes beside the runs')
    parser.add_argument('--json', action='store_true', help='print the results as one JSON object last')
    parser.add_argument('--pair', action='store_true', help='a head of two antennae on four servos')
    parser.add_argument('-p', '--param', action='append', metavar='NODE.NAME:=VALUE',
                        help='a parameter for the system, as contour-net up takes it (repeatable)')
    args = parser.parse_args()
    workdir = ROOT / 'out' / 'hil'
    workdir.mkdir(parents=True, exist_ok=True)
    hogs = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(args.busy)]
    print(f'# {platform.node()}, {os.cpu_count()} cores, Python {platform.python_version()}, '
          f'{args.busy} busy loops beside; {args.runs} runs of {SYSTEMS[args.pair].name}', flush=True)
    results = []
    try:
        for i in range(args.runs):
            shape = SHAPES[i % len(SHAPES)]
            r = one_run(i, shape, args.seed + i, args.timeout, workdir, args.pair, args.param or ())
            results.append(r)
            print(f'run {i + 1:2d}/{args.runs}: {shape:12s} seed {r["seed"]}: recognised {r.get("label", "-"):12s} '
                  f'({r.get("confidence", 0):.3f}) after {r.get("decided_s", float("nan")):5.1f} s; '
                  f'period p50 {r.get("period_p50_ms", float("nan")):.1f} p99 {r.get("period_p99_ms", float("nan")):.1f} '
                  f'max {r.get("period_max_ms", float("nan")):.1f} ms; torque off [{r.get("torque_off", "")}]; '
                  f'contact periods sensed {r.get("sensed_contact_periods", "-")}, true ticks '
                  f'{r.get("true_contact_ticks", "-")}; exit {r["exit_code"]}{"" if r["clean"] else " NOT CLEAN"}',
                  flush=True)
            for line in r.get('tail', []):
                print(f'    | {line}')
    finally:
        for hog in hogs:
            hog.kill()
    correct = sum(r['correct'] for r in results)
    p99 = [r['period_p99_ms'] for r in results if 'period_p99_ms' in r]
    summary = {'runs': len(results), 'correct': correct, 'clean': sum(r['clean'] for r in results),
               'worst_period_p99_ms': max(p99) if p99 else None}
    # over the runs that decided (a run that timed out has no time to count as 0)
    times = [r['decided_s'] for r in results if math.isfinite(r.get('decided_s', math.nan))]
    summary['decided'] = len(times)
    summary['mean_decided_s'] = round(sum(times) / len(times), 1) if times else None
    print(f'recognised {correct}/{len(results)} correctly; clean exits {summary["clean"]}/{len(results)}; '
          f'worst driver period p99 {summary["worst_period_p99_ms"]} ms; mean time to decide '
          f'{summary["mean_decided_s"]} s over the {summary["decided"]} runs that decided (start-up included)')
    if args.json:
        print(json.dumps({'summary': summary, 'runs': results}))
    return 0 if correct >= 0.9 * len(results) else 1


if __name__ == '__main__':
    raise SystemExit(main())
