"""``make demo``: the whole system under the supervisor, on a random object of section 3.3.

config/system_3d.yaml runs with sim_node told a random object (soccer ball, cube or
tetrahedron) and seed; a small observer node in this process listens to the label and to
what the antenna senses, stops the system once the classifier has decided, prints the true
object beside the recognised one and draws the trace (figure 4).
"""
from __future__ import annotations

import os
import signal
import sys
import threading
import time

import numpy as np

from .params import config_dir
from .supervisor import GraphWatcher, Supervisor, SystemFileError, load_system


def _observer(context):
    from geometry_msgs.msg import PointStamped
    from rclpy.node import Node
    from sensor_msgs.msg import JointState, Range
    from std_msgs.msg import Bool, Float32, String

    from .nodes.ros_params import LATCHED_QOS, OBSERVER_QOS as CONTROL_QOS

    class DemoObserver(Node):
        """What a user would watch: the label, and the antenna's path and contacts for the figure."""

        def __init__(self):
            super().__init__('demo_observer', context=context, start_parameter_services=False)
            self.label = self.confidence = None
            self.joints, self.points, self.distances = [], [], []
            self.contact_flags = []
            self.create_subscription(String, 'antenna/shape_label', self._label, LATCHED_QOS)
            self.create_subscription(Float32, 'antenna/shape_confidence', self._confidence, LATCHED_QOS)
            self.create_subscription(JointState, 'antenna/joint_states', lambda m: self.joints.append(m.position),
                                     CONTROL_QOS)
            self.create_subscription(PointStamped, 'antenna/contact_point',
                                     lambda m: self.points.append((m.point.x, m.point.y, m.point.z)), CONTROL_QOS)
            self.create_subscription(Bool, 'antenna/contact', self._contact, CONTROL_QOS)
            self.create_subscription(Range, 'antenna/contact_distance', lambda m: self.distances.append(m.range),
                                     CONTROL_QOS)

        def _label(self, msg):
            self.label = msg.data

        def _confidence(self, msg):
            self.confidence = msg.data

        def _contact(self, msg):
            self.contact_flags.append(msg.data)

    return DemoObserver()


def _drain(observer, quiet_s: float = 0.3, limit_s: float = 10.0) -> None:
    """Let the observer's thread work through what is still in its reader cache."""
    deadline = time.monotonic() + limit_s
    seen, since = -1, time.monotonic()
    while time.monotonic() < deadline:
        count = len(observer.joints) + len(observer.contact_flags)
        if count != seen:
            seen, since = count, time.monotonic()
        elif time.monotonic() - since > quiet_s:
            return
        time.sleep(0.05)


def system_parameter(system, node: str, name: str, default):
    """A parameter's value as the system gives it to a node: its -p override, else its params files."""
    from .params import read_params_file
    spec = next(n for n in system.nodes if n.name == node)
    value = default
    args = spec.ros_args
    for flag, arg in zip(args, args[1:]):
        if flag == '--params-file':
            value = read_params_file(arg).get(node, {}).get(name, value)
        elif flag == '-p' and arg.startswith(f'{name}:='):
            import yaml
            value = yaml.safe_load(arg.split(':=', 1)[1])
    return value


def run_demo(seed=None, out_dir='out', timeout=120.0) -> int:
    from rclpy.executors import SingleThreadedExecutor

    from sim_bridge.simulated_antenna import SHAPES, scene_for

    rng = np.random.default_rng(seed)
    shape = str(rng.choice(SHAPES[3]))
    scene_seed = int(rng.integers(0, 2 ** 31 - 1))
    try:
        path = config_dir() / 'system_3d.yaml'
        waits = system_parameter(load_system(path), 'sim_node', 'wait_for_subscribers', [])
        # the observer subscribes joint_states (no node does): sim_node then waits for it too
        system = load_system(path, overrides={'sim_node': {
            'shape': shape, 'seed': scene_seed, 'wait_for_subscribers': waits + ['antenna/joint_states']}})
    except SystemFileError as exc:
        print(f'demo: {exc}', file=sys.stderr)
        return 2
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    graph = GraphWatcher()
    observer = _observer(graph.context)
    executor = SingleThreadedExecutor(context=graph.context)
    executor.add_node(observer)
    spinner = threading.Thread(target=executor.spin, daemon=True)   # the observer keeps up on its own
    spinner.start()
    supervisor = Supervisor(system, graph=graph)
    supervisor.say(f'demo: a {shape} (seed {scene_seed}) for the antenna to find; system {system.path}')
    t0 = time.monotonic()
    try:
        while not supervisor.finished and not stop.is_set() and time.monotonic() - t0 < timeout:
            supervisor.poll()
            if observer.label is not None and observer.confidence is not None:
                time.sleep(0.3)          # the classifier logs its result just after publishing it
                break
            stop.wait(Supervisor.POLL_S)
    finally:
        supervisor.shutdown()
        _drain(observer)
        executor.shutdown()
        spinner.join(timeout=5)
        executor.remove_node(observer)
        observer.destroy_node()
        graph.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    wall = time.monotonic() - t0
    if observer.label is None:
        reason = 'interrupted' if stop.is_set() else f'no label within {timeout:g} s'
        print(f'demo: {reason}; logs in {supervisor.log_dir}', file=sys.stderr)
        return 1
    dt = 0.02
    flags = np.array(observer.contact_flags, dtype=bool)
    edges = np.flatnonzero(flags & ~np.concatenate([[False], flags[:-1]]))    # contact events
    needed = int(system_parameter(system, 'classifier_node', 'contacts', 35))
    decided_at = edges[needed - 1] * dt if len(edges) >= needed else None
    png = None
    try:
        from .plotting import plot_antenna_scan
        os.makedirs(out_dir, exist_ok=True)
        _, scene = scene_for(3, shape, scene_seed)
        png = plot_antenna_scan(os.path.join(out_dir, 'demo_trace.png'), scene, np.array(observer.joints),
                                np.array(observer.points).reshape(-1, 3), np.array(observer.distances),
                                f'{shape}, seed {scene_seed}: recognised {observer.label} '
                                f'({observer.confidence:.3f})')
    except (OSError, ValueError) as exc:
        print(f'demo: no figure: {exc}', file=sys.stderr)
    verdict = 'correct' if observer.label == shape else 'WRONG'
    print(f'\ntrue object:  {shape} (seed {scene_seed}, section 3.3 randomisation)')
    print(f'recognised:   {observer.label}, confidence {observer.confidence:.3f} ({verdict})')
    when = f'the {needed}th at {decided_at:.1f} s of sim time' if decided_at is not None else 'fewer than needed'
    print(f'contacts:     {len(edges)} in {len(flags) * dt:.1f} s of sim time ({len(flags)} steps); '
          f'the classifier decided at {when}')
    print(f'wall time:    {wall:.1f} s with start-up and shutdown')
    if png:
        print(f'trace:        {png}')
    print(f'logs:         {supervisor.log_dir}')
    return supervisor.exit_code
