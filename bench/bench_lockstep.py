"""Lock-step speed of the whole system (sim_node, cpg_node, classifier_node), one run.

Four set-ups trace the same scene for --steps steps and are timed side by side:
  in-process, SingleThreadedExecutor - the three nodes on rclpy's default executor;
  in-process, EventsExecutor         - the same nodes on rclpy.experimental.EventsExecutor;
  processes, SingleThreadedExecutor  - each node a process of its own, talking over DDS,
                                       with CONTOUR_NET_EXECUTOR=single_threaded (the baseline);
  processes, EventsExecutor          - the same, as the node processes run by default.
Figures: steps per second of wall time and the multiple of real time at dt (0.02 s: real
time is 50 steps/s). Set-up (imports, discovery) is excluded: timing starts at frame 1.

    .venv/bin/python bench/bench_lockstep.py [--steps 3000] [--seed 3]
"""
from __future__ import annotations

import argparse
import os
import platform
import signal
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from contour_net.nodes.classifier_node import ClassifierNode  # noqa: E402
from contour_net.nodes.cpg_node import CpgNode  # noqa: E402
from contour_net.nodes.node_shell import OBSERVER_QOS  # noqa: E402
from contour_net.nodes.testing import RosHarness  # noqa: E402
from sim_bridge.sim_node import SimNode  # noqa: E402

SIM_WAIT = ['antenna/contact@cpg_node', 'antenna/contact_point@classifier_node', 'antenna/joint_states@cpg_node',
            'antenna/joint_states@frame_clock']       # the bench's own clock hears frame 1
CPG_WAIT = ['antenna/joint_commands@sim_node', 'antenna/oscillator_event@classifier_node']


class FrameClock(Node):
    """Wall time of frame 1 and of the last frame, seen from outside."""

    def __init__(self, steps, **kwargs):
        super().__init__('frame_clock', **kwargs)
        self.steps, self.count, self.t_first, self.t_last = steps, 0, None, None
        self.create_subscription(JointState, 'antenna/joint_states', self.on_frame, OBSERVER_QOS)   # a deep cache: a slow bench loses no frame

    def on_frame(self, _msg):
        self.count += 1
        if self.count == 2:
            self.t_first = time.perf_counter()
        if self.count == self.steps + 1:
            self.t_last = time.perf_counter()


def in_process(executor_class, steps, seed) -> float:
    harness = RosHarness(executor_class)
    try:
        harness.add(ClassifierNode)
        harness.add(CpgNode, {'wait_for_subscribers': CPG_WAIT, 'contact_timeout': 30.0})
        harness.add(SimNode, {'seed': seed, 'max_steps': steps, 'wait_for_subscribers': SIM_WAIT})
        clock = harness.add_node(FrameClock(steps, context=harness.context))
        if not harness.spin_until(lambda: clock.t_last is not None, timeout=600):
            raise SystemExit(f'{executor_class.__name__}: only {clock.count} frames')
        return (steps - 1) / (clock.t_last - clock.t_first)
    finally:
        harness.close()


def processes(steps, seed, executor='events') -> float:
    domain = str(150 + os.getpid() % 80)
    env = {**os.environ, 'ROS_DOMAIN_ID': domain, 'PYTHONPATH': ROOT, 'CONTOUR_NET_EXECUTOR': executor}
    def start(module, *args):
        return subprocess.Popen([sys.executable, '-m', module, '--ros-args', *args], env=env, cwd=ROOT,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    harness = RosHarness(domain_id=int(domain))      # the frame clock first: sim_node waits for it
    clock = harness.add_node(FrameClock(steps, context=harness.context))
    procs = [start('contour_net.nodes.classifier_node'),
             start('contour_net.nodes.cpg_node', '-p', f'wait_for_subscribers:={CPG_WAIT}'.replace("'", ''),
                   '-p', 'contact_timeout:=30.0'),
             start('sim_bridge.sim_node', '-p', f'seed:={seed}', '-p', f'max_steps:={steps}',
                   '-p', f'wait_for_subscribers:={SIM_WAIT}'.replace("'", ''))]
    try:
        if not harness.spin_until(lambda: clock.t_last is not None, timeout=600):
            raise SystemExit(f'processes: only {clock.count} frames')
        return (steps - 1) / (clock.t_last - clock.t_first)
    finally:
        for proc in procs:
            proc.send_signal(signal.SIGINT)
        for proc in procs:
            proc.wait(timeout=15)
        harness.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=3000)
    parser.add_argument('--seed', type=int, default=3)
    parser.add_argument('--dt', type=float, default=0.02)
    args = parser.parse_args()
    results = [('in-process, SingleThreadedExecutor', in_process(SingleThreadedExecutor, args.steps, args.seed)),
               ('in-process, EventsExecutor', in_process(EventsExecutor, args.steps, args.seed)),
               ('processes, SingleThreadedExecutor', processes(args.steps, args.seed, 'single_threaded')),
               ('processes, EventsExecutor (default)', processes(args.steps, args.seed, 'events'))]
    print(f'# {time.strftime("%Y-%m-%d")} {platform.node()} {platform.machine()}, {os.cpu_count()} cores, '
          f'Python {platform.python_version()}; {args.steps} lock-step steps, seed {args.seed}, dt {args.dt:g} s')
    for name, rate in results:
        print(f'{name:36s} {rate:8.0f} steps/s  = {rate * args.dt:6.1f} x real time')
    print(f'EventsExecutor / SingleThreadedExecutor: in-process {results[1][1] / results[0][1]:.2f}, '
          f'processes {results[3][1] / results[2][1]:.2f}')


if __name__ == '__main__':
    main()
