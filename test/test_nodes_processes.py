"""The nodes as separate processes over DDS, configured by the params files of config/.

Each run uses a ROS_DOMAIN_ID of its own (from the pid), so parallel runs do not cross-talk.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip('rclpy')

from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float32, String  # noqa: E402

from contour_net.nodes.ros_params import CONTROL_QOS, LATCHED_QOS  # noqa: E402

from ros_harness import RosHarness, unique_domain_id  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, 'config')


def start(module, *ros_args, env):
    return subprocess.Popen([sys.executable, '-m', module, '--ros-args', *ros_args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def stop(processes, timeout=10.0):
    """SIGINT each, as Ctrl-C would; return (exit codes, output)."""
    for proc in processes:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    codes, output = [], []
    for proc in processes:
        try:
            out, _ = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
        codes.append(proc.returncode)
        output.append(out)
    return codes, output


def test_three_node_processes_trace_until_the_classifier_publishes_a_label():
    domain = unique_domain_id()
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain), 'PYTHONUNBUFFERED': '1', 'RCUTILS_LOGGING_BUFFERED_STREAM': '0'}
    harness = RosHarness()          # the probe, in the same domain
    labels, confidences, frames = [], [], []
    probe = harness.add_node(Node('probe', context=harness.context))
    probe.create_subscription(String, 'antenna/shape_label', lambda m: labels.append(m.data), LATCHED_QOS)
    probe.create_subscription(Float32, 'antenna/shape_confidence', lambda m: confidences.append(m.data), LATCHED_QOS)
    probe.create_subscription(JointState, 'antenna/joint_states', lambda m: frames.append(m.header.stamp), CONTROL_QOS)
    processes = [
        start('contour_net.nodes.classifier_node', '--params-file', f'{CONFIG}/classifier_node.yaml', env=env),
        start('contour_net.nodes.cpg_node', '--params-file', f'{CONFIG}/contour_net_3d.yaml',
              '--params-file', f'{CONFIG}/cpg_node.yaml',
              '-p', 'wait_for_subscribers:=[antenna/joint_commands, antenna/oscillator_event]', env=env),
        start('sim_bridge.sim_node', '--params-file', f'{CONFIG}/sim_node_3d.yaml', '-p', 'seed:=3', '-p', 'shape:=cube',
              '-p', 'wait_for_subscribers:=[antenna/contact, antenna/contact_point, antenna/contact_distance]',
              env=env),
    ]
    try:
        t0 = time.monotonic()
        got = harness.spin_until(lambda: labels and confidences, timeout=180)
        elapsed = time.monotonic() - t0
        harness.spin_for(1.0)       # the classifier logs its result just after publishing it
    finally:
        codes, output = stop(processes)
        harness.close()
    log = '\n'.join(output)
    assert got, f'no label within 180 s; output:\n{log}'
    assert labels == ['cube'], log
    assert 0.5 < confidences[0] <= 1.0
    assert len(frames) > 35 * 20, 'fewer frames than 35 contacts need'
    assert codes == [0, 0, 0], log            # SIGINT ends every node cleanly
    assert 'recognised cube' in output[0], output[0]
    print(f'cross-process: label after {len(frames)} frames in {elapsed:.1f} s')
