"""Where a cross-process lock-step step's time goes (issue 22, item 6), measured in one run.

A lock-step step is a round trip: sim_node publishes frame k (joint_states, contact,
contact_point), cpg_node answers with the command for frame k, sim_node steps the world and
publishes frame k + 1. This bench takes the step apart:

  serialisation - rclpy's serialize/deserialize of the step's messages, in a tight loop;
  transport floor - a JointState ping-pong with a relay that does nothing but echo (the
                    same QoS and executor as the nodes), in this process and in another:
                    DDS, the executor's wake-ups and the rclpy layers, with no work of ours;
  callbacks     - the time inside each node's callbacks during a real 3-process lock-step
                  run (the nodes' own processes, each timing its callbacks with perf_counter,
                  CONTOUR_NET_CALLBACK_TIMES names the file they write at exit);
  the step      - that run's wall time per step.

    .venv/bin/python bench/profile_lockstep.py [--steps 3000] [--pings 3000]

Results: docs/BENCHMARKS.md ("Where a lock-step step's time goes").
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import rclpy  # noqa: E402
from geometry_msgs.msg import PointStamped  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from contour_net.nodes.node_shell import CONTROL_QOS, contact_message, node_executor_class, run  # noqa: E402
from contour_net.nodes.testing import RosHarness  # noqa: E402

sys.path.insert(0, os.path.join(ROOT, 'bench'))
from bench_lockstep import processes  # noqa: E402


class Relay(Node):
    """Echoes every JointState on ``ping`` to ``pong``: the transport with no work."""

    NODE_NAME = 'relay'

    def __init__(self, **node_options):
        super().__init__(self.NODE_NAME, **node_options)
        self.pub = self.create_publisher(JointState, 'pong', CONTROL_QOS)
        self.create_subscription(JointState, 'ping', self.pub.publish, CONTROL_QOS)


def per_call_us(fn, count=20000) -> float:
    t0 = time.perf_counter()
    for _ in range(count):
        fn()
    return (time.perf_counter() - t0) / count * 1e6


def serialisation() -> list[tuple[str, float]]:
    frame = JointState(name=['alpha', 'beta'], position=[0.1, 0.2], velocity=[0.3, 0.4], effort=[0.0, 0.0])
    point = PointStamped()
    rows = []
    for name, msg in (('JointState (2 joints)', frame), ('PointStamped', point), ('Range (the contact)', contact_message(True))):
        raw = serialize_message(msg)
        rows.append((f'serialize {name}', per_call_us(lambda: serialize_message(msg))))
        rows.append((f'deserialize {name}', per_call_us(lambda: deserialize_message(raw, type(msg)))))
    return rows


def transport_floor(pings: int, in_process: bool) -> dict:
    """Round trips of a JointState to a relay: in another process (what lock-step pays), or
    in this one (the same rclpy and DDS layers, no process wake-up)."""
    domain = str(150 + os.getpid() % 80)
    env = {**os.environ, 'ROS_DOMAIN_ID': domain, 'PYTHONPATH': ROOT}
    harness = RosHarness(node_executor_class(), domain_id=int(domain))
    if in_process:
        relay = None
        harness.add_node(Relay(context=harness.context))
    else:
        relay = subprocess.Popen([sys.executable, os.path.abspath(__file__), '--relay'], env=env, cwd=ROOT)
    try:
        node = harness.add_node(Node('pinger', context=harness.context))
        got = []
        node.create_subscription(JointState, 'pong', got.append, CONTROL_QOS)
        pub = node.create_publisher(JointState, 'ping', CONTROL_QOS)
        if not harness.spin_until(lambda: pub.get_subscription_count() > 0
                                  and node.count_publishers('pong') > 0, timeout=30):
            raise SystemExit('the relay never matched')
        msg = JointState(name=['alpha', 'beta'], velocity=[0.0, 0.0])
        times = []
        for _ in range(pings + 100):                    # the first 100 warm up
            want = len(got) + 1
            t0 = time.perf_counter()
            pub.publish(msg)
            if not harness.spin_until(lambda: len(got) >= want, timeout=10):
                raise SystemExit('a ping was lost')
            times.append(time.perf_counter() - t0)
        times = sorted(times[100:])
        return {'p50_us': 1e6 * times[len(times) // 2], 'mean_us': 1e6 * sum(times) / len(times),
                'p99_us': 1e6 * times[int(0.99 * len(times))]}
    finally:
        if relay is not None:
            relay.send_signal(signal.SIGINT)
            relay.wait(timeout=15)
        harness.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=3000)
    parser.add_argument('--pings', type=int, default=3000)
    parser.add_argument('--seed', type=int, default=3)
    parser.add_argument('--relay', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.relay:
        raise SystemExit(run(Relay))
    print(f'# {time.strftime("%Y-%m-%d")} {platform.node()} {platform.machine()}, {os.cpu_count()} cores, '
          f'Python {platform.python_version()}; executor {node_executor_class().__name__}')
    for name, us in serialisation():
        print(f'{name:34s} {us:7.1f} us')
    for where, in_process in (('relay in this process', True), ('relay in another process', False)):
        floor = transport_floor(args.pings, in_process)
        print(f'round trip, {where:24s}: p50 {floor["p50_us"]:4.0f} us  mean {floor["mean_us"]:4.0f} us  '
              f'p99 {floor["p99_us"]:4.0f} us  -> at most {1e6 / floor["mean_us"]:5.0f} round trips/s '
              f'= {0.02e6 / floor["mean_us"]:4.1f}x real time')
    with tempfile.TemporaryDirectory() as tmp:
        os.environ['CONTOUR_NET_CALLBACK_TIMES'] = os.path.join(tmp, 'callbacks')
        rate = processes(args.steps, args.seed)
        per_step = 1e6 / rate
        print(f'lock-step as 3 processes: {rate:.0f} steps/s = {rate * 0.02:.1f}x real time, {per_step:.0f} us a step')
        for file in sorted(os.listdir(tmp)):
            with open(os.path.join(tmp, file)) as f:
                for name, (count, total) in sorted(json.load(f).items()):
                    print(f'  {file[len("callbacks."):]:>16s} {name:22s} {count:6d} calls  '
                          f'{1e6 * total / max(count, 1):7.1f} us a call  {1e6 * total / args.steps:7.1f} us a step')


if __name__ == '__main__':
    main()
