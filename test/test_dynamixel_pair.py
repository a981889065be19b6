"""dynamixel_node with four servos on one bus: a head of two antennae (issue 25).

The same test equipment as test_dynamixel.py (the emulated bus, its own protocol code), here with
four servos moving a head of two simulated antennae (sim_bridge.simulated_head); the driver runs
as its own process. Each antenna's commands name its own two joints, as its cpg_node's do.
"""
from __future__ import annotations

import signal
import time

import numpy as np
import pytest

from sim_bridge.dynamixel_emulator import TICK_S, VELOCITY_UNIT, Faults
from sim_bridge.simulated_head import SimulatedHead

pytest.importorskip('rclpy')
pytest.importorskip('dynamixel_sdk')

from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from contour_net.nodes.node_shell import CONTROL_QOS  # noqa: E402
from contour_net.nodes.testing import RosHarness, unique_domain_id  # noqa: E402
from test_dynamixel import emulated_bus, finish, goal_writes, start_driver, torque_writes  # noqa: E402

MOUNTS = [(1, 2048, 1), (2, 1024, -1), (3, 2048, 1), (4, 1024, -1)]
JOINTS = ['left_alpha', 'left_beta', 'right_alpha', 'right_beta']
HEAD_ARGS = ['-p', 'ids:=[1, 2, 3, 4]', '-p', f'joint_names:={JOINTS}'.replace("'", '"'),
             '-p', 'zero_offsets:=[2048, 1024, 2048, 1024]', '-p', 'directions:=[1, -1, 1, -1]',
             '-p', 'joint_lower:=[-1.0, -1.0, -1.0, -1.0]', '-p', 'joint_upper:=[1.0, 1.0, 1.0, 1.0]']
SERVOS = {'left': (1, 2), 'right': (3, 4)}


def emulated_head(tmp_path, faults=Faults(), shape='cube', seed=2):
    """Four servos on the emulated bus moving a head of two antennae, 4 s of free motion first."""
    return emulated_bus(tmp_path, faults, seed=seed, world=SimulatedHead(shape, seed, TICK_S, free_start_s=4.0),
                        mounts=MOUNTS)


class HeadCommander(Node):
    """Each antenna's command at 50 Hz while its velocity is set, naming its own two joints, as a
    cpg_node per antenna does on one topic; records the driver's joint states."""

    def __init__(self, context):
        super().__init__('head_commander', context=context)
        self.velocity = {'left': None, 'right': None}
        self.states = []
        self.pub = self.create_publisher(JointState, 'antenna/joint_commands', CONTROL_QOS)
        self.create_subscription(JointState, 'antenna/joint_states', self.states.append, CONTROL_QOS)
        self.create_timer(0.02, self._send)

    def send(self, velocity, names):
        self.pub.publish(JointState(name=list(names), velocity=[float(v) for v in velocity]))

    def _send(self):
        for side, velocity in self.velocity.items():
            if velocity is not None:
                self.send(velocity, [f'{side}_alpha', f'{side}_beta'])


@pytest.fixture
def ros():
    harness = RosHarness(domain_id=unique_domain_id())
    commander = harness.add_node(HeadCommander(harness.context))
    yield harness, commander
    harness.close()


def torque(bus, side):
    return [bus.servos[i].torque_on for i in SERVOS[side]]


