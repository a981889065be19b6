"""Contact-to-command latency of cpg_node across processes, against a bare echo node, one run.

Both run as processes of their own (cpg_node in namespace /cpg, the echo node in /echo); this
process sends a contact (sensor_msgs/Range) to one of them at --rate Hz, alternating, and times
each until its JointState command comes back (a round trip through both processes, the
same for both). Interleaving puts the machine's noise on both alike; the ratio cpg/echo
says what the Contour-Net step costs on top of rclpy itself.

    .venv/bin/python bench/bench_ros_latency.py [--rate 50] [--samples 1000]
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import rclpy  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState, Range  # noqa: E402

from contour_net.nodes.node_shell import CONTROL_QOS, contact_message  # noqa: E402
from latency_report import print_latencies, time_interleaved  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=50.0)
    parser.add_argument('--samples', type=int, default=1000, help='per node')
    args = parser.parse_args()
    domain = str(150 + os.getpid() % 80)
    env = {**os.environ, 'ROS_DOMAIN_ID': domain, 'PYTHONPATH': ROOT}
    os.environ['ROS_DOMAIN_ID'] = domain
    procs = [
        subprocess.Popen([sys.executable, '-m', 'contour_net.nodes.cpg_node', '--ros-args', '-r', '__ns:=/cpg',
                          '-p', 'contact_timeout:=30.0'], env=env, stderr=subprocess.DEVNULL),
        subprocess.Popen([sys.executable, os.path.join(ROOT, 'bench', 'echo_node.py'), '--ros-args',
                          '-r', '__ns:=/echo'], env=env, stderr=subprocess.DEVNULL),
    ]
    rclpy.init()
    node = Node('latency_probe')
    sent = {}
    latency = {'cpg': [], 'echo': []}
    pubs = {}

    def receiver(name):
        def on_command(_msg):
            t = time.perf_counter()
            if name in sent:
                latency[name].append(t - sent.pop(name))
        return on_command

    for name in latency:
        pubs[name] = node.create_publisher(Range, f'/{name}/antenna/contact', CONTROL_QOS)
        node.create_subscription(JointState, f'/{name}/antenna/joint_commands', receiver(name), CONTROL_QOS)
    try:
        deadline = time.monotonic() + 30
        while any(p.get_subscription_count() == 0 for p in pubs.values()) or \
                node.count_publishers('/cpg/antenna/joint_commands') == 0 or \
                node.count_publishers('/echo/antenna/joint_commands') == 0:
            rclpy.spin_once(node, timeout_sec=0.1)
            if time.monotonic() > deadline:
                raise SystemExit('nodes did not come up within 30 s')
        for name in latency:                   # warm-up: discovery of the return path
            for _ in range(20):
                sent[name] = time.perf_counter()
                pubs[name].publish(contact_message(False))
                t_end = time.monotonic() + 1.0
                while name in sent and time.monotonic() < t_end:
                    rclpy.spin_once(node, timeout_sec=0.01)
                sent.pop(name, None)
        for values in latency.values():
            values.clear()

        def send(name, i):
            sent[name] = time.perf_counter()
            pubs[name].publish(contact_message((i // 2) % 50 == 0))   # a contact event now and then
        time_interleaved(['cpg', 'echo'], 2 * args.samples, args.rate, send,
                         lambda timeout: rclpy.spin_once(node, timeout_sec=timeout), sent)
    finally:
        for proc in procs:
            proc.send_signal(signal.SIGINT)
        for proc in procs:
            proc.wait(timeout=10)
        node.destroy_node()
        rclpy.try_shutdown()
    print_latencies(latency, args.samples, f'rate {args.rate:g} Hz, {args.samples} samples per node', ' round trip',
                    ('cpg', 'echo'))

if __name__ == '__main__':
    main()
