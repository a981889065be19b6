"""dynamixel_node (the real driver, dynamixel-sdk) against the emulated Dynamixel bus on a pseudo-terminal.

The emulator (sim_bridge.dynamixel_emulator) is the test equipment: its framing, stuffing and
CRC are its own, checked here against the packets printed in the ROBOTIS protocol 2.0 manual,
and it logs every write that reaches a servo. It runs in this process (a thread, reading its
world and log is reading the equipment); the driver runs as its own process, as on a robot.
"""
from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager

import numpy as np
import pytest

from sim_bridge.dynamixel_emulator import (ACCESS_ERROR, ALERT, CRC_ERROR, DATA_LIMIT_ERROR, DATA_RANGE_ERROR, PING, READ,
                                           STATUS, TICK_S, VELOCITY_UNIT, WRITE, EmulatedAntennaBus, EmulatedServo, Faults,
                                           PacketReader, WriteLog, crc16, packet, status_packet, stuff, unstuff)
from sim_bridge.simulated_antenna import SimulatedAntenna

pytest.importorskip('rclpy')
pytest.importorskip('dynamixel_sdk')

from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from contour_net.nodes.node_shell import CONTROL_QOS  # noqa: E402
from contour_net.nodes.testing import RosHarness, unique_domain_id  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MOUNTS = [(1, 2048, 1), (2, 1024, -1)]          # id, zero, direction: the emulator's and the driver's
# The driver's own error_timeout (0.5 s, as on a real bus) rides out the emulator's misses
# under load too: one rule for both.
DRIVER_MOUNT_ARGS = ['-p', 'zero_offsets:=[2048, 1024]', '-p', 'directions:=[1, -1]']


# --- the test equipment itself, against the manual ---------------------------------------------

def test_emulator_packets_are_the_ones_the_protocol_manual_prints():
    # ROBOTIS e-Manual, protocol 2.0, "Ping": instruction to ID 1 and the status of an XM430-W210
    assert packet(1, PING) == bytes.fromhex('ff ff fd 00 01 03 00 01 19 4e')
    assert status_packet(1, 0, bytes([0x06, 0x04, 0x26])) == bytes.fromhex('ff ff fd 00 01 07 00 55 00 06 04 26 65 5d')
    assert crc16(bytes.fromhex('ff ff fd 00 01 03 00 01')) == 0x4E19
    # byte stuffing: FF FF FD in the parameters gets an FD, counted in the length, and comes out again
    params = bytes([0x74, 0x00, 0xFF, 0xFF, 0xFD, 0x01])
    raw = packet(1, WRITE, params)
    assert stuff(params) == bytes([0x74, 0x00, 0xFF, 0xFF, 0xFD, 0xFD, 0x01]) and unstuff(stuff(params)) == params
    assert int.from_bytes(raw[5:7], 'little') == 1 + 7 + 2
    [got] = PacketReader().feed(b'\x00\xff' + raw)             # garbage before the header is skipped
    assert (got.servo_id, got.instruction, got.params, got.crc_ok) == (1, WRITE, params, True)


def test_emulated_servo_answers_as_an_x_series_does():
    with SimulatedAntenna(3, 'cube', 1, TICK_S) as antenna:
        bus = EmulatedAntennaBus(antenna, [EmulatedServo(*m) for m in MOUNTS])

        def ask(servo_id, instruction, params=b''):
            [received] = PacketReader().feed(packet(servo_id, instruction, params))
            replies = bus.handle(received)
            return [PacketReader().feed(r)[0] for r in replies]

        [ping] = ask(1, PING)
        assert ping.instruction == STATUS and ping.params == bytes([0, 0xFC, 0x03, 48])   # XM430-W350 = 1020
        assert ask(3, PING) == []                                                       # nobody there
        [mode] = ask(1, READ, bytes([11, 0, 1, 0]))
        assert mode.params == bytes([0, 3])                                             # position mode at power-up
        assert ask(1, WRITE, bytes([64, 0, 1]))[0].params == bytes([0])                 # torque on
        assert ask(1, WRITE, bytes([11, 0, 1]))[0].params == bytes([ACCESS_ERROR])      # EEPROM locked with torque on
        too_fast = (201).to_bytes(4, 'little')                                          # Velocity Limit is 200
        assert ask(1, WRITE, bytes([104, 0]) + too_fast)[0].params == bytes([DATA_LIMIT_ERROR])
        corrupt = bytearray(packet(1, PING))
        corrupt[-1] ^= 0xFF
        [bad] = PacketReader().feed(bytes(corrupt))
        assert PacketReader().feed(bus.handle(bad)[0])[0].params == bytes([CRC_ERROR])
        servo = bus.servos[1]
        servo.set('hardware_error_status', 0x20)
        assert ask(1, PING)[0].params[0] == ALERT                                       # the alert bit on every status