def test_each_antenna_moves_by_its_own_command_and_stops_by_its_own_watchdog(tmp_path, ros):
    harness, commander = ros
    with emulated_head(tmp_path) as (bus, port):
        proc = start_driver(port, *HEAD_ARGS, '-p', 'command_timeout:=0.2', domain=harness.context.get_domain_id())
        try:
            assert harness.spin_until(lambda: len(commander.states) >= 5, timeout=60), finish(proc)[1]
            msg = commander.states[-1]
            assert list(msg.name) == JOINTS
            assert np.allclose(msg.position, bus.joints(), atol=0.01), (list(msg.position), bus.joints())
            commander.velocity['left'] = [0.2, -0.1]          # only the left antenna's joints named
            assert harness.spin_until(lambda: all(torque(bus, 'left')), timeout=30)
            start = bus.joints()
            assert harness.spin_until(lambda: abs(bus.joints()[0] - start[0]) > 0.1, timeout=30)
            moved = bus.joints() - start
            assert moved[0] > 0 and moved[1] < 0 and np.allclose(moved[2:], 0.0, atol=1e-9)   # the right stays
            assert not any(torque(bus, 'right'))
            commander.velocity['right'] = [-0.1, 0.1]
            assert harness.spin_until(lambda: all(torque(bus, 'right')), timeout=30)
            sent = time.monotonic()
            harness.spin_for(0.5)
            # one sync write a period for all four: each servo's goal in every packet, none by WRITE
            writes = {i: goal_writes(bus, i, after=sent) for i in (1, 2, 3, 4)}
            assert all(e['via'] == 'sync_write' for w in writes.values() for e in w)
            assert max(map(len, writes.values())) - min(map(len, writes.values())) <= 1
            assert writes[4][-1]['values']['goal_velocity'] == -round(0.1 / VELOCITY_UNIT)   # servo 4 turns the other way
            commander.velocity['left'] = None                  # the left antenna's CPG falls silent
            last = time.monotonic()
            assert harness.spin_until(lambda: not any(torque(bus, 'left')), timeout=10)
            for servo_id in SERVOS['left']:
                off = torque_writes(bus, servo_id, 0, after=last)[0]['t']
                assert off - (last + 0.2) <= 0.100, f'torque off {off - last:.3f} s after the last command'
            harness.spin_for(0.3)
            assert all(torque(bus, 'right')), 'the right antenna, still commanded, kept its torque'
            assert goal_writes(bus, 1)[-1]['values']['goal_velocity'] == 0
        finally:
            commander.velocity = {'left': None, 'right': None}
            proc.send_signal(signal.SIGINT)
            code, out = finish(proc)
    assert code == 0, out
    assert "no command for ['left_alpha', 'left_beta']" in out and 'torque off on servos [1, 2]' in out
    assert 'torque off on servos [1, 2, 3, 4]' in out                # at the stop, every one


def test_rigid_shafts_of_an_emulated_head_stop_each_other_and_both_motors_stall_on_it(tmp_path, ros):
    """The emulator with ``shafts: obstacles`` (sim_bridge.pair_world's rule at each 5 ms physics tick):
    both antennae driven inward through the real driver meet; the shafts, sampled densely from
    the servos' angles, never come within the clearance, the motors stall against each other (a
    current that free motion does not draw, both alpha servos), and torque is off on all four at
    the stop."""
    from contour_net.model.pair import SHAFT_CLEARANCE
    from test_pair import _dense_shaft_distance
    harness, commander = ros
    world = SimulatedHead('cube', 2, TICK_S, free_start_s=4.0, shafts='obstacles')
    with emulated_bus(tmp_path, seed=2, world=world, mounts=MOUNTS) as (bus, port):
        proc = start_driver(port, *HEAD_ARGS, domain=harness.context.get_domain_id())
        try:
            assert harness.spin_until(lambda: len(commander.states) >= 2, timeout=60), finish(proc)[1]
            commander.velocity = {'left': [-0.3, 0.0], 'right': [-0.3, 0.0]}     # each alpha turns inward
            assert harness.spin_until(lambda: all(torque(bus, side) == [True, True] for side in SERVOS), timeout=30)
            harness.spin_for(0.5)
            moving = np.abs(bus.current[[0, 2]]).copy()                         # free motion's current
            assert harness.spin_until(lambda: world.partner_contacts > 0, timeout=30)
            distances, stalled = [], []
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline:
                harness.spin_for(0.05)
                distances.append(_dense_shaft_distance(bus.joints().reshape(2, 2)))
                stalled.append(np.abs(bus.current[[0, 2]]))
            assert min(distances) >= SHAFT_CLEARANCE
            assert np.all(np.median(stalled, axis=0) > 3 * moving), (moving, np.median(stalled, axis=0))
        finally:
            commander.velocity = {'left': None, 'right': None}
            proc.send_signal(signal.SIGINT)
            code, out = finish(proc)
    assert code == 0, out
    assert world.world.crossings[0] == 0
    assert 'torque off on servos [1, 2, 3, 4]' in out


