"""The nodes as separate processes over DDS, configured by the params files of config/.

Each run uses a ROS_DOMAIN_ID of its own (from the pid), so parallel runs do not cross-talk.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')

from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float32, String  # noqa: E402

from contour_net.nodes.node_shell import CONTROL_QOS, LATCHED_QOS  # noqa: E402

from contour_net.nodes.testing import RosHarness, unique_domain_id  # noqa: E402
from test_nodes import search_turns  # noqa: E402
from test_supervisor import OutputLines  # noqa: E402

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
        # and a frame: the probe may be discovered late (up to one 3 s announcement period), when
        # the lock-stepped sim is already tens of seconds of sim time in, so it counts no frames
        # but reads the sim time off the newest one
        got = harness.spin_until(lambda: labels and confidences and frames, timeout=180)
        elapsed = time.monotonic() - t0
        # no wait for the classifier's log line: a stop is acted on between callbacks, so the
        # callback that published the label has logged it before the node exits
    finally:
        codes, output = stop(processes)
        harness.close()
    log = '\n'.join(output)
    assert got, f'no label within 180 s; output:\n{log}'
    assert labels == ['cube'], log
    assert 0.5 < confidences[0] <= 1.0
    traced_s = frames[-1].sec + frames[-1].nanosec * 1e-9
    assert traced_s > 35 * 20 * 0.02, 'less sim time than 35 contacts of 20 frames of 20 ms need'
    assert codes == [0, 0, 0], log            # SIGINT ends every node cleanly
    assert 'recognised cube' in output[0], output[0]
    print(f'cross-process: label by {traced_s:.1f} s of sim time, in {elapsed:.1f} s')


@pytest.mark.parametrize('executor', ['events', 'single_threaded'])
@pytest.mark.parametrize('clock', ['wall', 'sim'])
def test_cpg_process_in_timer_mode_steps_on_its_clock_and_stops_on_sigterm(clock, executor):
    """cpg_node as a process on the executor node processes spin (node_shell.run), timer mode:
    each command is one oscillator step; on sim time it steps only while /clock advances."""
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Range

    from contour_net.nodes.node_shell import CLOCK_QOS, contact_message
    from contour_net.model.params import default_params
    params = default_params(3)
    env = {**os.environ, 'ROS_DOMAIN_ID': str(unique_domain_id()), 'PYTHONUNBUFFERED': '1',
           'CONTOUR_NET_EXECUTOR': executor}
    harness = RosHarness()
    commands = []
    probe = harness.add_node(Node('timer_probe', context=harness.context))
    probe.create_subscription(JointState, 'antenna/joint_commands', lambda m: commands.append(list(m.velocity)),
                              CONTROL_QOS)
    contact = probe.create_publisher(Range, 'antenna/contact', CONTROL_QOS)
    clock_pub = probe.create_publisher(Clock, '/clock', CLOCK_QOS)
    sim_ns = [1_000_000_000]

    def tick_clock(steps=1):
        for _ in range(steps):
            sim_ns[0] += int(params.dt * 1e9) // 4
            clock_pub.publish(Clock(clock=Time(sec=sim_ns[0] // 10**9, nanosec=sim_ns[0] % 10**9)))
            harness.spin_for(0.005)

    cpg = start('contour_net.nodes.cpg_node', '--params-file', f'{CONFIG}/contour_net_3d.yaml',
                '-p', 'step_mode:=timer', '-p', 'contact_timeout:=30.0',
                *(['-p', 'use_sim_time:=true'] if clock == 'sim' else []), env=env)
    try:
        assert harness.spin_until(lambda: contact.get_subscription_count() > 0, timeout=30)
        if clock == 'sim':
            tick_clock(4)                                  # the node's clock starts at the first /clock
        harness.spin_for(0.3)
        contact.publish(contact_message(False))
        if clock == 'wall':
            assert harness.spin_until(lambda: len(commands) >= 15, timeout=30)
        else:
            # the node's clock stands still without /clock: nothing beyond what one tick may give
            harness.spin_for(1.0)
            assert len(commands) <= 1
            deadline = time.monotonic() + 60
            while len(commands) < 15 and time.monotonic() < deadline:
                tick_clock()
            assert len(commands) >= 15
            ticks = (sim_ns[0] - 1_000_000_000) / 1e9 / params.dt
            assert len(commands) <= ticks + 1              # no more steps than sim time allows
        turn, expected = search_turns(np.array(commands[:15]), params)
        np.testing.assert_allclose(turn, expected, rtol=1e-9)
    finally:
        if cpg.poll() is None:
            cpg.send_signal(signal.SIGTERM)
        try:
            out, _ = cpg.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            cpg.kill()
            out, _ = cpg.communicate()
        harness.close()
    assert cpg.returncode == 0, out                        # SIGTERM is a clean stop too
    assert 'stopped after' in out, out


def test_an_unknown_executor_is_refused_at_start():
    env = {**os.environ, 'ROS_DOMAIN_ID': str(unique_domain_id()), 'CONTOUR_NET_EXECUTOR': 'multi'}
    proc = subprocess.run([sys.executable, '-m', 'contour_net.nodes.cpg_node'], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "CONTOUR_NET_EXECUTOR must be events or single_threaded, got 'multi'" in proc.stderr


# When each stop of the test below comes: a fixed time after the start (it falls in the imports
# or the construction, whatever the load), the node's third contact message (the first is its
# starting frame, so it has stepped; a long run, so that it still steps when the signal lands),
# or its line that max_steps is reached.
STOP_MOMENTS = (('after', 0.0), ('after', 0.2), ('after', 1.0), ('stepping', None), ('max_steps', None))


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_node_process_stopped_at_any_moment_of_its_life_exits_0_without_a_traceback(sig):
    """sim_node in real time at 500 Hz (the main thread is in a timer callback most of the time)
    stopped at moments that fall in its start-up and imports, its construction, its stepping and
    just after its last step. Spawned as the supervisor spawns it, with the stop signals held
    until the node's handler is in place (contour_net.stop_signals)."""
    from contour_net.stop_signals import held_stop_signals
    from sensor_msgs.msg import Range
    env = {**os.environ, 'ROS_DOMAIN_ID': str(unique_domain_id()), 'PYTHONUNBUFFERED': '1',
           'RCUTILS_LOGGING_BUFFERED_STREAM': '0'}
    harness = RosHarness()                   # a contact subscriber, so the sim starts stepping
    probe = harness.add_node(Node('contact_probe', context=harness.context))
    contacts = []
    probe.create_subscription(Range, 'antenna/contact', contacts.append, CONTROL_QOS)
    phases, proc = set(), None
    try:
        for moment, delay in STOP_MOMENTS:
            contacts.clear()
            max_steps = 20000 if moment == 'stepping' else 400
            with held_stop_signals():
                proc = start('sim_bridge.sim_node', '-p', 'mode:=realtime', '-p', 'dt:=0.002',
                             '-p', f'max_steps:={max_steps}', '-p', 'seed:=3', env=env)
            output = OutputLines(proc)
            if moment == 'after':
                harness.spin_until(lambda: proc.poll() is not None, timeout=delay)    # the moment is the stimulus
            elif moment == 'stepping':
                stepped = harness.spin_until(lambda: len(contacts) >= 3 or proc.poll() is not None, timeout=120)
                assert stepped and proc.poll() is None, f'sim_node did not step:\n{output.text(timeout=10)}'
            else:
                output.wait_for(re.escape(f'max_steps {max_steps} reached'), timeout=120)
            proc.send_signal(sig)
            out = output.text(timeout=30)
            assert proc.returncode == 0 and 'Traceback' not in out, f'{sig.name} at {moment} {delay}:\n{out}'
            steps = [int(s) for s in re.findall(r'stopped after (\d+) steps', out)]
            phases.add('before the node was built' if 'scene:' not in out else
                       'after the last step' if f'max_steps {max_steps} reached' in out else
                       'stepping' if steps and steps[0] > 0 else 'built, not stepping yet')
    finally:                                 # whatever failed: no node left running, the harness shut
        if proc is not None and proc.poll() is None:
            proc.kill()
        harness.close()
    print(f'{sig.name}: phases hit {sorted(phases)}')
    assert {'before the node was built', 'stepping', 'after the last step'} <= phases, phases