def test_emulated_bus_watchdog_stops_a_servo_left_unheard_as_the_manual_describes():
    # ROBOTIS e-Manual, Bus Watchdog (98): velocity mode, torque on, a goal; armed, then silence
    # longer than the setting stops the servo, latches -1 and makes goals read-only until 0.
    with SimulatedAntenna(3, 'cube', 1, TICK_S) as antenna:
        bus = EmulatedAntennaBus(antenna, [EmulatedServo(*m) for m in MOUNTS])

        def ask(instruction, params=b''):
            [received] = PacketReader().feed(packet(1, instruction, params))
            replies = bus.handle(received)
            return PacketReader().feed(replies[0])[0].params if replies else None

        servo = bus.servos[1]
        ask(WRITE, bytes([11, 0, 1]))                                        # velocity mode
        ask(WRITE, bytes([64, 0, 1]))                                        # torque on
        assert ask(WRITE, bytes([104, 0]) + (50).to_bytes(4, 'little')) == bytes([0])
        assert ask(WRITE, bytes([98, 0, 0xFF])) == bytes([DATA_LIMIT_ERROR])   # -1 is the servo's to set
        assert ask(WRITE, bytes([98, 0, 5])) == bytes([0])                   # 5 x 20 ms
        heard = servo.heard_s
        assert servo.get('goal_velocity') == 50 and servo.get('bus_watchdog') == 5
        assert not servo.watch(heard + 0.099) and servo.get('goal_velocity') == 50
        assert servo.watch(heard + 0.101)                                     # the servo's own timer
        assert servo.get('goal_velocity') == 0 and servo.get('bus_watchdog') == -1
        assert bus.goal_velocity()[0] == 0.0
        assert ask(WRITE, bytes([104, 0]) + (150).to_bytes(4, 'little')) == bytes([DATA_RANGE_ERROR])
        assert ask(READ, bytes([98, 0, 1, 0])) == bytes([0, 0xFF])            # read back: -1
        assert ask(WRITE, bytes([98, 0, 0])) == bytes([0])                   # cleared
        assert ask(WRITE, bytes([104, 0]) + (150).to_bytes(4, 'little')) == bytes([0])
        assert servo.get('goal_velocity') == 150
        assert not servo.watch(servo.heard_s + 10.0)                          # 0: disarmed
        ask(WRITE, bytes([98, 0, 5]))
        ask(WRITE, bytes([64, 0, 0]))                                        # torque off: not watched
        assert not servo.watch(servo.heard_s + 10.0) and servo.get('bus_watchdog') == 5
        # a packet after a long silence finds the watchdog fired before it: its goal is refused
        ask(WRITE, bytes([64, 0, 1]))
        servo.heard_s -= 0.2
        assert ask(WRITE, bytes([104, 0]) + (20).to_bytes(4, 'little')) == bytes([DATA_RANGE_ERROR])


# --- the driver on the emulated bus -------------------------------------------------------------

@contextmanager
def emulated_bus(tmp_path, faults=Faults(), shape='cube', seed=1, world=None, mounts=MOUNTS):
    """The emulated bus on a pty in this process: ``mounts``' servos moving ``world`` (by default
    one antenna against ``shape``, with 4 s of free motion first)."""
    antenna = world or SimulatedAntenna(3, shape, seed, TICK_S, free_start_s=4.0)
    bus = EmulatedAntennaBus(antenna, [EmulatedServo(*m) for m in mounts], faults=faults, log=WriteLog(None), seed=seed)
    port = bus.open(str(tmp_path / 'bus'))
    bus.start()
    try:
        yield bus, port
    finally:
        bus.stop(linger_s=3.0)
        antenna.close()