def test_bad_commands_never_reach_the_four_servos_and_a_limit_stops_only_its_joint(tmp_path, ros):
    harness, commander = ros
    with emulated_head(tmp_path) as (bus, port):
        upper = float(bus.joints()[2]) + 0.08                     # the right antenna's alpha
        proc = start_driver(port, *HEAD_ARGS, '-p', 'max_joint_velocity:=0.3',
                            '-p', f'joint_upper:=[1.0, 1.0, {upper}, 1.0]', domain=harness.context.get_domain_id())
        try:
            assert harness.spin_until(lambda: len(commander.states) >= 2, timeout=60), finish(proc)[1]
            before = time.monotonic()
            for velocity, names in (([float('nan'), 0.1], ['left_alpha', 'left_beta']),
                                    ([0.1, float('inf')], ['right_alpha', 'right_beta']),
                                    ([0.1], ['left_alpha', 'left_beta']),              # a count that does not match
                                    ([0.1, 0.1], ['left_alpha', 'alpha']),              # a joint of no servo
                                    ([0.1, 0.1], ['right_beta', 'right_beta']),         # one joint twice
                                    ([0.1, 0.1, 0.1], [])):                             # unnamed, not four
                commander.send(velocity, names)
            commander.send([0.05, 0.05], ['left_alpha', 'left_beta'])   # a good one: all before it handled
            assert harness.spin_until(lambda: goal_writes(bus, 1, after=before), timeout=10)
            first = {i: goal_writes(bus, i, after=before)[0]['values']['goal_velocity'] for i in (1, 2, 3, 4)}
            assert first == {1: round(0.05 / VELOCITY_UNIT), 2: -round(0.05 / VELOCITY_UNIT), 3: 0, 4: 0}
            commander.velocity['right'] = [0.3, 0.0]                # drives the right alpha into its limit
            commander.velocity['left'] = [50.0, -50.0]              # clamped to 0.3 rad/s
            assert harness.spin_until(lambda: bus.servos[3].torque_on, timeout=30)
            assert harness.spin_until(lambda: not bus.servos[3].torque_on, timeout=10)
            harness.spin_for(0.3)
            assert not bus.servos[3].torque_on and bus.joints()[2] < upper + 0.03
            assert bus.servos[1].torque_on and bus.servos[2].torque_on and bus.servos[4].torque_on
        finally:
            commander.velocity = {'left': None, 'right': None}
            proc.send_signal(signal.SIGINT)
            code, out = finish(proc)
    assert code == 0, out
    limit = round(0.3 / VELOCITY_UNIT)
    assert all(abs(e['values']['goal_velocity']) <= limit for i in (1, 2, 3, 4) for e in goal_writes(bus, i))
    assert any(abs(e['values']['goal_velocity']) == limit for e in goal_writes(bus, 1))
    assert all(e['error'] == 0 for e in bus.log.entries)
    assert '6 dropped' in out and 'servo 3 at its joint limit' in out, out


@pytest.mark.parametrize('fault, servo, said', [
    ('silent', 3, 'servo 3 stopped answering'),
    ('overload', 4, 'servo 4 reports a hardware error: overload (status 0x20)')])
def test_one_servos_fault_stops_the_driver_with_torque_off_on_all_four(tmp_path, ros, fault, servo, said):
    harness, commander = ros
    faults = Faults(silent_after={servo: 0.5}) if fault == 'silent' else Faults(overload_after={servo: 0.5})
    with emulated_head(tmp_path, faults=faults) as (bus, port):
        proc = start_driver(port, *HEAD_ARGS, domain=harness.context.get_domain_id())
        commander.velocity = {'left': [0.1, 0.1], 'right': [0.1, -0.1]}
        assert harness.spin_until(lambda: proc.poll() is not None, timeout=60), finish(proc)[1]
        code, out = finish(proc)
        commander.velocity = {'left': None, 'right': None}
        failed_at = bus.first_torque_on + 0.5
    assert code == 1, out
    assert said in out, out
    others = [i for i in (1, 2, 3, 4) if i != servo]
    for servo_id in others:
        assert torque_writes(bus, servo_id, 0, after=failed_at), f'servo {servo_id} was left with torque on'
        assert not bus.servos[servo_id].torque_on


def test_an_emulated_head_of_flexible_rods_that_stop_each_other_is_refused_with_the_reason(tmp_path):
    import os
    import subprocess
    import sys
    from test_dynamixel import ROOT
    env = {**os.environ, 'ROS_DOMAIN_ID': str(unique_domain_id())}
    done = subprocess.run([sys.executable, '-m', 'sim_bridge.emulator_node', '--ros-args', '-p', 'head:=pair',
                           '-p', 'shaft:=flexible', '-p', 'shafts:=obstacles', '-p', 'ids:=[1, 2, 3, 4]',
                           '-p', 'zero_offsets:=[2048, 1024, 2048, 1024]', '-p', 'directions:=[1, -1, 1, -1]',
                           '-p', f'link:={tmp_path / "bus"}'],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stdout + done.stderr
    assert 'shafts' in done.stderr and 'flexible rods stopping each other are not modelled' in done.stderr
    assert not (tmp_path / 'bus').exists()                   # no bus was opened
