"""A stray sensing node of another system, started by hand on our domain: every period it publishes
what a simulator or driver publishes on our topics: its joint states and contact flag, and while it
touches (3 periods in 10) a normal, a point and a distance, stamped k * dt as a lock-step sim_node
stamps its frames, so its readings fall on our frames' stamps. Its tag has no system token: it is
not of our system (test_determinism).

    python test/stray_readings.py [--ros-args -p rate:=200.0]   # 'stray readings: publishing', a count at exit
"""
import sys

from geometry_msgs.msg import PointStamped, Vector3Stamped
from rclpy.node import Node
from sensor_msgs.msg import JointState, Range

from contour_net.nodes.node_shell import CONTROL_QOS, contact_message, instance_tag, ns_to_stamp, run

DT_NS = 20_000_000


class StrayReadings(Node):
    NODE_NAME = 'stray_sensor'

    def __init__(self, **node_options):
        super().__init__(self.NODE_NAME, **node_options)
        rate_hz = self.declare_parameter('rate', 200.0).value
        self.tag, self.k = instance_tag(self), 0
        self.pubs = {kind: self.create_publisher(msg_type, f'antenna/{kind}', CONTROL_QOS) for kind, msg_type in
                     (('joint_states', JointState), ('contact_normal', Vector3Stamped), ('contact', Range),
                      ('contact_point', PointStamped), ('contact_distance', Range))}
        self.create_timer(1.0 / rate_hz, self._publish)

    def _publish(self):
        stamp = ns_to_stamp(self.k * DT_NS)
        joints = JointState(name=['alpha', 'beta'], position=[0.3, -0.2], velocity=[0.1, 0.1])
        normal, point = Vector3Stamped(), PointStamped()
        normal.vector.x = normal.vector.y = 1.0
        point.point.x, point.point.y, point.point.z = 30.0, 5.0, -3.0
        distance = Range(min_range=0.0, max_range=38.0, range=20.0)
        for msg in (joints, normal, point, distance):
            msg.header.stamp, msg.header.frame_id = stamp, self.tag
        touching = self.k % 10 < 3
        for kind, msg in (('joint_states', joints), ('contact_normal', normal),
                          ('contact', contact_message(touching, stamp, self.tag)), ('contact_point', point),
                          ('contact_distance', distance)):
            if touching or kind in ('joint_states', 'contact'):
                self.pubs[kind].publish(msg)
        if self.k == 0:
            print('stray readings: publishing', flush=True)
        self.k += 1

    def destroy_node(self):
        print(f'stray readings: published {self.k} periods as {self.tag}', flush=True)
        return super().destroy_node()


if __name__ == '__main__':          # stopped as the package's nodes are (node_shell.run: SIGINT or SIGTERM)
    sys.exit(run(StrayReadings))