def start_driver(port, *params, domain):
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain), 'PYTHONUNBUFFERED': '1', 'RCUTILS_LOGGING_BUFFERED_STREAM': '0'}
    return subprocess.Popen([sys.executable, '-m', 'contour_net.nodes.dynamixel_node', '--ros-args',
                             '-p', f'port:={port}', *DRIVER_MOUNT_ARGS, *params],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


class Commander(Node):
    """Sends joint velocity commands at 50 Hz while ``velocity`` is set; records joint states."""

    def __init__(self, context):
        super().__init__('commander', context=context)
        self.velocity = None
        self.states = []
        self.sent = 0
        self.pub = self.create_publisher(JointState, 'antenna/joint_commands', CONTROL_QOS)
        self.create_subscription(JointState, 'antenna/joint_states', self.states.append, CONTROL_QOS)
        self.create_timer(0.02, self._send)

    def send(self, velocity, names=('alpha', 'beta')):
        self.pub.publish(JointState(name=list(names), velocity=list(velocity)))
        self.sent += 1

    def _send(self):
        if self.velocity is not None:
            self.send(self.velocity)


@pytest.fixture
def ros():
    harness = RosHarness(domain_id=unique_domain_id())
    commander = harness.add_node(Commander(harness.context))
    yield harness, commander
    harness.close()


def finish(proc, timeout=15.0):
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return proc.returncode, out


def torque_writes(bus, servo_id, value, after=0.0):
    return [e for e in bus.log.entries if e['id'] == servo_id and e['values'].get('torque_enable') == value
            and e['t'] >= after and e['error'] == 0]


def goal_writes(bus, servo_id, after=0.0):
    return [e for e in bus.log.entries if e['id'] == servo_id and 'goal_velocity' in e['values'] and e['t'] >= after]


def test_joint_states_are_the_worlds_joints_and_a_command_moves_them_its_way(tmp_path, ros):
    harness, commander = ros
    with emulated_bus(tmp_path) as (bus, port):
        proc = start_driver(port, domain=harness.context.get_domain_id())
        try:
            assert harness.spin_until(lambda: len(commander.states) >= 5, timeout=60), finish(proc)[1]
            msg = commander.states[-1]
            assert list(msg.name) == ['alpha', 'beta']
            truth = bus.antenna.frame.joints                       # the world's angles, independently
            assert np.allclose(msg.position, truth, atol=0.01), (list(msg.position), truth)
            commander.velocity = [0.2, -0.1]
            assert harness.spin_until(lambda: bus.servos[1].torque_on and bus.servos[2].torque_on, timeout=30)
            start = bus.antenna.frame.joints.copy()
            assert harness.spin_until(lambda: abs(bus.antenna.frame.joints[0] - start[0]) > 0.1, timeout=30)
            moved = bus.antenna.frame.joints - start
            assert moved[0] > 0 and moved[1] < 0 and abs(moved[1] / moved[0] + 0.5) < 0.2   # alpha up, beta down, 2:1
            late = commander.states[-1]
            assert np.allclose(late.velocity, [0.2, -0.1], atol=2.5 * VELOCITY_UNIT), list(late.velocity)
            assert np.allclose(late.position, bus.antenna.frame.joints, atol=0.02)
            # servo 2 turns the other way: its Goal Velocity is positive for a negative beta
            assert goal_writes(bus, 2)[-1]['values']['goal_velocity'] == round(0.1 / VELOCITY_UNIT)
        finally:
            commander.velocity = None
            proc.send_signal(signal.SIGINT)
            code, out = finish(proc)
    assert code == 0, out


def test_sigint_turns_torque_off_on_both_servos_within_100_ms(tmp_path, ros):
    harness, commander = ros
    with emulated_bus(tmp_path) as (bus, port):
        proc = start_driver(port, domain=harness.context.get_domain_id())
        commander.velocity = [0.1, 0.1]
        assert harness.spin_until(lambda: bus.servos[1].torque_on and bus.servos[2].torque_on, timeout=60), \
            finish(proc)[1]
        harness.spin_for(0.3)
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        harness.spin_until(lambda: proc.poll() is not None, timeout=10)
        code, out = finish(proc)
        commander.velocity = None
    assert code == 0, out
    for servo_id in (1, 2):
        off = torque_writes(bus, servo_id, 0, after=sent)
        assert off, f'no torque off on servo {servo_id}:\n{out}'
        assert off[0]['t'] - sent <= 0.100, f'servo {servo_id} torque off {off[0]["t"] - sent:.3f} s after SIGINT'
        assert not bus.servos[servo_id].torque_on
    assert 'torque off on servos [1, 2]' in out


def watchdog_stops(bus, servo_id):
    return [e for e in bus.log.entries if e['id'] == servo_id and e['via'] == 'bus_watchdog'
            and e['values'].get('goal_velocity') == 0]


def test_a_killed_driver_leaves_servos_that_stop_by_their_own_watchdog_and_the_next_driver_clears_it(tmp_path, ros):
    # SIGKILL: no handler runs, nothing turns torque off. The servos' own Bus Watchdog (0.1 s)
    # stops them; the next driver must clear its latched -1, or every goal it sends is refused.
    harness, commander = ros
    with emulated_bus(tmp_path) as (bus, port):
        proc = start_driver(port, '-p', 'bus_watchdog:=0.1', domain=harness.context.get_domain_id())
        commander.velocity = [0.2, 0.1]
        assert harness.spin_until(lambda: abs(bus.velocity).min() > 0.05, timeout=60), finish(proc)[1]
        assert all(bus.servos[i].get('bus_watchdog') == 5 for i in (1, 2))
        starved = bus.starved
        proc.kill()
        proc.wait(timeout=10)
        last = {i: bus.servos[i].heard_s for i in (1, 2)}       # nothing speaks after the kill
        assert harness.spin_until(lambda: all(watchdog_stops(bus, i) for i in (1, 2)), timeout=10)
        for servo_id in (1, 2):
            stopped = watchdog_stops(bus, servo_id)[0]['t'] - last[servo_id]
            # a servo's own timer: never before its 0.1 s, and soon after, unless the host held the
            # emulator's thread (the servos' clock) for longer than its physics may fall behind
            assert stopped >= 0.1, f'servo {servo_id} stopped {stopped:.3f} s after the last packet'
            assert stopped <= 0.6 or bus.starved > starved, \
                f'servo {servo_id} stopped {stopped:.3f} s after the last packet, the emulator not held up'
            assert bus.servos[servo_id].get('bus_watchdog') == -1
        assert harness.spin_until(lambda: abs(bus.velocity).max() < 1e-3, timeout=10), bus.velocity
        commander.velocity = None
        proc = start_driver(port, '-p', 'bus_watchdog:=0.1', domain=harness.context.get_domain_id())
        try:
            commander.velocity = [-0.2, 0.0]
            assert harness.spin_until(lambda: bus.velocity[0] < -0.05, timeout=60), finish(proc)[1]
            assert all(bus.servos[i].get('bus_watchdog') == 5 for i in (1, 2))
        finally:
            commander.velocity = None
            proc.send_signal(signal.SIGINT)
            code, out = finish(proc)
    assert code == 0, out
    assert all(bus.servos[i].get('bus_watchdog') == 0 and not bus.servos[i].torque_on for i in (1, 2)), out


def test_a_stalled_driver_finds_the_servos_its_silence_stopped_and_re_arms_them(tmp_path, ros):
    harness, commander = ros
    with emulated_bus(tmp_path) as (bus, port):
        proc = start_driver(port, '-p', 'bus_watchdog:=0.1', domain=harness.context.get_domain_id())
        try:
            commander.velocity = [0.2, 0.0]
            assert harness.spin_until(lambda: bus.velocity[0] > 0.05, timeout=60), finish(proc)[1]
            proc.send_signal(signal.SIGSTOP)                    # the driver stalls (swapped out, a GC ...)
            stalled = time.monotonic()
            assert harness.spin_until(lambda: watchdog_stops(bus, 1), timeout=10)
            harness.spin_for(0.2)
            proc.send_signal(signal.SIGCONT)
            assert harness.spin_until(
                lambda: any(e['error'] == 0 and e['values']['goal_velocity'] > 0 for e in goal_writes(bus, 1, stalled)),
                timeout=30), 'no goal taken after the stall'
            assert harness.spin_until(lambda: bus.velocity[0] > 0.05, timeout=30)
            assert bus.servos[1].get('bus_watchdog') == 5
        finally:
            commander.velocity = None
            proc.send_signal(signal.SIGCONT)
            proc.send_signal(signal.SIGINT)
            code, out = finish(proc)
    assert code == 0, out
    assert re.search(r'servos \[1, 2\] had stopped by their bus watchdog \(0.1 s\)', out), out


def test_the_command_watchdog_turns_torque_off_and_the_next_command_turns_it_on(tmp_path, ros):
    harness, commander = ros
    with emulated_bus(tmp_path) as (bus, port):
        proc = start_driver(port, '-p', 'command_timeout:=0.2', domain=harness.context.get_domain_id())
        try:
            commander.velocity = [0.1, 0.0]
            assert harness.spin_until(lambda: bus.servos[1].torque_on, timeout=60), finish(proc)[1]
            harness.spin_for(0.3)
            commander.velocity = None
            last = time.monotonic()                 # no command after this (the timer sends no more)
            assert harness.spin_until(lambda: not bus.servos[1].torque_on and not bus.servos[2].torque_on, timeout=10)
            for servo_id in (1, 2):
                off = torque_writes(bus, servo_id, 0, after=last)[0]['t']
                assert off - (last + 0.2) <= 0.100, f'torque off {off - last:.3f} s after the last command'
            assert goal_writes(bus, 1)[-1]['values']['goal_velocity'] == 0
            commander.velocity = [0.1, 0.0]
            assert harness.spin_until(lambda: bus.servos[1].torque_on, timeout=10)
        finally:
            commander.velocity = None
            proc.send_signal(signal.SIGINT)
            code, out = finish(proc)
    assert code == 0, out
    assert 'no command for' in out and 'commands resumed: torque on' in out


def test_with_write_at_after_read_commands_reach_the_bus_once_a_period_right_after_its_read(tmp_path, ros):
    """write_at: after_read: a driver at 5 Hz under commands at 50 Hz writes the newest once a period,
    with its read (the joint state it publishes just before), not each as it comes. The periods are
    the bus's own Sync Reads, timed on the clock of its write log: how late the joint states reach
    this process (a loaded host delivers them in bursts) does not count."""
    harness, commander = ros
    with emulated_bus(tmp_path) as (bus, port):
        proc = start_driver(port, '-p', 'rate:=5.0', '-p', 'bus_watchdog:=0.5', '-p', 'write_at:=after_read',
                            domain=harness.context.get_domain_id())
        try:
            commander.velocity = [0.1, 0.05]
            assert harness.spin_until(lambda: bus.servos[1].torque_on, timeout=60), finish(proc)[1]
            first, sent = len(bus.sync_reads), commander.sent
            assert harness.spin_until(lambda: len(bus.sync_reads) >= first + 7, timeout=30)
            reads = bus.sync_reads[first:first + 7]                 # six periods between the first and the last
            writes = [w for w in goal_writes(bus, 1, after=reads[0]) if w['t'] <= reads[-1]]
            assert commander.sent - sent >= 4 * 6                   # ten commands a period came
            per_period = np.histogram([w['t'] for w in writes], bins=reads)[0]
            assert per_period.max() <= 1 and per_period.sum() >= 5, (per_period.tolist(), np.diff(reads).round(3).tolist())
            assert writes[-1]['values']['goal_velocity'] == round(0.1 / VELOCITY_UNIT)
        finally:
            commander.velocity = None
            proc.send_signal(signal.SIGINT)
            code, out = finish(proc)
    assert code == 0, out


def test_nan_wrong_and_excessive_commands_never_reach_the_bus(tmp_path, ros):
    harness, commander = ros
    with emulated_bus(tmp_path) as (bus, port):
        proc = start_driver(port, '-p', 'max_joint_velocity:=0.3', domain=harness.context.get_domain_id())
        try:
            assert harness.spin_until(lambda: len(commander.states) >= 2, timeout=60), finish(proc)[1]
            start, before_bad = len(bus.log.entries), time.monotonic()
            bad = [([math.nan, 0.1], ('alpha', 'beta')), ([math.inf, 0.1], ('alpha', 'beta')),
                   ([0.1], ('alpha', 'beta')), ([0.1, 0.1, 0.1], ('alpha', 'beta', 'gamma')),
                   ([0.1, 0.1], ('alpha', 'delta'))]
            for velocity, names in bad:
                commander.send(velocity, names)
            commander.send([0.05, 0.05])            # a good one after them: everything before it has been handled
            assert harness.spin_until(lambda: goal_writes(bus, 1, after=before_bad), timeout=10)
            first = goal_writes(bus, 1, after=before_bad)[0]['values']['goal_velocity']
            assert first == round(0.05 / VELOCITY_UNIT)          # the good command was the first to reach the bus
            commander.send([50.0, -50.0])           # clamped to 0.3 rad/s
            harness.spin_for(0.3)
        finally:
            proc.send_signal(signal.SIGINT)
            code, out = finish(proc)
    assert code == 0, out
    limit = round(0.3 / VELOCITY_UNIT)
    writes = [e for e in bus.log.entries[start:] if 'goal_velocity' in e['values']]
    assert writes and all(abs(e['values']['goal_velocity']) <= limit for e in writes)
    assert any(abs(e['values']['goal_velocity']) == limit for e in writes)                   # the clamp, not a drop
    assert all(e['error'] == 0 for e in bus.log.entries)                                      # nothing refused either
    assert out.count('dropped a command') >= 1 and '5 dropped' in out, out


def test_a_joint_at_its_limit_is_not_driven_further_and_loses_torque(tmp_path, ros):
    harness, commander = ros
    with emulated_bus(tmp_path) as (bus, port):
        upper = float(bus.antenna.frame.joints[0]) + 0.08
        proc = start_driver(port, '-p', f'joint_upper:=[{upper}, 1.0]', domain=harness.context.get_domain_id())
        try:
            commander.velocity = [0.3, 0.0]
            assert harness.spin_until(lambda: bus.servos[1].torque_on, timeout=60), finish(proc)[1]
            assert harness.spin_until(lambda: not bus.servos[1].torque_on, timeout=10)
            stopped = torque_writes(bus, 1, 0)[-1]['t']
            harness.spin_for(0.5)                   # commands keep pushing outward
            assert not bus.servos[1].torque_on
            assert bus.antenna.frame.joints[0] < upper + 0.03                     # one period's travel at most
            assert all(e['values']['goal_velocity'] == 0 for e in goal_writes(bus, 1, after=stopped))
            commander.velocity = [-0.3, 0.0]        # back inside: torque on, motion allowed
            assert harness.spin_until(lambda: bus.servos[1].torque_on and bus.antenna.frame.joints[0] < upper - 0.05,
                                      timeout=10)
        finally:
            commander.velocity = None
            proc.send_signal(signal.SIGINT)
            code, out = finish(proc)
    assert code == 0, out
    assert 'servo 1 at its joint limit' in out


def test_a_servo_that_stops_answering_ends_the_driver_with_the_others_torque_off(tmp_path, ros):
    harness, commander = ros
    with emulated_bus(tmp_path, faults=Faults(silent_after={2: 0.5})) as (bus, port):
        proc = start_driver(port, domain=harness.context.get_domain_id())
        commander.velocity = [0.1, 0.1]
        assert harness.spin_until(lambda: proc.poll() is not None, timeout=60), finish(proc)[1]
        code, out = finish(proc)
        commander.velocity = None
        silent_since = bus.first_torque_on + 0.5
    assert code == 1, out
    assert 'servo 2 stopped answering' in out, out
    assert torque_writes(bus, 1, 0, after=silent_since), 'servo 1 was left with torque on'
    assert not bus.servos[1].torque_on


def test_a_hardware_error_names_the_servo_and_its_bits_and_turns_the_other_off(tmp_path, ros):
    harness, commander = ros
    with emulated_bus(tmp_path, faults=Faults(overload_after={1: 0.5})) as (bus, port):
        proc = start_driver(port, domain=harness.context.get_domain_id())
        commander.velocity = [0.1, 0.1]
        assert harness.spin_until(lambda: proc.poll() is not None, timeout=60), finish(proc)[1]
        code, out = finish(proc)
        commander.velocity = None
    assert code == 1, out
    assert 'servo 1 reports a hardware error: overload (status 0x20)' in out, out
    assert torque_writes(bus, 1, 0, after=bus.first_torque_on + 0.5), 'the failed servo was not told torque off'
    assert torque_writes(bus, 2, 0, after=bus.first_torque_on + 0.5) and not bus.servos[2].torque_on


@pytest.mark.parametrize('burst, survives', [(0.25, True), (1.2, False)])
def test_a_burst_of_lost_statuses_is_ridden_out_within_error_timeout_and_ends_the_driver_beyond(
        tmp_path, ros, burst, survives):
    """Servo 2 goes silent for ``burst`` seconds, 1 s after torque on; error_timeout is 0.5 s."""
    harness, commander = ros
    with emulated_bus(tmp_path, faults=Faults(silent_after={2: 1.0}, silent_for={2: burst})) as (bus, port):
        proc = start_driver(port, domain=harness.context.get_domain_id())
        commander.velocity = [0.1, 0.1]
        assert harness.spin_until(lambda: bus.first_torque_on is not None, timeout=60), finish(proc)[1]
        back = bus.first_torque_on + 1.0 + burst
        if survives:       # joint states flow again after the burst and the driver runs on
            assert harness.spin_until(lambda: time.monotonic() > back + 1.0 and len(commander.states) > 0
                                      and commander.states[-1].header.stamp.sec > 0, timeout=60)
            count = len(commander.states)
            assert harness.spin_until(lambda: len(commander.states) > count + 20, timeout=30), 'no joint states'
            assert proc.poll() is None
            commander.velocity = None
            proc.send_signal(signal.SIGINT)
        else:
            assert harness.spin_until(lambda: proc.poll() is not None, timeout=60), finish(proc)[1]
        code, out = finish(proc)
        commander.velocity = None
    missed = int(re.search(r'(\d+) reads missed', out).group(1))
    assert missed >= 3, out                                   # the burst was seen, not slept through
    if survives:
        assert code == 0 and 'stopped answering' not in out, out
    else:
        assert code == 1, out
        assert re.search(r'servo 2 stopped answering \(no answer for 0\.5\d s, error_timeout 0\.5 s\)', out), out
        assert torque_writes(bus, 1, 0, after=bus.first_torque_on + 1.0), 'servo 1 was left with torque on'


def drive_both_then_stop(harness, commander, port, in_start_up, bus, states_after_torque=0):
    """The driver on a faulty bus: started, ``in_start_up()`` true by its first joint state (the
    fault met as arranged), both joints commanded until both servos have torque and
    ``states_after_torque`` more joint states came, then SIGINT: (exit code, output)."""
    proc = start_driver(port, domain=harness.context.get_domain_id())
    try:
        assert harness.spin_until(lambda: len(commander.states) >= 1, timeout=60), finish(proc)[1]
        assert in_start_up()
        commander.velocity = [0.1, 0.1]
        assert harness.spin_until(lambda: bus.servos[1].torque_on and bus.servos[2].torque_on, timeout=30)
        count = len(commander.states)
        assert harness.spin_until(lambda: len(commander.states) > count + states_after_torque, timeout=30), \
            'no joint states'
        assert proc.poll() is None
    finally:
        commander.velocity = None
        proc.send_signal(signal.SIGINT)
        code, out = finish(proc)
    return code, out


def test_a_bus_that_loses_every_third_status_from_power_on_is_ridden_out_start_up_included(tmp_path, ros):
    """Servo 1 loses every third status from its first ping on: its third (the operating-mode
    write of the start-up) among them. Each lost status of a ping, read or write is asked
    again within error_timeout and each lost sync-read status is a missed read, so the driver
    starts, drives both servos and stops cleanly (before, one lost start-up status refused it)."""
    harness, commander = ros
    with emulated_bus(tmp_path, faults=Faults(lose_every={1: 3})) as (bus, port):
        code, out = drive_both_then_stop(harness, commander, port, lambda: bus.faults.statuses_lost[1] >= 1,
                                         bus, states_after_torque=50)
    assert code == 0 and 'stopped answering' not in out, out
    asked_again = int(re.search(r'(\d+) statuses lost and asked again', out).group(1))
    missed = int(re.search(r'(\d+) reads missed', out).group(1))
    assert asked_again >= 1 and missed >= 10, out                    # both kinds of loss were met
    assert bus.faults.statuses_lost[1] >= 3 and 2 not in bus.faults.statuses_lost
    assert not bus.servos[1].torque_on and not bus.servos[2].torque_on


def test_an_overload_is_cleared_by_a_reboot_and_torque_waits_for_a_fresh_command(tmp_path, ros):
    harness, commander = ros
    with emulated_bus(tmp_path, faults=Faults(overload_after={1: 0.5})) as (bus, port):
        proc = start_driver(port, '-p', 'reboot_on_hardware_error:=true', domain=harness.context.get_domain_id())
        commander.velocity = [0.1, 0.1]
        assert harness.spin_until(lambda: bus.first_torque_on is not None, timeout=60), finish(proc)[1]
        # the overload latches (the servo turns its own torque off); only a REBOOT clears it, and
        # the commands that keep coming turn torque on again
        assert harness.spin_until(lambda: 1 in bus.faults.overloaded and not bus.servos[1].get('hardware_error_status')
                                  and bus.servos[1].torque_on, timeout=30), finish(proc)[1]
        assert proc.poll() is None
        commander.velocity = None
        proc.send_signal(signal.SIGINT)
        code, out = finish(proc)
    assert code == 0, out
    assert re.search(r'servo 1 reports a hardware error: overload \(status 0x20\); torque off on servos \[.*\], '
                     r'servo 1 rebooted \(1 of 3 in 300 s\)', out), out
    assert '1 reboots' in out
    latched = bus.first_torque_on + 0.5
    # torque went off on both after the error, and came back on only after it (a fresh command)
    assert torque_writes(bus, 2, 0, after=latched) and torque_writes(bus, 1, 1, after=latched)
    off_2 = min(e['t'] for e in torque_writes(bus, 2, 0, after=latched))
    assert min(e['t'] for e in torque_writes(bus, 1, 1, after=latched)) > off_2


def test_a_status_that_comes_late_is_not_taken_for_the_next_answer_to_the_drivers_harm(tmp_path, ros):
    """Servo 1 sends every third status of its own late, after its retry's: its third (the
    operating-mode write) comes just before the answer to the velocity-limit read, a status with
    no parameters where four bytes were asked for, which dynamixel-sdk indexes past its end. The
    driver takes it for a lost status and asks again: it starts, drives both servos and stops
    cleanly (before, the start-up died with an IndexError, as one of 20 HIL runs did)."""
    harness, commander = ros
    with emulated_bus(tmp_path, faults=Faults(late_every={1: 3})) as (bus, port):
        code, out = drive_both_then_stop(harness, commander, port, lambda: bus.faults.statuses_late[1] >= 1, bus)
    assert code == 0 and 'Traceback' not in out, out
    assert int(re.search(r'(\d+) statuses lost and asked again', out).group(1)) >= 1, out
    assert not bus.servos[1].torque_on and not bus.servos[2].torque_on


def test_latency_timer_above_1_ms_is_warned_with_the_fix(tmp_path):
    from contour_net.hardware.dynamixel import latency_timer_warning
    devices = tmp_path / 'sys' / 'bus' / 'usb-serial' / 'devices' / 'ttyUSB0'
    devices.mkdir(parents=True)
    (tmp_path / 'dev').mkdir()
    port = tmp_path / 'dev' / 'ttyUSB0'
    port.write_text('')
    link = tmp_path / 'dev' / 'u2d2'                          # a udev symlink names the adapter
    link.symlink_to(port)
    (devices / 'latency_timer').write_text('16\n')
    warning = latency_timer_warning(str(link), sysfs=tmp_path / 'sys')
    assert 'latency_timer is 16 ms' in warning and f'echo 1 | sudo tee {devices / "latency_timer"}' in warning
    (devices / 'latency_timer').write_text('1\n')
    assert latency_timer_warning(str(link), sysfs=tmp_path / 'sys') is None
    assert latency_timer_warning(str(tmp_path / 'dev' / 'ttyACM0'), sysfs=tmp_path / 'sys') is None   # no such file


def test_reboots_are_bounded_in_their_window():
    from contour_net.hardware.dynamixel import RebootBudget
    budget = RebootBudget(3, 300.0)
    assert [budget.take(t) for t in (0.0, 10.0, 20.0, 30.0)] == [True, True, True, False]
    assert budget.take(299.0) is False and budget.take(300.5) is True    # the first has left the window


@pytest.mark.parametrize('case', ['no port', 'no port within port_wait', 'no servo'])
def test_a_missing_port_or_servo_is_refused_at_start(tmp_path, case):
    with emulated_bus(tmp_path) as (bus, port):
        if case == 'no port':
            proc = start_driver(str(tmp_path / 'nothing_here'), domain=unique_domain_id())
            expected = f'cannot open port {tmp_path / "nothing_here"}'
        elif case == 'no port within port_wait':
            proc = start_driver(str(tmp_path / 'nothing_here'), '-p', 'port_wait:=0.3', domain=unique_domain_id())
            expected = f'port {tmp_path / "nothing_here"} did not appear within port_wait 0.3 s'
        else:
            proc = start_driver(port, '-p', 'ids:=[1, 3]', domain=unique_domain_id())
            expected = 'servo 3 does not answer'
        code, out = finish(proc, timeout=60)
        if case == 'no servo':
            assert not bus.servos[1].torque_on                 # servo 1 was found, configured, left off
    assert code == 2, out
    assert 'refused to start' in out and expected in out, out


def test_with_port_wait_the_driver_opens_a_port_that_appears_after_it_started(tmp_path):
    """The emulated systems start the emulator and the driver at once: the driver waits for the
    emulator's link, then finds both servos and runs; Ctrl-C ends it with 0 and torque off."""
    import queue
    proc = start_driver(str(tmp_path / 'bus'), '-p', 'port_wait:=30.0', domain=unique_domain_id())
    lines = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in proc.stdout], daemon=True).start()

    def line_with(text, timeout=60.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = lines.get(timeout=0.5)
            except queue.Empty:
                if proc.poll() is not None:
                    return None
                continue
            if text in line:
                return line
        return None

    try:
        assert line_with(f'waiting up to 30 s for {tmp_path / "bus"} to appear'), 'the driver did not wait for the port'
        with emulated_bus(tmp_path) as (bus, port):
            assert line_with('torque off until the first command') is not None, 'the driver did not open the late port'
            assert proc.poll() is None
            proc.send_signal(signal.SIGINT)
            code = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 0
    assert not any(servo.torque_on for servo in bus.servos.values())


def test_the_emulated_system_file_senses_contacts_through_the_real_driver_and_stops_clean(tmp_path, ros):
    """`contour-net up config/system_dynamixel_emulated.yaml` as a user runs it: the emulator,
    dynamixel_node, contact_node, cpg_node and classifier_node at real time. The antenna
    runs into the object and contact_node reports it from the motor current (the emulator's
    world says the contact was real); Ctrl-C then ends every node with 0 and torque off.

    The scene is soccer ball 100, which the head found after a 656 ms start-up stall
    (docs/BENCHMARKS.md). Cube 101, used before, is the scene whose search circle, shifted by
    such a stall, passes beside the object for good: the velocity-commanding CPG has no position
    feedback while it searches. That happened in 2 of the last 7 suite runs."""
    from sensor_msgs.msg import Range
    from std_msgs.msg import Bool

    from contour_net.nodes.node_shell import is_touching
    harness, commander = ros
    sensed, true = [], []
    commander.create_subscription(Range, 'antenna/contact', lambda m: sensed.append(is_touching(m)), CONTROL_QOS)
    commander.create_subscription(Bool, 'emulator/true_contact', lambda m: true.append(m.data), CONTROL_QOS)
    link = tmp_path / 'bus'
    env = {**os.environ, 'ROS_DOMAIN_ID': str(harness.context.get_domain_id()), 'PYTHONUNBUFFERED': '1'}
    proc = subprocess.Popen([sys.executable, '-m', 'contour_net', 'up', os.path.join(ROOT, 'config',
                             'system_dynamixel_emulated.yaml'), '-p', 'dynamixel_emulator.shape:=soccer_ball',
                             '-p', 'dynamixel_emulator.seed:=100', '-p', f'dynamixel_emulator.link:={link}',
                             '-p', f'dynamixel_node.port:={link}'],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        got = harness.spin_until(lambda: any(sensed) and any(true) or proc.poll() is not None, timeout=120)
    finally:
        proc.send_signal(signal.SIGINT)
        code, out = finish(proc, timeout=60)
    assert got and any(sensed) and any(true), out
    assert code == 0, out
    assert 'torque off on servos [1, 2]' in out
    assert 'system contour_net_dynamixel_emulated stopped cleanly' in out and 'Traceback' not in out, out


@pytest.mark.parametrize('setting, value, reason', [('directions', '[1, 2]', 'direction must be 1 or -1, got 2'),
                                                    ('ids', '[1, 300]', 'servo id must be 0-252, got 300'),
                                                    ('joint_lower', '[1.5, -1.0]', 'lower < upper'),
                                                    ('bus_watchdog', '3.0', 'out of range Min: 0.0, Max: 2.54'),
                                                    ('bus_watchdog', '0.03', 'must be 0 (off) or at least two periods, '
                                                                             '0.04 s at rate 50 Hz')])
def test_a_mount_or_limit_that_cannot_be_is_refused_naming_its_setting(setting, value, reason):
    proc = start_driver('/nonexistent/ttyUSB9', '-p', f'{setting}:={value}', domain=unique_domain_id())
    code, out = finish(proc, timeout=60)
    assert code == 2 and f"parameter '{setting}'" in out and reason in out, out


def test_the_watchdog_setting_and_the_driver_agree_on_its_range():
    from contour_net.hardware.dynamixel import WATCHDOG_MAX_S, DynamixelAntenna, ServoMount
    from contour_net.nodes.settings import DYNAMIXEL_NODE_SETTINGS
    [spec] = [p for p in DYNAMIXEL_NODE_SETTINGS if p.name == 'bus_watchdog']
    assert spec.high == pytest.approx(WATCHDOG_MAX_S) == 127 * 0.020
    with pytest.raises(ValueError, match='bus watchdog is 0'):
        DynamixelAntenna('/nonexistent', 1000000, [ServoMount(1, 2048, 1), ServoMount(2, 2048, 1)], watchdog_s=2.6)
    bus = DynamixelAntenna('/nonexistent', 1000000, [ServoMount(1, 2048, 1), ServoMount(2, 2048, 1)], watchdog_s=0.05)
    assert bus.watchdog_units == 3                       # rounded up: never shorter than asked


BROKEN_DRIVER = r'''
import sys
from contour_net.nodes.dynamixel_node import DynamixelNode
from contour_net.nodes.node_shell import run

class BrokenDriver(DynamixelNode):
    """The real driver with a bug that strikes once torque is on: a callback raises."""
    def _on_period(self):
        if all(self.bus.torque.values()):
            raise RuntimeError('a bug in a callback')
        super()._on_period()

sys.exit(run(BrokenDriver, sys.argv))
'''


def test_an_exception_in_a_callback_still_leaves_torque_off(tmp_path, ros):
    """Whatever ends the driver: an unexpected exception propagates out of spin (a traceback, a
    non-zero exit), and on its way out the node is destroyed, which turns torque off."""
    harness, commander = ros
    with emulated_bus(tmp_path) as (bus, port):
        env = {**os.environ, 'ROS_DOMAIN_ID': str(harness.context.get_domain_id()), 'PYTHONUNBUFFERED': '1'}
        proc = subprocess.Popen([sys.executable, '-c', BROKEN_DRIVER, '--ros-args', '-p', f'port:={port}',
                                 *DRIVER_MOUNT_ARGS], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
        commander.velocity = [0.1, 0.1]
        assert harness.spin_until(lambda: proc.poll() is not None, timeout=60)
        code, out = finish(proc)
        commander.velocity = None
        on = max(e['t'] for e in bus.log.entries if e['values'].get('torque_enable') == 1)
    assert code != 0 and 'a bug in a callback' in out, out
    for servo_id in (1, 2):
        assert torque_writes(bus, servo_id, 0, after=on), f'servo {servo_id} left with torque on:\n{out}'
        assert not bus.servos[servo_id].torque_on


# --- servo models --------------------------------------------------------------------------------

class HeldCurrentBus(EmulatedAntennaBus):
    """The emulated bus with its motor currents held at known values (the servos still answer)."""
    HELD = np.array([0.5, -0.8])                    # A

    def tick(self) -> None:
        with self._lock:
            self.current = self.HELD.copy()
            self._sync_present()


@pytest.mark.parametrize('model, unit', [('XM430-W350', 2.69e-3), ('XH430-W350', 1.34e-3), ('XL430-W250', None)])
def test_each_model_reads_in_its_own_current_unit_and_a_load_servo_gives_no_current(tmp_path, model, unit):
    from contour_net.hardware.dynamixel import DynamixelAntenna, ServoMount
    antenna = SimulatedAntenna(3, 'cube', 1, TICK_S, free_start_s=4.0)
    bus = HeldCurrentBus(antenna, [EmulatedServo(*m, model=model) for m in MOUNTS], log=WriteLog(None))
    bus.tick()                                      # the held currents are in the tables before the first read
    port = bus.open(str(tmp_path / 'bus'))
    bus.start()
    driver = DynamixelAntenna(port, 1_000_000, [ServoMount(*m) for m in MOUNTS], patience_s=0.5)
    try:
        driver.open()
        assert [m.name for m in driver.models.values()] == [model, model]
        reading = driver.read(patient=True)
    finally:
        driver.close()
        bus.stop()
        antenna.close()
    if unit is None:
        assert not driver.reports_current and np.isnan(reading.current).all()
    else:
        assert driver.reports_current
        np.testing.assert_allclose(reading.current, HeldCurrentBus.HELD, atol=unit / 2 + 1e-12)


def test_contact_from_current_refuses_a_servo_that_reports_load_naming_its_model(tmp_path, ros):
    harness, commander = ros
    domain = harness.context.get_domain_id()
    antenna = SimulatedAntenna(3, 'cube', 1, TICK_S, free_start_s=4.0)
    bus = EmulatedAntennaBus(antenna, [EmulatedServo(*m, model='XL430-W250') for m in MOUNTS], log=WriteLog(None))
    port = bus.open(str(tmp_path / 'bus'))
    bus.start()
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain), 'PYTHONUNBUFFERED': '1', 'RCUTILS_LOGGING_BUFFERED_STREAM': '0'}
    driver = start_driver(port, domain=domain)
    contact = subprocess.Popen([sys.executable, '-m', 'contour_net.nodes.contact_node'], cwd=ROOT, env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert harness.spin_until(lambda: commander.states, timeout=60)
        code, out = finish(contact, timeout=60)
    finally:
        driver.send_signal(signal.SIGINT)
        driver_code, driver_out = finish(driver, timeout=30)
        bus.stop(linger_s=3.0)
        antenna.close()
    assert code == 2, out
    assert 'servo 1 (alpha) is an XL430-W250, which reports load, not motor current' in out, out
    assert commander.states[-1].effort.tolist() == [] and len(commander.states[-1].position) == 2
    assert driver_code == 0 and '1: XL430-W250 (load, not current)' in driver_out, driver_out


# --- a flexible shaft's calibration -----------------------------------------------------------------

def test_calibrate_contact_measures_a_stiffness_and_torque_constant_it_was_not_told_and_leaves_torque_off(tmp_path):
    """`contour-net calibrate-contact` through the real driver, the emulator in a process of its
    own at real time: a rod 20 % stiffer and motors 20 % weaker than the defaults, a post at 25;
    the k it writes is theirs, and the last torque write on the bus to each servo, in the
    emulator's log, is off. The routine times its readings by the servos' Realtime Tick, so an
    emulator that falls behind real time under load (which once made k 16 % low) changes the
    stamps as it changes the motion. The emulator is stopped now and then (SIGSTOP, up to 0.15 s,
    every 0.4 s on average), as a loaded host stops it: a CI run once took every search's start
    for a touch, and backed the shaft away from the post push by push."""
    import json
    import random

    from contour_net.hardware.contact_distance import ShaftCalibration
    from sim_bridge.bending_rod import RodStiffness
    from sim_bridge.dynamixel_emulator import ServoPhysics

    ei, kt = 1.2 * RodStiffness().bending_stiffness, 0.8 * ServoPhysics().torque_constant
    link, writes, output = tmp_path / 'bus', tmp_path / 'writes.jsonl', tmp_path / 'contact_calibration.yaml'
    env = {**os.environ, 'ROS_DOMAIN_ID': str(unique_domain_id()), 'PYTHONUNBUFFERED': '1'}
    emulator = subprocess.Popen([sys.executable, '-m', 'sim_bridge.emulator_node', '--ros-args',
                                 '-p', 'shaft:=flexible', '-p', 'calibration_post:=25.0',
                                 '-p', f'bending_stiffness:={ei}', '-p', f'torque_constant:={kt}',
                                 '-p', f'link:={link}', '-p', f'write_log:={writes}'],
                                cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        while not link.exists():
            assert emulator.poll() is None and time.monotonic() < deadline, 'the emulator opened no bus'
            time.sleep(0.05)
        running = threading.Event()
        running.set()

        def stall(rng=random.Random(3)):
            while running.is_set():
                time.sleep(rng.expovariate(1 / 0.4))
                if not running.is_set() or emulator.poll() is not None:
                    return
                emulator.send_signal(signal.SIGSTOP)
                time.sleep(rng.uniform(0, 0.15))
                emulator.send_signal(signal.SIGCONT)

        staller = threading.Thread(target=stall, daemon=True)
        staller.start()
        try:
            done = subprocess.run([sys.executable, '-m', 'contour_net', 'calibrate-contact', '--port', str(link),
                                   '--distance', '25', '--touches', '6', '--output', str(output)],
                                  cwd=ROOT, env=env, capture_output=True, text=True, timeout=240)
        finally:
            running.clear()
            staller.join(timeout=5)
            emulator.send_signal(signal.SIGCONT)
    finally:
        emulator.send_signal(signal.SIGINT)
        emulator.communicate(timeout=30)
    assert done.returncode == 0, done.stdout + done.stderr
    calibration = ShaftCalibration.read(str(output))
    assert calibration.current_per_radian == pytest.approx(3 * ei / kt * 38 / 0.38, rel=0.05)
    torque = {}
    for line in writes.read_text().splitlines():
        entry = json.loads(line)
        if 'torque_enable' in entry['values'] and not entry['error']:
            torque[entry['id']] = entry['values']['torque_enable']
    assert torque == {1: 0, 2: 0}


def test_the_servo_clock_counts_on_through_the_realtime_ticks_wrap():
    """Realtime Tick counts ms modulo 32768: 32760, 32767, then 4, 20 are 7, 12 and 28 ms on."""
    from contour_net.hardware.dynamixel import ServoClock
    clock = ServoClock()
    stamps = [clock.stamp_ns(ms) for ms in (32760, 32767, 4, 20)]
    assert [b - a for a, b in zip(stamps, stamps[1:])] == [7_000_000, 5_000_000, 16_000_000]
