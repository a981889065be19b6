"""classifier_node: shape recognition from contact samples (contour_net.recognition.live) on ROS topics.

Subscribes ``antenna/oscillator_event`` (the CPG's (x', y') per contact event),
``antenna/contact_point`` and, in 3D, ``antenna/contact_distance`` (the antenna's readings);
pairs them with ``ContactScan``, and once ``contacts`` samples are in (or earlier, when the
model is confident enough) publishes ``antenna/shape_label`` (std_msgs/String; ``unknown`` with
``reject_unknown`` for an object unlike the trained ones), ``antenna/shape_confidence``
(std_msgs/Float32, the best class's probability in [0, 1]), ``antenna/shape_contacts``
(std_msgs/UInt32, the contact it decided at) and, with ``reject_unknown``,
``antenna/shape_novelty`` (std_msgs/Float32, novelty over its threshold: > 1 is unknown), all
latched. The service ``~/reset`` (std_srvs/Trigger) clears the samples for a new object.

Events are taken from one CPG instance (its tag in frame_id; a stray cpg_node beside it is refused
and counted) and paired with readings by stamp: a contact whose event or readings were lost is
left out and said so in a warning, never paired with another contact's half.
"""
from __future__ import annotations

if __name__ == '__main__':        # run as a program: a stop during the imports below ends it quietly
    from contour_net.stop_signals import leave_quietly_on_stop
    leave_quietly_on_stop()

import numpy as np
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState, Range
from std_msgs.msg import Float32, String, UInt32
from std_srvs.srv import Trigger

from contour_net.recognition.classifier import ShapeModel
from contour_net.nodes.settings import CLASSIFIER_NODE_SETTINGS, defaults
from contour_net.model.params import ParameterError
from contour_net.recognition.live import ContactScan, Recognizer
from contour_net.nodes.node_shell import (CONTROL_QOS, LATCHED_QOS, OneSource, declare, refuse_or_accept, run,
                                          say_on_exit, stamp_to_ns)

WARN_EVERY_S = 2.0


