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

Learning on the robot (beyond the paper): a name on ``antenna/teach`` (std_msgs/String) makes the
next ``teach_scans`` whole scans of the antenna (``contacts`` each, no early decisions) be learnt
as that object (ShapeModel.learn: a new name becomes a new class), each scan cleared once learnt
so the antenna goes on tracing; ``antenna/teach_status`` (std_msgs/String, latched) says how far
it is, and an empty name stops. ``~/save_model`` (std_srvs/Trigger) writes the model to
``save_path``, and ``save_on_exit`` does so when the node stops.

Events are taken from one CPG instance and points and distances from one sensing instance (their
tags in frame_id; a stray publisher beside them is refused and counted), and paired with readings
by stamp: a contact whose event or readings were lost is
left out and said so in a warning, never paired with another contact's half.

``head: pair`` (beyond the paper) recognises a head's two antennae together: each antenna's topics
under its namespace (``left/antenna/...``, ``right/antenna/...``; contact points in the head frame,
turned into the antenna's own frame as the offline pair does), one scan each, decided on their
fused posterior (contour_net.recognition.fusion.PairRecognizer, ``fusion_weight``). The label,
confidence and contact count are the head's; ``antenna/shape_antenna_contacts``
(std_msgs/UInt32MultiArray, left then right) says how many contacts each antenna gave.
"""
from __future__ import annotations

if __name__ == '__main__':        # run as a program: a stop during the imports below ends it quietly
    from contour_net.stop_signals import leave_quietly_on_stop
    leave_quietly_on_stop()

import numpy as np
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState, Range
from std_msgs.msg import Float32, MultiArrayDimension, String, UInt32, UInt32MultiArray
from std_srvs.srv import Trigger

from contour_net.recognition.classifier import ShapeModel
from contour_net.nodes.settings import CLASSIFIER_NODE_SETTINGS, defaults
from contour_net.model.params import ParameterError
from contour_net.model.pair import HEAD_PAIR, SIDES, side_node, topic_prefix
from contour_net.recognition.fusion import PairRecognizer
from contour_net.recognition.live import UNKNOWN, ContactScan, Recognizer
from contour_net.nodes.node_shell import (CONTROL_QOS, LATCHED_QOS, OneSource, ReadingSources, declare,
                                          refuse_or_accept, run, say_on_exit, stamp_to_ns, component_of)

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
        self.pair = s['head'] == 'pair'
        if self.pair and s['dims'] != 3:
            raise ParameterError('head', f'a head of two antennae is recognised in 3D only, not with dims {s["dims"]}')
        self.sides = SIDES if self.pair else ('',)
        self.scans = [ContactScan(s['dims'], s['dt'], s['contacts'], s['object_size'] or None) for _ in self.sides]
        self.recognizer = self._recognizer(s)
        specs = {spec.name: spec for spec in CLASSIFIER_NODE_SETTINGS}
        self.add_on_set_parameters_callback(refuse_or_accept(specs, self._check_changes))
        self.add_post_set_parameters_callback(self._apply_changes)

        self.label_pub = self.create_publisher(String, 'antenna/shape_label', LATCHED_QOS)
        self.confidence_pub = self.create_publisher(Float32, 'antenna/shape_confidence', LATCHED_QOS)
        self.contacts_pub = self.create_publisher(UInt32, 'antenna/shape_contacts', LATCHED_QOS)
        self.novelty_pub = self.create_publisher(Float32, 'antenna/shape_novelty', LATCHED_QOS)
        self.antenna_contacts_pub = (self.create_publisher(UInt32MultiArray, 'antenna/shape_antenna_contacts',
                                                           LATCHED_QOS) if self.pair else None)
        self.cpgs = []
        self.readings = ReadingSources(self)      # the points and distances, from one sender a topic
        for row, side in enumerate(self.sides):
            prefix = topic_prefix(side)
            self.create_subscription(JointState, prefix + 'antenna/oscillator_event',
                                     lambda msg, row=row: self._on_event(row, msg), CONTROL_QOS)
            self.create_subscription(PointStamped, prefix + 'antenna/contact_point',
                                     lambda msg, row=row: self._on_point(row, msg), CONTROL_QOS)
            if s['dims'] == 3:
                self.create_subscription(Range, prefix + 'antenna/contact_distance',
                                         lambda msg, row=row: self._on_distance(row, msg), CONTROL_QOS)
            self.cpgs.append(OneSource(f'{prefix}oscillator events', side_node(side, s['event_source'])))
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.teach_status_pub = self.create_publisher(String, 'antenna/teach_status', LATCHED_QOS)
        self.create_subscription(String, 'antenna/teach', self._on_teach, LATCHED_QOS)
        self.create_service(Trigger, '~/save_model', self._on_save_model)
        self.teaching = None             # (name, scans learnt so far) while a name is being taught
        self.unsaved = 0                 # scans learnt since the model was loaded or last saved
        self.result = None
        self.dropped = 0
        self.unpaired = (0, 0)           # (contacts without their event, events without their readings)
        early = (f', early from {s["min_contacts"]} at confidence {s["confidence_threshold"]:g}'
                 if s['confidence_threshold'] < 1.0 else '')
        unknown = '; unknown objects rejected' if s['reject_unknown'] else ''
        head = f'; a head of two antennae ({", ".join(SIDES)}), fused with weight {s["fusion_weight"]:g}' if self.pair else ''
        self.get_logger().info(f'model {self.model_path}: classes {", ".join(self.model.class_names)}; '
                               f'deciding after {s["contacts"]} contacts{early}{unknown}{head}')

    @property
    def scan(self) -> ContactScan:
        """The single antenna's scan (a head has one per antenna: ``scans``)."""
        return self.scans[0]

    @property
    def cpg(self) -> OneSource:
        return self.cpgs[0]

    def _recognizer(self, s: dict):
        if s['head'] == 'pair' and s['reject_unknown']:
            raise ParameterError('reject_unknown', 'unknown objects are rejected for one antenna\'s scan, not a head\'s')
        try:
            rule = Recognizer(self.model, s['contacts'], s['confidence_threshold'], s['min_contacts'],
                              s['reject_unknown'])
        except ValueError as exc:
            raise ParameterError('reject_unknown' if s['reject_unknown'] else 'min_contacts', str(exc)) from None
        return PairRecognizer(rule, s['fusion_weight']) if s['head'] == 'pair' else rule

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

    def _on_event(self, row: int, msg: JointState) -> None:
        derivative = np.array(msg.velocity, float)
        if derivative.shape != (2,) or not np.all(np.isfinite(derivative)):
            return self._drop(f'an oscillator event that is not two finite numbers: {derivative.tolist()}')
        taken, line = self.cpgs[row].accepts(msg.header.frame_id)
        if line:
            self.get_logger().warning(line)
        if taken and self.result is None:
            self.scans[row].add_event(derivative, stamp_to_ns(msg.header.stamp))
            self._maybe_decide()

    def _on_point(self, row: int, msg: PointStamped) -> None:
        if not self.readings.take(f'{topic_prefix(self.sides[row])}antenna/contact_point', msg.header.frame_id):
            return
        point = np.array([msg.point.x, msg.point.y, msg.point.z])
        if not np.all(np.isfinite(point)):
            return self._drop(f'a contact point that is not finite: {point.tolist()}')
        if self.pair:                      # head frame -> the antenna's own, as its scans were trained
            point = HEAD_PAIR[row].own_frame(point[None])[0]
        if self.result is None:
            self.scans[row].add_reading(stamp_to_ns(msg.header.stamp), point=point)
            self._maybe_decide()

    def _on_distance(self, row: int, msg: Range) -> None:
        if not self.readings.take(f'{topic_prefix(self.sides[row])}antenna/contact_distance', msg.header.frame_id):
            return
        if not np.isfinite(msg.range) or msg.range < 0:
            return self._drop(f'a contact distance that is not a finite length: {msg.range}')
        if self.result is None:
            self.scans[row].add_reading(stamp_to_ns(msg.header.stamp), distance=msg.range)
            self._maybe_decide()

    def _maybe_decide(self) -> None:
        unpaired = tuple(int(sum(parts)) for parts in zip(*(scan.unpaired() for scan in self.scans)))
        if unpaired != self.unpaired:
            self.unpaired = unpaired
            self.get_logger().warning(
                f'messages were lost: {unpaired[0]} contacts came without their CPG event and {unpaired[1]} '
                'events without their contact readings; those contacts are left out of the scan')
        if self.teaching is not None:
            return self._maybe_learn()
        result = self.recognizer.decide(self.scans if self.pair else self.scan)
        if result is None:
            return
        self.result = result
        per_antenna = ''
        if self.pair:
            counts = [len(scan) for scan in self.scans]
            message = UInt32MultiArray(data=counts)
            message.layout.dim = [MultiArrayDimension(label='antenna: ' + ', '.join(SIDES), size=len(counts),
                                                      stride=len(counts))]
            self.antenna_contacts_pub.publish(message)
            per_antenna = ' (' + ', '.join(f'{side} {n}' for side, n in zip(SIDES, counts)) + ')'

        self.label_pub.publish(String(data=result.label))
        self.confidence_pub.publish(Float32(data=result.confidence))
        self.contacts_pub.publish(UInt32(data=result.contacts))
        novelty = ''
        if result.novelty is not None:
            self.novelty_pub.publish(Float32(data=result.novelty))
            novelty = f', novelty {result.novelty:.2f} x the threshold'
        when = 'early, at contact ' if result.early else 'at contact '
        self.get_logger().info(f'recognised {result.label} (confidence {result.confidence:.3f}{novelty}; '
                               f'{when}{result.contacts}{per_antenna})')

    def _on_teach(self, msg: String) -> None:
        name = msg.data.strip()
        if not name:
            if self.teaching is not None:
                self._teach_status(f'{self.teaching[0]}: stopped after {self.teaching[1]} scans')
            self.teaching = None
            return
        refusal = self._teach_refusal(name)
        if refusal:
            return self._refuse_teaching(name, refusal)
        for scan in self.scans:
            scan.clear()
        self.result = None
        self.teaching = (name, 0)
        known = 'more scans of' if name in self.model.class_names else 'a new object,'
        self._teach_status(f'{name}: 0 of {self.settings["teach_scans"]} scans learnt')
        self.get_logger().info(f'teaching {known} {name}: the next {self.settings["teach_scans"]} whole scans of '
                               f'{self.settings["contacts"]} contacts')

    def _teach_refusal(self, name: str) -> str:
        """Why ``name`` cannot be taught ('' if it can)."""
        if self.pair:
            return 'a head\'s two antennae are not taught (one antenna\'s scans are)'
        if not self.model.learnable:
            return f'{self.model_path}: {self.model.why_not_learnable}'
        if name == UNKNOWN:
            return f'"{UNKNOWN}" is what an object unlike all known ones is called, not a name to teach'
        return ''

    def _refuse_teaching(self, name: str, reason: str) -> None:
        self.teaching = None
        self.get_logger().error(f'cannot teach {name!r}: {reason}')
        self._teach_status(f'{name}: refused: {reason}')

    def _maybe_learn(self) -> None:
        """While teaching: a whole scan is learnt as the taught name, then cleared for the next."""
        if len(self.scan) < self.settings['contacts']:
            return
        name, done = self.teaching
        try:
            record = self.model.learn(self.scan.dataset(self.model.class_names), label=name)
        except ValueError as exc:       # a model that cannot learn this (it says why); the node goes on
            self.scan.clear()
            return self._refuse_teaching(name, str(exc))
        done += 1
        self.unsaved += 1
        self.scan.clear()
        if done >= self.settings['teach_scans']:
            self.teaching = None
            self._teach_status(f'{name}: learnt from {done} scans')
            self.get_logger().info(f'learnt {name} from {done} scans; classes now {", ".join(self.model.class_names)}')
        else:
            self.teaching = (name, done)
            self._teach_status(f'{name}: {done} of {self.settings["teach_scans"]} scans learnt')
            if record['new_classes']:
                self.get_logger().info(f'{name} is a new class: {", ".join(self.model.class_names)}')

    def _teach_status(self, text: str) -> None:
        self.teach_status_pub.publish(String(data=text))

    def _save_model(self) -> str:
        """Write the model to save_path (atomically); the path, or ValueError saying why not."""
        path = self.settings['save_path']
        if not path:
            raise ValueError('save_path is not set')
        written = self.model.save(path)
        self.unsaved = 0
        return written

    def _on_save_model(self, request, response):
        try:
            path = self._save_model()
        except (ValueError, OSError) as exc:
            response.success, response.message = False, f'model not saved: {exc}'
            self.get_logger().error(response.message)
            return response
        response.success = True
        response.message = f'wrote {path} ({len(self.model.class_names)} classes: {", ".join(self.model.class_names)})'
        self.get_logger().info(response.message)
        return response

    def _on_reset(self, request, response):
        contacts = sum(len(scan) for scan in self.scans)
        for scan in self.scans:
            scan.clear()
        self.result = None
        self.unpaired = (0, 0)
        response.success = True
        response.message = f'cleared {contacts} contact samples; recognising a new object'
        self.get_logger().info(response.message)
        return response


    def destroy_node(self):
        if self.settings['save_on_exit'] and self.unsaved:
            try:
                say_on_exit(self, f'saved the model it learnt to {self._save_model()}')
            except (ValueError, OSError) as exc:
                say_on_exit(self, f'could not save the model it learnt: {exc}')
        lost = (f'; {self.unpaired[0]} contacts without their event, {self.unpaired[1]} events without their '
                'readings' if any(self.unpaired) else '')
        refused = ''.join(f'; {cpg.summary()}' for cpg in self.cpgs if cpg.refused) + self.readings.summary()
        paired = ', '.join(f'{side} {len(scan)}' for side, scan in zip(SIDES, self.scans)) if self.pair else len(self.scan)
        say_on_exit(self, f'stopped with {paired} contacts paired{lost}{refused}')
        return super().destroy_node()


# composed with other nodes in one process (contour_net.system.container)
COMPONENT = component_of(ClassifierNode)


def main(args=None) -> int:
    return run(ClassifierNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
