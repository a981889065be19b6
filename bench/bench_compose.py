"""The demo's system composed in one process against a process a node, side by side in one run.

Each round runs ``contour-net up config/system_3d.yaml`` twice, as processes and with
``--compose`` (in alternating order), on one scene for --steps lock-stepped steps, and reads the
supervisor's log of the run (each line with the wall time the supervisor read it):

  start-up   from the command to sim_node's "stepping from frame 0" (every listener matched);
  lock-step  --steps steps from that line to "max_steps ... reached", as steps per second and as
             a multiple of real time (dt 0.02 s: 50 steps/s).

The command as a user runs it: the system file's ``domain_id: own`` leases a domain of its own
(no look for another system's nodes). --shared runs it on a domain given by ROS_DOMAIN_ID whose
discovery reaches the LAN, as a user who set that variable does: the supervisor then looks for
another system's nodes for 3.5 s before it starts any.

    .venv/bin/python bench/bench_compose.py [--rounds 3] [--steps 3000] [--shared]
"""
from __future__ import annotations

import argparse
import os
import platform
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from contour_net.system.ros_domain import DomainLease  # noqa: E402


def run_once(compose: bool, steps: int, seed: int, shared: bool, workdir: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')}
    env['PYTHONUNBUFFERED'] = '1'
    with DomainLease() as lease:
        if shared:
            env['ROS_DOMAIN_ID'] = str(lease.domain_id)      # kept apart from other runs all the same
        command = [sys.executable, '-m', 'contour_net', 'up', str(ROOT / 'config/system_3d.yaml'),
                   '-p', f'sim_node.max_steps:={steps}', '-p', f'sim_node.seed:={seed}', '-p', 'sim_node.shape:=cube',
                   *(['--compose'] if compose else [])]
        t0 = time.time()
        proc = subprocess.Popen(command, cwd=workdir, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True)
        out = []
        for line in proc.stdout:
            out.append(line)
            if 'max_steps' in line and 'reached' in line:
                break
        proc.send_signal(signal.SIGINT)
        out += proc.stdout.readlines()
        proc.wait(timeout=60)
    logs = re.search(r'logs in (\S+)', ''.join(out))
    assert logs and proc.returncode == 0, ''.join(out)[-3000:]
    stamps = {}
    for path in (workdir / logs.group(1)).glob('*.log'):
        for line in path.read_text().splitlines():
            wall, _, text = line.partition(' ')
            if 'stepping from frame 0' in text:
                stamps['first'] = float(wall)
            elif 'max_steps' in text and 'reached' in text:
                stamps['last'] = float(wall)
    lockstep = steps / (stamps['last'] - stamps['first'])
    return {'startup_s': stamps['first'] - t0, 'steps_per_s': lockstep}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--steps', type=int, default=3000)
    parser.add_argument('--seed', type=int, default=3)
    parser.add_argument('--shared', action='store_true', help='on ROS_DOMAIN_ID, discovery on the LAN: the 3.5 s look')
    args = parser.parse_args()
    print(f'{platform.node()}: {os.cpu_count()} cores, {platform.python_version()}; {args.rounds} rounds of '
          f'{args.steps} steps, seed {args.seed}{", shared domain (the look)" if args.shared else ", a domain of its own"}', flush=True)
    results = {False: [], True: []}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.rounds):
            for compose in ((False, True) if k % 2 == 0 else (True, False)):
                r = run_once(compose, args.steps, args.seed, args.shared, Path(tmp))
                results[compose].append(r)
                print(f'  round {k + 1} {"composed " if compose else "processes"}: start-up {r["startup_s"]:.2f} s, '
                      f'{r["steps_per_s"]:.0f} steps/s ({r["steps_per_s"] / 50:.1f}x real time)', flush=True)
    med = {c: {key: statistics.median(r[key] for r in results[c]) for key in ('startup_s', 'steps_per_s')}
           for c in results}
    print(f'{"":12}{"start-up":>10}{"steps/s":>10}{"x real time":>13}')
    for c, name in ((False, 'processes'), (True, 'composed')):
        print(f'{name:12}{med[c]["startup_s"]:>9.2f}s{med[c]["steps_per_s"]:>10.0f}{med[c]["steps_per_s"] / 50:>13.1f}')
    print(f'composed / processes: lock-step {med[True]["steps_per_s"] / med[False]["steps_per_s"]:.2f}x faster, '
          f'start-up {med[False]["startup_s"] / med[True]["startup_s"]:.2f}x shorter')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
