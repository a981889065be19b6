"""contact_node: contact sensed from the antenna's own motor currents (contour_net.hardware.contact_sensing).

Subscribes ``antenna/joint_states`` (sensor_msgs/JointState from the servo driver: position
[rad], velocity [rad/s], effort = motor current [A], one message per control period) and, for
each, publishes what sim_node publishes for the CPG and the classifier: on contact periods
``antenna/contact_point`` and ``antenna/contact_distance`` (the tip's, each contact period; with
``contact_calibration``, a flexible shaft's, once per touch: contour_net.hardware.contact_distance)
and ``antenna/contact_normal`` (estimated from the contact
history, contour_net.model.surface_normal, once two contacts are known), then ``antenna/contact``
(sensor_msgs/Range, -inf touching, +inf not) every period,
stamped with the joint state's time and tagged with this node's instance (joint states are taken
from one driver instance: msg_docs/README.md, "Who sent it"). The first ``calibration_periods``
periods fit the
free-motion current model and report no contact. msg_docs/README.md has the contract.

On a head (``head_side`` left or right, the node in that antenna's namespace) it reads its two
joints by name from a driver's joint states of all four, and reports the tip in the head frame.
"""
from __future__ import annotations

if __name__ == '__main__':        # run as a program: a stop during the imports below ends it quietly
    from contour_net.stop_signals import leave_quietly_on_stop
    leave_quietly_on_stop()

import numpy as np
from geometry_msgs.msg import PointStamped, Vector3Stamped
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState, Range
from diagnostic_msgs.msg import DiagnosticArray

from contour_net.model.antenna import AntennaModel
from contour_net.model.pair import HEAD_PAIR, SIDES
from contour_net.hardware.contact_distance import CalibrationError, FlexibleShaftSensing, ShaftCalibration
from contour_net.hardware.contact_sensing import AccelerometerContactSensor, CurrentContactSensor, Hysteresis
from contour_net.nodes.settings import CONTACT_NODE_SETTINGS, defaults
from contour_net.model.surface_normal import ContactNormalEstimator
from contour_net.model.params import ParameterError
from contour_net.hardware.dynamixel import models_reporting_current
from contour_net.nodes.node_shell import (CONTROL_QOS, IMU_QOS, LATCHED_QOS, ReadingSources, contact_message, declare,
                                          instance_tag, joint_values, ns_to_stamp, run, say_on_exit, stamp_to_ns,
                                          component_of)

WARN_EVERY_S = 2.0