class ClassifierNode(Node):
    NODE_NAME = 'classifier_node'

    def __init__(self, **node_options):
        super().__init__(self.NODE_NAME, **node_options)
        s = self.settings = declare(self, CLASSIFIER_NODE_SETTINGS, defaults(CLASSIFIER_NODE_SETTINGS))
        from contour_net.recognition.models import model_path
        path = model_path(s['model'])
        self.model = ShapeModel.load(path)          # NpzFileError names the file and the problem
        self.model_path = str(path)
        if int(self.model.meta.get('dims', s['dims'])) != s['dims']:
            raise ParameterError('model', f'{path} is a {self.model.meta["dims"]}D model; dims is {s["dims"]}')
        self.scan = ContactScan(s['dims'], s['dt'], s['contacts'], s['object_size'] or None)
        self.recognizer = self._recognizer(s)
        specs = {spec.name: spec for spec in CLASSIFIER_NODE_SETTINGS}
        self.add_on_set_parameters_callback(refuse_or_accept(specs, self._check_changes))
        self.add_post_set_parameters_callback(self._apply_changes)

        self.label_pub = self.create_publisher(String, 'antenna/shape_label', LATCHED_QOS)
        self.confidence_pub = self.create_publisher(Float32, 'antenna/shape_confidence', LATCHED_QOS)
        self.contacts_pub = self.create_publisher(UInt32, 'antenna/shape_contacts', LATCHED_QOS)
        self.novelty_pub = self.create_publisher(Float32, 'antenna/shape_novelty', LATCHED_QOS)
        self.create_subscription(JointState, 'antenna/oscillator_event', self._on_event, CONTROL_QOS)
        self.create_subscription(PointStamped, 'antenna/contact_point', self._on_point, CONTROL_QOS)
        if s['dims'] == 3:
            self.create_subscription(Range, 'antenna/contact_distance', self._on_distance, CONTROL_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.result = None
        self.dropped = 0
        self.cpg = OneSource('oscillator events', s['event_source'])
        self.unpaired = (0, 0)           # (contacts without their event, events without their readings)
        early = (f', early from {s["min_contacts"]} at confidence {s["confidence_threshold"]:g}'
                 if s['confidence_threshold'] < 1.0 else '')
        unknown = '; unknown objects rejected' if s['reject_unknown'] else ''
        self.get_logger().info(f'model {self.model_path}: classes {", ".join(self.model.class_names)}; '
                               f'deciding after {s["contacts"]} contacts{early}{unknown}')

    def _recognizer(self, s: dict) -> Recognizer:
        try:
            return Recognizer(self.model, s['contacts'], s['confidence_threshold'], s['min_contacts'],
                              s['reject_unknown'])
        except ValueError as exc:
            raise ParameterError('reject_unknown' if s['reject_unknown'] else 'min_contacts', str(exc)) from None

    def _check_changes(self, changes: dict) -> None:
        self._recognizer({**self.settings, **changes})

    def _apply_changes(self, parameters) -> None:
        for parameter in parameters:
            if parameter.name in self.settings:
                self.settings[parameter.name] = parameter.value
        self.recognizer = self._recognizer(self.settings)

    def _drop(self, what: str) -> None:
        self.dropped += 1
        self.get_logger().warning(f'dropped {what} ({self.dropped} so far)', throttle_duration_sec=WARN_EVERY_S)

    def _on_event(self, msg: JointState) -> None:
        derivative = np.array(msg.velocity, float)
        if derivative.shape != (2,) or not np.all(np.isfinite(derivative)):
            return self._drop(f'an oscillator event that is not two finite numbers: {derivative.tolist()}')
        taken, line = self.cpg.accepts(msg.header.frame_id)
        if line:
            self.get_logger().warning(line)
        if taken and self.result is None:
            self.scan.add_event(derivative, stamp_to_ns(msg.header.stamp))
            self._maybe_decide()

    def _on_point(self, msg: PointStamped) -> None:
        point = np.array([msg.point.x, msg.point.y, msg.point.z])
        if not np.all(np.isfinite(point)):
            return self._drop(f'a contact point that is not finite: {point.tolist()}')
        if self.result is None:
            self.scan.add_reading(stamp_to_ns(msg.header.stamp), point=point)
            self._maybe_decide()

    def _on_distance(self, msg: Range) -> None:
        if not np.isfinite(msg.range) or msg.range < 0:
            return self._drop(f'a contact distance that is not a finite length: {msg.range}')
        if self.result is None:
            self.scan.add_reading(stamp_to_ns(msg.header.stamp), distance=msg.range)
            self._maybe_decide()

    def _maybe_decide(self) -> None:
        unpaired = self.scan.unpaired()
        if unpaired != self.unpaired:
            self.unpaired = unpaired
            self.get_logger().warning(
                f'messages were lost: {unpaired[0]} contacts came without their CPG event and {unpaired[1]} '
                'events without their contact readings; those contacts are left out of the scan')
        result = self.recognizer.decide(self.scan)
        if result is None:
            return
        self.result = result
        self.label_pub.publish(String(data=result.label))
        self.confidence_pub.publish(Float32(data=result.confidence))
        self.contacts_pub.publish(UInt32(data=result.contacts))
        novelty = ''
        if result.novelty is not None:
            self.novelty_pub.publish(Float32(data=result.novelty))
            novelty = f', novelty {result.novelty:.2f} x the threshold'
        when = 'early, at contact ' if result.early else 'at contact '
        self.get_logger().info(f'recognised {result.label} (confidence {result.confidence:.3f}{novelty}; '
                               f'{when}{result.contacts})')

    def _on_reset(self, request, response):
        contacts = len(self.scan)
        self.scan.clear()
        self.result = None
        self.unpaired = (0, 0)
        response.success = True
        response.message = f'cleared {contacts} contact samples; recognising a new object'
        self.get_logger().info(response.message)
        return response


    def destroy_node(self):
        lost = (f'; {self.unpaired[0]} contacts without their event, {self.unpaired[1]} events without their '
                'readings' if any(self.unpaired) else '')
        refused = f'; {self.cpg.summary()}' if self.cpg.refused else ''
        say_on_exit(self, f'stopped with {len(self.scan)} contacts paired{lost}{refused}')
        return super().destroy_node()


def main(args=None) -> int:
    return run(ClassifierNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
