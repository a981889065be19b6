"""Contact-to-command latency of a coupled cpg_node (a head's left antenna, coordination over
antenna/coordination) against an independent one, one run, interleaved.

Both are processes of their own, fed alike as sim_node feeds them: each frame a JointState with
the antenna's joints (where its last command took it, as a lock-step simulator moves it), then
the contact, and the command timed back. The coupled one also hears its
partner (this process, as /right/cpg_node) say its state of each frame as soon as the frame's
command is in, as the partner does in the lock-step (the simulator steps meanwhile),
with both shafts within ``shaft_guard`` of each other, so every step takes the guard's longest path
(the shaft distance and its gradient, and the distance after the move); ``--apart`` turns both
outward instead (the shafts 4 units apart, as while each traces its own side), where the
distance after the move is not needed. The ratio coupled/independent is what coupling costs on the
contact-to-command path (issue 25: it must stay within the single node's).

With ``--gap-ms G`` the contact comes G ms after the joint state, as on the servos, where
contact_node senses the contact from that joint state's currents: the coupling's ``prepare`` is
then done before the contact, and only its ``command`` is on the path. Without it they come back
to back, as sim_node sends them, and both are.

    .venv/bin/python bench/bench_coupled_latency.py [--rate 50] [--samples 1000] [--gap-ms 0] [--apart]
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import rclpy  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState, Range  # noqa: E402

from contour_net.model.pair import HEAD_PAIR  # noqa: E402
from contour_net.nodes.node_shell import CONTROL_QOS, contact_message, ns_to_stamp  # noqa: E402
from latency_report import print_latencies, time_interleaved  # noqa: E402

DT_NS = 20_000_000
# Both antennae turned inward, their shafts about 1.1 apart: inside the guard (2.0), clear of a crossing.
INWARD = -0.28
OUTWARD = 0.1
ANTENNA = HEAD_PAIR[0].antenna()


# The partner's listening half, a process of its own named as the partner (the coupled node waits for
# its partner to subscribe): the probe's own executor then handles only what it times.
LISTENER = """
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState
from contour_net.nodes.node_shell import CONTROL_QOS
rclpy.init()
node = Node('cpg_node', namespace='/right')
node.create_subscription(JointState, '/left/antenna/coordination', lambda _m: None, CONTROL_QOS)
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
"""


def cpg(namespace: str, env: dict, *params: str) -> subprocess.Popen:
    args = [sys.executable, '-m', 'contour_net.nodes.cpg_node', '--ros-args', '-r', f'__ns:={namespace}',
            '-p', 'contact_timeout:=30.0', '-p', f'joint_names:=[{namespace[1:]}_alpha, {namespace[1:]}_beta]']
    for p in params:
        args += ['-p', p]
    return subprocess.Popen(args, env=env, stderr=subprocess.DEVNULL)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=50.0)
    parser.add_argument('--samples', type=int, default=1000, help='per node')
    parser.add_argument('--apart', action='store_true', help='both antennae turned outward, their shafts apart')
    parser.add_argument('--gap-ms', type=float, default=0.0,
                        help='the contact this long after the joint state (0: back to back, as sim_node)')
    args = parser.parse_args()
    domain = str(150 + os.getpid() % 80)
    env = {**os.environ, 'ROS_DOMAIN_ID': domain, 'PYTHONPATH': ROOT}
    os.environ['ROS_DOMAIN_ID'] = domain
    procs = [cpg('/single', env),
             cpg('/left', env, 'head_side:=left', 'coordination:=attention_beside'),
             subprocess.Popen([sys.executable, '-c', LISTENER], env=env, stderr=subprocess.DEVNULL)]
    rclpy.init()
    probe = Node('latency_probe')
    partner_pub = probe.create_publisher(JointState, '/right/antenna/coordination', CONTROL_QOS)
    names = {'independent': 'single', 'coupled': 'left'}
    sent, latency, contact_pubs, joint_pubs = {}, {name: [] for name in names}, {}, {}

    start = OUTWARD if args.apart else INWARD
    joints = {name: np.array([start, 0.0]) for name in names}      # each antenna's pose, moved by its commands

    def receiver(name):
        def on_command(msg):
            t = time.perf_counter()
            if name in sent:
                latency[name].append(t - sent.pop(name))
            joints[name] = ANTENNA.moved(joints[name], np.asarray(msg.velocity), DT_NS * 1e-9)   # as the world steps it
            if name == 'coupled':           # the partner has stepped this frame too, and says so
                said = JointState(name=['right_alpha', 'right_beta', 'touch_x', 'touch_y', 'touch_z'],
                                  position=[start, 0.0, 30.0, 0.0, 0.0], velocity=[0.0, 0.05, 0.0, 0.0, 0.0])
                said.header.stamp, said.header.frame_id = msg.header.stamp, '/right/cpg_node#bench'
                partner_pub.publish(said)
        return on_command

    for name, ns in names.items():
        contact_pubs[name] = probe.create_publisher(Range, f'/{ns}/antenna/contact', CONTROL_QOS)
        joint_pubs[name] = probe.create_publisher(JointState, f'/{ns}/antenna/joint_states', CONTROL_QOS)
        probe.create_subscription(JointState, f'/{ns}/antenna/joint_commands', receiver(name), CONTROL_QOS)

    def spin(timeout):
        rclpy.spin_once(probe, timeout_sec=timeout)

    frames = {name: 0 for name in names}

    def frame(name, contact):
        """One frame to ``name`` as the lock-step sends it."""
        k = frames[name]
        frames[name] += 1
        state = JointState(name=[f'{names[name]}_alpha', f'{names[name]}_beta'], position=joints[name].tolist(),
                           velocity=[0.0, 0.0])
        state.header.stamp = ns_to_stamp(k * DT_NS)
        joint_pubs[name].publish(state)
        if args.gap_ms:
            until = time.perf_counter() + args.gap_ms * 1e-3
            while time.perf_counter() < until:
                spin(max(0.0, until - time.perf_counter()))
        sent[name] = time.perf_counter()
        contact_pubs[name].publish(contact_message(contact))

    try:
        deadline = time.monotonic() + 30
        while any(p.get_subscription_count() == 0 for p in (*contact_pubs.values(), *joint_pubs.values(), partner_pub)) \
                or any(probe.count_publishers(f'/{ns}/antenna/joint_commands') == 0 for ns in names.values()):
            spin(0.1)
            if time.monotonic() > deadline:
                raise SystemExit('nodes did not come up within 30 s')
        for warm in (True, False):            # a warm-up first: discovery of the return paths
            for values in latency.values():
                values.clear()
            time_interleaved(list(names), 40 if warm else 2 * args.samples, args.rate,
                             lambda name, i: frame(name, (i // 2) % 50 == 0), spin, sent)   # a contact event now and then
    finally:
        for proc in procs:
            proc.send_signal(signal.SIGINT)
        for proc in procs:
            proc.wait(timeout=10)
        probe.destroy_node()
        rclpy.try_shutdown()
    print_latencies(latency, args.samples, f'rate {args.rate:g} Hz, {args.samples} samples per node, contact '
                    f'{args.gap_ms:g} ms after the joint state, shafts {"apart" if args.apart else "within the guard"}',
                    ' contact to command', ('coupled', 'independent'))

if __name__ == '__main__':
    main()
