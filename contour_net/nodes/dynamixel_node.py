"""dynamixel_node: the antenna's Dynamixel X-series servos as a ROS driver (protocol 2.0, velocity mode).

Two servos for one antenna, or four for a head of two antennae on one bus (``ids``,
``joint_names``: ``left_alpha, left_beta, right_alpha, right_beta``); one sync read and one sync
write per period for all. A command naming some of the joints moves those (each antenna's
cpg_node names its own two), the command watchdog holds per joint, so an antenna whose CPG
falls silent stops alone, and a servo's fault or silence stops and torques off every one.

Each period (``rate``, 50 Hz by default) one sync read of Present Current, Velocity and
Position, published as ``antenna/joint_states`` (position [rad], velocity [rad/s], effort =
motor current [A], in each model's unit; no effort where a servo reports load instead, as the
XL430 does). What each servo is goes out once, latched, on ``diagnostics`` (one
diagnostic_msgs/DiagnosticStatus per servo), so contact sensing can refuse a servo without
current by its model. Commands (``antenna/joint_commands`` JointState, or with
``command_interface: ros2_control`` a Float64MultiArray on ``command_topic``) go to the bus at
once as one sync write of Goal Velocity (``write_at: after_read``: right after the next period's
read instead, so a goal is as old at every read whatever the messages' latency), after the
checks: NaN/inf, wrong length or wrong joint names are dropped; each velocity is clamped to
``max_joint_velocity``; a joint at its limit commanded further out gets zero and its torque off.

Torque is on only while the node runs and commands come: on with the first command, off on
SIGINT/SIGTERM and on any exit, off after ``command_timeout`` without a command (on again
with the next one), and off on
the others when a servo has not answered for ``error_timeout`` (a noisy bus loses a status now
and then; one rule on a real bus and the emulator, from the first ping on: a lost status of a
ping, read or write is asked again within it) or reports a hardware error; then the node
logs an error naming the servo (and the error bits) and exits 1. With
``reboot_on_hardware_error`` a servo that latched one is rebooted instead (at most
``max_reboots`` in ``reboot_window``), every torque off, and torque comes back only with a fresh
command: one stamped after the reboot (a CPG stamps its answer with the joint state it answers).
A driver that cannot turn torque off (killed, hung, a stall) is covered by each servo's own Bus
Watchdog (``bus_watchdog``): a servo that hears no packet that long stops by itself; after a stall
the driver finds the stopped ones, clears and re-arms them and says so.
A missing port (after ``port_wait``, 0 s by default) or servo is refused at start (exit 2); a USB
serial adapter whose latency_timer is above 1 ms gets a warning with the fix.
contour_net.hardware.dynamixel has the bus; msg_docs/README.md the topics.
"""
from __future__ import annotations

if __name__ == '__main__':        # run as a program: a stop during the imports below ends it quietly
    from contour_net.stop_signals import leave_quietly_on_stop
    leave_quietly_on_stop()

import os
import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from contour_net.model.actuation import named_velocities
from contour_net.nodes.settings import DYNAMIXEL_NODE_SETTINGS, defaults
from contour_net.nodes.node_shell import (CONTROL_QOS, LATCHED_QOS, ReadingSources, declare, instance_tag, run,
                                          say_on_exit, stamp_to_ns, component_of)
from contour_net.model.params import ParameterError
from contour_net.hardware.dynamixel import (SERVO_COUNTS, DynamixelAntenna, DynamixelError, JointGuard, MountError,
                                            RebootBudget, ServoHardwareError, ServoMount, ServoSilent,
                                            latency_timer_warning, wait_for_port)

PER_JOINT_SETTINGS = ('joint_names', 'zero_offsets', 'directions', 'joint_lower', 'joint_upper')

WARN_EVERY_S = 2.0


