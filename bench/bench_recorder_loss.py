"""What the recorder keeps at high rates, and whether it says what it lost.

Three publisher processes, each sending std_msgs/UInt32 0, 1, 2, ... on a topic of its own
(reliable, depth 10, as rclpy's default) at --rate messages per second for --seconds, while
`contour-net bag record --all` records. The bag is then read with the mcap library's own reader
(not contour_net.bag), and the missing numbers of each topic are counted; beside them, what the
recorder wrote in metadata.yaml (``contour_net_recording``) as received, written and lost.

    .venv/bin/python bench/bench_recorder_loss.py [--rate 20000] [--seconds 10]
"""
from __future__ import annotations

import argparse
import os
import platform
import signal
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

PUBLISHER = r'''
import sys, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import UInt32
topic, rate, seconds = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
rclpy.init()
node = rclpy.create_node('counter_' + topic.strip('/').replace('/', '_'))
pub = node.create_publisher(UInt32, topic, 10)
deadline = time.monotonic() + 20
while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
    time.sleep(0.01)
print('matched', flush=True)
sys.stdin.readline()                          # go
start, sent, msg = time.monotonic(), 0, UInt32()
total = int(rate * seconds)
while sent < total:
    due = min(total, int((time.monotonic() - start) * rate) + 1)
    while sent < due:
        msg.data = sent
        pub.publish(msg)
        sent += 1
    time.sleep(0.0005)
time.sleep(1.0)                                # let the last ones be acknowledged
print(f'sent {sent} in {time.monotonic() - start:.2f} s', flush=True)
node.destroy_node()
rclpy.shutdown()
'''


def missing_in_bag(bag: Path, topics) -> dict:
    """Per topic: how many of 0 .. max were never written, read with mcap's reader."""
    from mcap.reader import make_reader
    seen = {t: set() for t in topics}
    for file in sorted(bag.glob('*.mcap')):
        with open(file, 'rb') as handle:
            for _, channel, message in make_reader(handle).iter_messages(log_time_order=False):
                if channel.topic in seen:
                    seen[channel.topic].add(struct.unpack_from('<I', message.data, 4)[0])
    return {t: {'in_bag': len(s), 'missing': (max(s) + 1 - len(s)) if s else 0} for t, s in seen.items()}


def run(rate: float, seconds: float, workdir: Path) -> list:
    domain = str(1 + (os.getpid() + 37) % 100)
    env = {**os.environ, 'ROS_DOMAIN_ID': domain, 'PYTHONPATH': ROOT}
    topics = [f'/count_{i}' for i in range(3)]
    bag = workdir / f'bag_{int(rate)}'
    recorder = subprocess.Popen([sys.executable, '-m', 'contour_net.bag', 'record', '-o', str(bag), '--all'],
                                env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    publishers = [subprocess.Popen([sys.executable, '-c', PUBLISHER, t, str(rate / 3), str(seconds)], env=env,
                                   stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True) for t in topics]
    for p in publishers:
        assert p.stdout.readline().strip() == 'matched'
    for p in publishers:
        p.stdin.write('\n')
        p.stdin.flush()
    sent = [p.stdout.readline().strip() for p in publishers]
    for p in publishers:
        p.wait(timeout=30)
    recorder.send_signal(signal.SIGINT)
    said = recorder.communicate(timeout=60)[0]
    counts = yaml.safe_load((bag / 'metadata.yaml').read_text()).get('contour_net_recording', {}).get('topics', {})
    found = missing_in_bag(bag, topics)
    rows = []
    for t in topics:
        rows.append((t, int(rate / 3 * seconds), found[t]['in_bag'], found[t]['missing'], counts.get(t, {})))
    return rows, sent, said.strip().splitlines()[-1:]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, nargs='+', default=[20000.0])
    parser.add_argument('--seconds', type=float, default=10.0)
    args = parser.parse_args()
    print(f'# {time.strftime("%Y-%m-%d")} {platform.machine()}, {os.cpu_count()} cores, Python '
          f'{platform.python_version()}; 3 publishers, {args.seconds:g} s')
    with tempfile.TemporaryDirectory() as tmp:
        for rate in args.rate:
            rows, sent, said = run(rate, args.seconds, Path(tmp))
            total = sum(r[1] for r in rows)
            kept = sum(r[2] for r in rows)
            print(f'{rate:8.0f} msg/s: {kept} of {total} in the bag ({100 * kept / total:.1f} %); publishers: '
                  f'{"; ".join(sent)}')
            for topic, expected, in_bag, missing, counts in rows:
                print(f'  {topic}: sent {expected}, in the bag {in_bag}, missing by the bag {missing}; '
                      f'recorder says {counts or "nothing"}')
            print(f'  recorder: {said[0] if said else ""}')


if __name__ == '__main__':
    main()