HUNG_TEARDOWN = '''
import sys, time
from rclpy.node import Node
from contour_net.nodes import node_shell
node_shell.STOP_DEADLINE_S = 1.0

class HangsAtExit(Node):
    NODE_NAME = 'hangs_at_exit'
    def __init__(self):
        super().__init__(self.NODE_NAME)
        print('up', flush=True)
    def destroy_node(self):
        print('destroying', flush=True)
        time.sleep(600)                     # a teardown that never returns

sys.exit(node_shell.run(HangsAtExit))
'''


def start_node_script(script: str) -> subprocess.Popen:
    """A node process from ``script`` on a domain of its own, once it has printed 'up'."""
    env = {**os.environ, 'ROS_DOMAIN_ID': str(unique_domain_id()), 'PYTHONUNBUFFERED': '1'}
    proc = subprocess.Popen([sys.executable, '-c', script], cwd=ROOT, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout.readline().strip() == 'up'
    return proc


def test_a_node_whose_teardown_hangs_exits_1_with_its_stacks_within_the_deadline():
    proc = start_node_script(HUNG_TEARDOWN)
    proc.send_signal(signal.SIGINT)
    assert proc.stdout.readline().strip() == 'destroying'
    t0 = time.monotonic()
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert 'Timeout (0:00:01)!' in stderr and 'in destroy_node' in stderr        # faulthandler's stack dump
    assert time.monotonic() - t0 < 30


HUNG_AFTER_ITS_LAST_LINE = '''
import sys, time
from rclpy.node import Node
from contour_net.nodes import node_shell

class HangsInRclpy(Node):
    NODE_NAME = 'hangs_in_rclpy'
    def __init__(self):
        super().__init__(self.NODE_NAME)
        self.exit_code = None
        print('up', flush=True)
    def destroy_node(self):
        node_shell.say_on_exit(self, 'own cleanup done')
        time.sleep(600)                     # as rclpy's DDS teardown once did, after the node's last line
        return super().destroy_node()

sys.exit(node_shell.run(HangsInRclpy))
'''


def test_a_teardown_that_hangs_after_the_nodes_own_cleanup_exits_0_within_the_supervisors_sigint_timeout():
    from contour_net.nodes.node_shell import RCLPY_TEARDOWN_S, STOP_DEADLINE_S
    from contour_net.system.system_file import SystemSpec
    proc = start_node_script(HUNG_AFTER_ITS_LAST_LINE)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    took = time.monotonic() - t0
    assert proc.returncode == 0, stderr
    assert 'own cleanup done' in stderr and "rclpy's teardown has not returned" in stderr, stderr
    assert took < STOP_DEADLINE_S                           # not the deadline's exit 1: the bound's exit 0
    assert RCLPY_TEARDOWN_S < SystemSpec.__dataclass_fields__['sigint_timeout'].default


ENDS_AT_ONCE_IN_PROCESS = '''
import sys, time
from rclpy.node import Node
from contour_net.nodes import node_shell
node_shell.STOP_DEADLINE_S = 1.0

class EndsAtOnce(Node):
    NODE_NAME = 'ends_at_once'
    def __init__(self):
        super().__init__(self.NODE_NAME)
        self.exit_code = 0                  # ends itself: run() cleans up and returns

code = node_shell.run(EndsAtOnce)
time.sleep(2.5)                             # past the deadline: a caller in-process goes on
print('alive', code, flush=True)
'''


def test_a_clean_stop_cancels_the_deadline_so_an_in_process_caller_goes_on():
    env = {**os.environ, 'ROS_DOMAIN_ID': str(unique_domain_id())}
    proc = subprocess.run([sys.executable, '-c', ENDS_AT_ONCE_IN_PROCESS], cwd=ROOT, env=env, text=True,
                          capture_output=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == 'alive 0', proc.stdout + proc.stderr