class DynamixelNode(Node):
    NODE_NAME = 'dynamixel_node'
    START_REFUSALS = (DynamixelError,)

    def __init__(self, **node_options):
        super().__init__(self.NODE_NAME, **node_options)
        s = self.settings = declare(self, DYNAMIXEL_NODE_SETTINGS, defaults(DYNAMIXEL_NODE_SETTINGS))
        n = len(s['ids'])
        if n not in SERVO_COUNTS:
            raise ParameterError('ids', f'two servos for an antenna or four for a head of two, got {n}: {s["ids"]}')
        for name in PER_JOINT_SETTINGS:
            if len(s[name]) != n:
                raise ParameterError(name, f'one entry per servo of ids ({n}), got {len(s[name])}: {s[name]}')
        if len(set(s['joint_names'])) != n:
            raise ParameterError('joint_names', f'each joint needs its own name, got {s["joint_names"]}')
        if 0 < s['bus_watchdog'] < 2.0 / s['rate']:     # each period's read is the servos' sign of life
            raise ParameterError('bus_watchdog', f'{s["bus_watchdog"]:g} s would stop the servos between periods: it '
                                                 f'must be 0 (off) or at least two periods, {2.0 / s["rate"]:g} s at '
                                                 f'rate {s["rate"]:g} Hz')
        try:
            mounts = [ServoMount(i, z, d) for i, z, d in zip(s['ids'], s['zero_offsets'], s['directions'])]
        except MountError as exc:
            raise ParameterError(exc.setting, str(exc)) from None
        try:
            self.guard = JointGuard(s['joint_lower'], s['joint_upper'], s['max_joint_velocity'])
        except ValueError as exc:
            raise ParameterError('joint_lower', str(exc)) from None
        # every setting is fixed at start: read_only in its descriptor, so rclpy refuses a change
        self.exit_code = None
        if s['port_wait'] > 0 and not os.path.exists(s['port']):
            self.get_logger().info(f'waiting up to {s["port_wait"]:g} s for {s["port"]} to appear')
            if not wait_for_port(s['port'], s['port_wait']):
                raise DynamixelError(f'port {s["port"]} did not appear within port_wait {s["port_wait"]:g} s')
        latency = latency_timer_warning(s['port'])
        if latency:
            self.get_logger().warning(latency)
        self.bus = DynamixelAntenna(s['port'], s['baud_rate'], mounts, patience_s=s['error_timeout'],
                                     watchdog_s=s['bus_watchdog'])
        try:
            self.bus.open()
            self.bus.configure()
            self.reading = self.bus.read(patient=True)
            self.bus.write_velocity(np.zeros(n))      # torque comes on with the first command
        except BaseException:
            self._release_bus()
            raise
        self.state_pub = self.create_publisher(JointState, 'antenna/joint_states', CONTROL_QOS)
        self.tag = instance_tag(self)
        self.commanders = ReadingSources(self)
        if s['command_interface'] == 'ros2_control':
            self.create_subscription(Float64MultiArray, s['command_topic'], self._on_array_command, CONTROL_QOS)
        else:
            self.create_subscription(JointState, 'antenna/joint_commands', self._on_joint_command, CONTROL_QOS)
        self.command = np.zeros(n)
        self.last_command_s = np.full(n, time.monotonic())   # each joint's latest command
        self.idle = np.ones(n, bool)            # torque off: no command for the joint yet, or its watchdog fired
        self.heard_s = dict.fromkeys(self.bus.ids, time.monotonic())   # each servo's last answer
        self.missed_reads = 0
        self.reboots = RebootBudget(s['max_reboots'], s['reboot_window'])
        self.rebooted = 0
        self.stale_before_ns = None             # after a reboot: commands stamped before this are stale
        self.periods, self.commands, self.dropped, self.watchdog_trips = 0, 0, 0, 0
        self.tick_times = []
        self.command_pending = False            # a command taken since the last write (write_at: after_read)
        self.read_started = {}                  # joint state stamp [ns] -> monotonic time its read began
        self.answer_latency = []                # read begun -> its answer in [s], per answered period
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer = self.create_timer(1.0 / s['rate'], self._on_period, clock=steady)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, 'diagnostics', LATCHED_QOS)
        self.diagnostics_pub.publish(self._servo_diagnostics())
        models = ', '.join(f'{i}: {m.name} ({f"current in {1000 * m.current_unit:g} mA units" if m.reports_current else "load, not current"})'
                           for i, m in self.bus.models.items())
        self.get_logger().info(f'servos {models} on {s["port"]} at {s["baud_rate"]} baud, velocity mode, '
                               f'{s["rate"]:g} Hz; torque off until the first command; '
                               + (f'bus watchdog {self.bus.watchdog_s:g} s' if self.bus.watchdog_units else 'bus watchdog off'))
        if not self.bus.reports_current:
            self.get_logger().warning('joint states carry no effort: a servo reports load, not motor current, so '
                                      'contact_node cannot sense contact from current (signal: accelerometer can)')

    def _servo_diagnostics(self) -> DiagnosticArray:
        """One status per servo: its joint, model and whether effort is its motor current."""
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        for joint, (servo_id, model) in zip(self.settings['joint_names'], self.bus.models.items()):
            values = [KeyValue(key='joint', value=joint), KeyValue(key='servo_id', value=str(servo_id)),
                      KeyValue(key='model', value=model.name),
                      KeyValue(key='reports_current', value=str(model.reports_current).lower())]
            if model.reports_current:
                values.append(KeyValue(key='current_unit_A', value=f'{model.current_unit:g}'))
            msg.status.append(DiagnosticStatus(
                level=DiagnosticStatus.OK, name=f'{self.get_name()}: servo {servo_id}', hardware_id=model.name,
                message='effort is motor current' if model.reports_current else 'reports load, not motor current',
                values=values))
        return msg

    # -- commands -----------------------------------------------------------------------------
    def _on_joint_command(self, msg: JointState) -> None:
        stamp = stamp_to_ns(msg.header.stamp)
        if self.stale_before_ns is not None and 0 < stamp < self.stale_before_ns:
            self.dropped += 1           # answers a joint state from before a reboot: not a fresh command
            return
        # one commander per set of joints (a head's two CPGs command two sets), by the tag in frame_id
        if not self.commanders.take(f'antenna/joint_commands for {sorted(msg.name)}', msg.header.frame_id):
            return
        self._apply(lambda: named_velocities(msg.name, msg.velocity, self.settings['joint_names']))
        started = self.read_started.pop(stamp, None)
        if started is not None:          # the answer to this period's joint state: how long the loop took
            self.answer_latency.append(time.monotonic() - started)

    def _on_array_command(self, msg: Float64MultiArray) -> None:
        self._apply(lambda: named_velocities((), msg.data, self.settings['joint_names']))

    def _apply(self, checked) -> None:
        if self.exit_code is not None:
            return
        try:
            joints, velocity = checked()
        except ValueError as exc:
            self.dropped += 1
            self.get_logger().warning(f'dropped a command: {exc} ({self.dropped} so far)',
                                      throttle_duration_sec=WARN_EVERY_S)
            return
        self.command[joints], self.last_command_s[joints] = velocity, time.monotonic()
        self.commands += 1
        self.command_pending = True
        if self.idle[joints].any():
            first = self.commands == 1
            self.idle[joints] = False
            names = '' if len(joints) == len(self.idle) else f' for {[self.settings["joint_names"][j] for j in joints]}'
            self.get_logger().info(f'first command{names}: torque on' if first else f'commands resumed{names}: torque on')
        if self.settings['write_at'] == 'on_arrival':
            self._drive()

    def _drive(self) -> None:
        """Send the command through the guard, then each servo's torque as the guard allows (and
        off for a joint whose commands stopped): a joint that loses torque has its zero velocity
        first."""
        self.command_pending = False
        try:
            velocity, allowed = self.guard.apply(self.reading.position, self.command)
            allowed &= ~self.idle
            self.bus.write_velocity(np.where(self.idle, 0.0, velocity))
            for servo_id, ok, idle in zip(self.bus.ids, allowed, self.idle):
                if self.bus.torque[servo_id] != bool(ok):
                    self.bus.set_torque(servo_id, bool(ok))
                    if not ok and not idle:
                        self.get_logger().warning(f'servo {servo_id} at its joint limit: torque off until '
                                                  'commanded back', throttle_duration_sec=WARN_EVERY_S)
        except DynamixelError as exc:
            self._fail(exc)
        self._say_watchdog_trips()

    def _say_watchdog_trips(self) -> None:
        """Servos the bus found stopped by their own watchdog after this driver stalled (re-armed)."""
        if self.bus.watchdog_trips:
            self.watchdog_trips += len(self.bus.watchdog_trips)
            self.get_logger().warning(f'servos {self.bus.watchdog_trips} had stopped by their bus watchdog '
                                      f'({self.bus.watchdog_s:g} s): this driver was silent that long; '
                                      f're-armed, {self.watchdog_trips} so far')
            self.bus.watchdog_trips.clear()

    # -- the period -----------------------------------------------------------------------------
    def _on_period(self) -> None:
        if self.exit_code is not None:
            return
        started = time.monotonic()
        self.tick_times.append(started)
        try:
            reading = self.bus.read()
        except ServoSilent as exc:
            self.missed_reads += 1
            unheard = time.monotonic() - self.heard_s[exc.servo_id]
            if unheard > self.settings['error_timeout']:
                self._fail(ServoSilent(exc.servo_id, f'no answer for {unheard:.2f} s, error_timeout '
                                                     f'{self.settings["error_timeout"]:g} s'))
            return
        except DynamixelError as exc:
            self._fail(exc)
            return
        self.heard_s = dict.fromkeys(self.heard_s, time.monotonic())
        self._say_watchdog_trips()
        if reading.alerts:
            try:
                error = self.bus.hardware_error(reading.alerts[0])
            except DynamixelError as exc:
                error = exc
            if isinstance(error, ServoHardwareError) and self.settings['reboot_on_hardware_error']:
                self._reboot(error)
            else:
                self._fail(error)
            return
        self.reading = reading
        self.periods += 1
        msg = JointState(name=self.settings['joint_names'], position=reading.position.tolist(),
                         velocity=reading.velocity.tolist(),
                         effort=reading.current.tolist() if self.bus.reports_current else [])
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.tag
        self.read_started = {stamp_to_ns(msg.header.stamp): started}    # only the newest is answered in time
        self.state_pub.publish(msg)
        silent = time.monotonic() - self.last_command_s
        stopped = ~self.idle & (silent > self.settings['command_timeout'])
        if stopped.any():
            self.idle |= stopped
            self.command[stopped] = 0.0
            self._drive()                       # zero velocity, torque off on those joints' servos
            if self.exit_code is not None:
                return
            off = [servo_id for servo_id, out in zip(self.bus.ids, stopped) if out and not self.bus.torque[servo_id]]
            names = '' if stopped.all() else f' for {[j for j, out in zip(self.settings["joint_names"], stopped) if out]}'
            self.get_logger().warning(f'no command{names} for {silent[stopped].max():.2f} s (command_timeout '
                                      f'{self.settings["command_timeout"]:g} s): torque off on servos {off}')
        elif self.command_pending:
            self._drive()
        elif not self.idle.all():
            _, allowed = self.guard.apply(reading.position, self.command)
            moving = ~self.idle
            if not np.all(allowed[moving]) or any(not self.bus.torque[i] for i, m in zip(self.bus.ids, moving) if m):
                self._drive()                   # a limit reached or left since the last command

    def _reboot(self, error: ServoHardwareError) -> None:
        """Every torque off, the failed servo rebooted, torque back only with a fresh command."""
        limit = f'{self.settings["max_reboots"]} in {self.settings["reboot_window"]:g} s'
        if not self.reboots.take():
            self._fail(DynamixelError(f'{error}; it was rebooted {limit} already (max_reboots)'))
            return
        off = self.bus.torque_off_all()
        try:
            self.bus.reboot(error.servo_id)
        except DynamixelError as exc:
            self._fail(DynamixelError(f'{error}; the reboot failed: {exc}'))
            return
        self.rebooted += 1
        self.idle[:] = True
        self.command[:] = 0.0
        self.stale_before_ns = self.get_clock().now().nanoseconds
        self.heard_s = dict.fromkeys(self.heard_s, time.monotonic())
        self.get_logger().warning(f'{error}; torque off on servos {off}, servo {error.servo_id} rebooted '
                                  f'({len(self.reboots.times)} of {limit}); torque on again with a fresh command')

    def _fail(self, error: Exception) -> None:
        """Torque off every servo that still answers, say which failed and why, and end with exit 1."""
        silent = (error.servo_id,) if isinstance(error, ServoSilent) else ()      # a failed servo that answers: off too
        off = self.bus.torque_off_all(skip=silent)
        self.get_logger().error(f'{error}; torque off on servos {off}; stopping')
        self.exit_code = 1

    # -- the end ----------------------------------------------------------------------------------
    def period_stats(self) -> dict:
        """Control period statistics from the timer's start times (p50, p99, max in s)."""
        if len(self.tick_times) < 3:
            return {}
        periods = np.diff(self.tick_times)
        return {'periods': len(periods), 'p50': float(np.percentile(periods, 50)),
                'p99': float(np.percentile(periods, 99)), 'max': float(periods.max()),
                'max_at': float(self.tick_times[int(np.argmax(periods))] - self.tick_times[0])}

    def _release_bus(self) -> list:
        off = []
        if self.bus.is_open:
            off = self.bus.torque_off_all()
            self.bus.disarm_watchdog()
            self.bus.close()
        return off

    def destroy_node(self):
        off = self._release_bus()
        stats = self.period_stats()
        timing = (f'; period p50 {stats["p50"] * 1e3:.1f} ms, p99 {stats["p99"] * 1e3:.1f} ms, '
                  f'max {stats["max"] * 1e3:.1f} ms at {stats["max_at"]:.1f} s') if stats else ''
        if self.answer_latency:
            timing += (f'; answered p50 {np.percentile(self.answer_latency, 50) * 1e3:.1f} ms, '
                       f'p99 {np.percentile(self.answer_latency, 99) * 1e3:.1f} ms after the read began')
        rebooted = f', {self.rebooted} reboots' if self.rebooted else ''
        rebooted += f', {self.watchdog_trips} bus watchdog stops' if self.watchdog_trips else ''
        say_on_exit(self, f'torque off on servos {off}; {self.periods} periods, {self.commands} commands, '
                          f'{self.dropped} dropped, {self.missed_reads} reads missed, '
                          f'{self.bus.lost_statuses} statuses lost and asked again{rebooted}{timing}'
                          f'{self.commanders.summary()}')
        return super().destroy_node()


# composed with other nodes in one process (contour_net.system.container)
COMPONENT = component_of(DynamixelNode)


def main(args=None) -> int:
    return run(DynamixelNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