class ContactNode(Node):
    NODE_NAME = 'contact_node'

    def __init__(self, **node_options):
        super().__init__(self.NODE_NAME, **node_options)
        s = self.settings = declare(self, CONTACT_NODE_SETTINGS, defaults(CONTACT_NODE_SETTINGS))
        try:
            rule = Hysteresis(on=s['on_sigma'], off=s['off_sigma'], min_on=s['min_on'], min_off=s['min_off'])
            if s['head_side'] == 'none':
                self.antenna, self.base = AntennaModel(length=s['antenna_length']), np.zeros(3)
            else:                                   # a head's antenna: its tip in the head frame
                mount = HEAD_PAIR[SIDES.index(s['head_side'])]
                self.antenna, self.base = mount.antenna(s['antenna_length']), np.asarray(mount.base, float)
        except ValueError as exc:
            raise ParameterError('on_sigma', str(exc)) from None
        self.sensor = CurrentContactSensor(s['calibration_periods'], rule, s['velocity_deadband'])
        self.flexible = None                  # a flexible shaft's sensing: touches placed along it, or the tip
        if s['contact_calibration']:
            if s['signal'] != 'current':
                raise ParameterError('contact_calibration', 'a contact distance is estimated from motor current: '
                                     'signal must be current')
            try:
                self.flexible = FlexibleShaftSensing(self.sensor, ShaftCalibration.read(s['contact_calibration']))
            except CalibrationError as exc:
                raise ParameterError('contact_calibration', str(exc)) from None
        self.touches = self.touches_placed = 0
        self.vibration = None
        if s['signal'] == 'accelerometer':
            try:
                self.vibration = AccelerometerContactSensor(
                    s['imu_rate'], s['calibration_samples'], band=(s['band_low'], s['band_high']),
                    rule=Hysteresis(on=s['vibration_on'], off=s['vibration_off'], min_on=3,
                                    min_off=max(1, int(round(s['imu_rate'] * 0.04)))))
            except ValueError as exc:
                raise ParameterError('band_low', str(exc)) from None
        # every setting is fixed at start: read_only in its descriptor, so rclpy refuses a change
        self.point_pub = self.create_publisher(PointStamped, 'antenna/contact_point', CONTROL_QOS)
        self.distance_pub = self.create_publisher(Range, 'antenna/contact_distance', CONTROL_QOS)
        self.normal_pub = self.create_publisher(Vector3Stamped, 'antenna/contact_normal', CONTROL_QOS)
        self.normals = ContactNormalEstimator(1)
        self.contact_pub = self.create_publisher(Range, 'antenna/contact', CONTROL_QOS)
        self.tag = instance_tag(self)
        self.readings = ReadingSources(self)
        self.create_subscription(JointState, 'antenna/joint_states', self._on_joint_states, CONTROL_QOS)
        self.exit_code = None
        if self.vibration is None:      # the driver says which servos report current (dynamixel_node)
            self.create_subscription(DiagnosticArray, 'diagnostics', self._on_diagnostics, LATCHED_QOS)
        self.periods = self.contact_periods = self.dropped = self.imu_samples = 0
        if self.vibration is not None:
            self.create_subscription(Imu, s['imu_topic'], self._on_imu, IMU_QOS)
            self.get_logger().info(f'contact from the tip accelerometer on {s["imu_topic"]}: {s["band_low"]:g}-'
                                   f'{s["band_high"]:g} Hz band energy, quiet level from the first '
                                   f'{s["calibration_samples"]} samples, contact beyond {s["vibration_on"]:g} times it')
        else:
            self.get_logger().info(f'contact from motor current: calibrating on the first {s["calibration_periods"]} '
                                   f'periods in motion, then contact beyond {s["on_sigma"]:g} sigma')

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        """Refuse (exit 2) a servo of our joints that reports load, not motor current, naming its model."""
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if values.get('joint') in self.settings['joint_names'] and values.get('reports_current') == 'false':
                self.get_logger().error(
                    f'refused: servo {values.get("servo_id", "?")} ({values["joint"]}) is an '
                    f'{values.get("model", status.hardware_id)}, which reports load, not motor current: contact '
                    f'cannot be sensed from its current (signal: accelerometer with a tip Imu can, or a servo that '
                    f'reports current: {", ".join(models_reporting_current())})')
                self.exit_code = 2
                return

    def _on_imu(self, msg: Imu) -> None:
        a = msg.linear_acceleration
        sample = (a.x, a.y, a.z)
        if not all(np.isfinite(sample)):
            return                                   # a lost sample changes nothing
        was_calibrated = self.vibration.calibrated
        self.vibration.update(sample)
        self.imu_samples += 1
        if self.vibration.calibrated and not was_calibrated:
            self.get_logger().info(f'quiet vibration level calibrated: {self.vibration.detector.quiet:.3g} (m/s^2)^2')

    def _on_joint_states(self, msg: JointState) -> None:
        if not self.readings.take('antenna/joint_states', msg.header.frame_id):
            return                                   # another driver's, beside ours
        fields = ('position', 'velocity') if self.vibration is not None else ('position', 'velocity', 'effort')
        values = joint_values(msg, self.settings['joint_names'], *fields)
        if values is None:
            self.dropped += 1
            self.get_logger().warning(f'dropped a joint state without finite {", ".join(fields)} for '
                                      f'{self.settings["joint_names"]} ({self.dropped} so far)',
                                      throttle_duration_sec=WARN_EVERY_S)
            return
        if self.vibration is not None:               # the accelerometer decides; no current needed
            position, velocity = values
            self._publish_period(msg, position, velocity, self.vibration.contact)
            return
        position, velocity, current = values
        was_calibrated = self.sensor.calibrated
        stamp_ns = stamp_to_ns(msg.header.stamp)
        touch = None
        if self.flexible is not None:
            contact, touch = self.flexible.update(stamp_ns, position, velocity, current)
        else:
            contact = self.sensor.update(stamp_ns * 1e-9, velocity, current)
        if self.sensor.calibration_problem and not self.sensor.calibrated:
            self.get_logger().warning(f'still calibrating: {self.sensor.calibration_problem}',
                                      throttle_duration_sec=WARN_EVERY_S)
        if self.sensor.calibrated and not was_calibrated:
            noise = ', '.join(f'{n:.3g}' for n in self.sensor.detector.model.noise)
            self.get_logger().info(f'free-motion current model fitted; noise {noise} A')
        if touch is not None:
            self._publish_touch(touch)
        self._publish_period(msg, position, velocity, contact)

    def _publish_touch(self, touch) -> None:
        """A touch's point and distance along the shaft, stamped at the period it was reported;
        a touch whose samples cannot carry a distance goes at the tip, over the whole shaft."""
        length = float(self.antenna.length)
        estimate = touch.estimate
        self.touches += 1
        if np.isfinite(estimate.distance):
            self.touches_placed += 1
            distance = float(estimate.distance)
            low, high = max(0.0, distance - 2 * estimate.sigma), min(length, distance + 2 * estimate.sigma)
        else:
            distance, low, high = length, 0.0, length
        stamp = ns_to_stamp(touch.onset_ns)
        self._publish_reading(stamp, touch.joints, distance, low, high)

    def _publish_period(self, msg: JointState, position, velocity, contact: bool) -> None:
        """The period's contact point, distance and normal (on contact), then its contact flag."""
        self.periods += 1
        if contact:
            self.contact_periods += 1
            if self.flexible is None:                 # every contact period at the tip
                length = float(self.antenna.length)
                self._publish_reading(msg.header.stamp, position, length, 0.0, length)
        self.normals.observe(position, contact, velocity)
        if contact and self.settings['publish_normal']:
            normal = self.normals.normals()[0]
            if np.all(np.isfinite(normal)):               # known from two contacts on: else the CPG forwards 180 deg
                msg_normal = Vector3Stamped()
                msg_normal.header.stamp, msg_normal.header.frame_id = msg.header.stamp, self.tag
                msg_normal.vector.x, msg_normal.vector.y = float(normal[0]), float(normal[1])
                self.normal_pub.publish(msg_normal)
        # last: the period's other messages are out
        self.contact_pub.publish(contact_message(contact, msg.header.stamp, self.tag))

    def _publish_reading(self, stamp, joints, distance: float, low: float, high: float) -> None:
        """The contact point at ``distance`` along the shaft at ``joints``, and the distance as a
        Range whose min_range/max_range bound it (msg_docs/README.md)."""
        place = self.base + distance * self.antenna.direction(np.asarray(joints, float)[None])[0]
        point = PointStamped()
        point.header.stamp, point.header.frame_id = stamp, self.tag
        point.point.x, point.point.y, point.point.z = (float(c) for c in place)
        reading = Range(radiation_type=Range.INFRARED, field_of_view=0.0, min_range=float(low),
                        max_range=float(high), range=float(distance))
        reading.header = point.header
        self.point_pub.publish(point)
        self.distance_pub.publish(reading)

    def destroy_node(self):
        placed = ''
        if self.flexible is not None:
            touch = self.flexible.flush()
            if touch is not None:
                self._publish_touch(touch)
            placed = (f'; {self.touches_placed} of {self.touches} touches placed along the shaft, '
                      f'{self.flexible.pushed.pushes} pushes reported as new touches')
        say_on_exit(self, f'stopped after {self.periods} periods, {self.contact_periods} in contact{placed}'
                          f'{self.readings.summary()}')
        return super().destroy_node()


# composed with other nodes in one process (contour_net.system.container)
COMPONENT = component_of(ContactNode)


def main(args=None) -> int:
    return run(ContactNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
