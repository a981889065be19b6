"""marker_node: a live view of a run as ``antenna/markers`` (visualization_msgs/MarkerArray).

Subscribes ``antenna/joint_states``, ``antenna/contact_point`` and, when a simulator draws
its object, ``antenna/object_marker`` (latched); publishes at ``rate`` (a few Hz: a viewer
needs no more) one MarkerArray with the antenna (base to tip at the latest joint angles),
the last ``max_contacts`` contact points and the object. RViz2 and Foxglove show it live,
and from a bag of the run. Works the same on the real antenna (no object then).

``head: pair`` draws a head's two antennae (``left/antenna/...``, ``right/antenna/...``), each from
its mount (contour_net.model.pair.HEAD_PAIR) in the head frame, and each antenna's contacts,
one colour per antenna.
"""
from __future__ import annotations

if __name__ == '__main__':        # run as a program: a stop during the imports below ends it quietly
    from contour_net.stop_signals import leave_quietly_on_stop
    leave_quietly_on_stop()

from collections import deque

import numpy as np
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from contour_net.model.antenna import AntennaModel
from contour_net.model.pair import HEAD_PAIR, SIDES, side_joint_names, topic_prefix
from contour_net.nodes.settings import MARKER_NODE_SETTINGS, defaults
from contour_net.nodes.markers import antenna_marker, contacts_marker
from contour_net.nodes.node_shell import (CONTROL_QOS, LATCHED_QOS, OBSERVER_QOS, ReadingSources, declare, joint_values,
                                          run, component_of)


class MarkerNode(Node):
    NODE_NAME = 'marker_node'

    def __init__(self, **node_options):
        super().__init__(self.NODE_NAME, **node_options)
        s = self.settings = declare(self, MARKER_NODE_SETTINGS, defaults(MARKER_NODE_SETTINGS))
        pair = s['head'] == 'pair'
        self.sides = SIDES if pair else ('',)
        self.bases = [np.asarray(m.base, float) for m in HEAD_PAIR] if pair else [np.zeros(3)]
        self.antennae = ([m.antenna(s['antenna_length']) for m in HEAD_PAIR] if pair
                         else [AntennaModel(length=s['antenna_length'])])
        self.joints = [None] * len(self.sides)
        self.contacts = [deque(maxlen=s['max_contacts']) for _ in self.sides]
        self.object = None
        self.readings = ReadingSources(self)      # one sender a topic: a stray's antenna is not drawn
        for row, side in enumerate(self.sides):
            prefix, names = topic_prefix(side), side_joint_names(side, s['joint_names'])
            self.create_subscription(JointState, prefix + 'antenna/joint_states',
                                     lambda msg, row=row, names=names: self._on_joints(row, names, msg), OBSERVER_QOS)
            self.create_subscription(PointStamped, prefix + 'antenna/contact_point',
                                     lambda msg, row=row: self._on_point(row, msg), OBSERVER_QOS)
        self.create_subscription(Marker, 'antenna/object_marker', self._on_object, LATCHED_QOS)
        self.markers_pub = self.create_publisher(MarkerArray, 'antenna/markers', CONTROL_QOS)
        self.create_timer(1.0 / s['rate'], self._publish)

    def _on_joints(self, row: int, names: list, msg: JointState) -> None:
        if not self.readings.take(f'{topic_prefix(self.sides[row])}antenna/joint_states', msg.header.frame_id):
            return
        values = joint_values(msg, names, 'position')
        if values is not None:
            self.joints[row] = values[0]

    def _on_point(self, row: int, msg: PointStamped) -> None:
        if not self.readings.take(f'{topic_prefix(self.sides[row])}antenna/contact_point', msg.header.frame_id):
            return
        self.contacts[row].append((msg.point.x, msg.point.y, msg.point.z))

    def _on_object(self, msg: Marker) -> None:
        self.object = msg

    def _publish(self) -> None:
        if all(joints is None for joints in self.joints):
            return
        stamp, frame = self.get_clock().now().to_msg(), self.settings['frame_id']
        width = 0.005 * self.antennae[0].length
        markers = []
        for side, base, antenna, joints, contacts in zip(self.sides, self.bases, self.antennae, self.joints,
                                                         self.contacts):
            if joints is not None:
                markers.append(antenna_marker(base, antenna.tip(base, joints), width, frame, stamp, side))
            markers.append(contacts_marker(list(contacts), 3 * width, frame, stamp, side))
        if self.object is not None:
            markers.append(self.object)
        self.markers_pub.publish(MarkerArray(markers=markers))


# composed with other nodes in one process (contour_net.system.container)
COMPONENT = component_of(MarkerNode)


def main(args=None) -> int:
    return run(MarkerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
