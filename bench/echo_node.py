"""A bare echo node, the baseline of bench_ros_latency.py: one JointState out per contact in.

It does nothing cpg_node's shell would not also have to do (subscribe, build a 2-joint
JointState, publish), so the latency ratio shows what the Contour-Net step adds.
"""
from rclpy.node import Node
from sensor_msgs.msg import JointState, Range

from contour_net.nodes.node_shell import CONTROL_QOS, run


class EchoNode(Node):
    NODE_NAME = 'echo_node'

    def __init__(self, **node_options):
        super().__init__(self.NODE_NAME, **node_options)
        self.pub = self.create_publisher(JointState, 'antenna/joint_commands', CONTROL_QOS)
        self.create_subscription(Range, 'antenna/contact', self.echo, CONTROL_QOS)

    def echo(self, msg):
        out = JointState(name=['alpha', 'beta'], velocity=[0.0, 0.0])
        out.header.stamp = self.get_clock().now().to_msg()
        self.pub.publish(out)


def main() -> int:
    return run(EchoNode)          # the same main as the package's nodes


if __name__ == '__main__':
    raise SystemExit(main())
