"""A bare echo node, the baseline of bench_ros_latency.py: one JointState out per Bool in.

It does nothing cpg_node's shell would not also have to do (subscribe, build a 2-joint
JointState, publish), so the latency ratio shows what the Contour-Net step adds.
"""
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from contour_net.nodes.ros_params import CONTROL_QOS


class EchoNode(Node):
    def __init__(self):
        super().__init__('echo_node')
        self.pub = self.create_publisher(JointState, 'antenna/joint_commands', CONTROL_QOS)
        self.create_subscription(Bool, 'antenna/contact', self.echo, CONTROL_QOS)

    def echo(self, msg):
        out = JointState(name=['alpha', 'beta'], velocity=[0.0, 0.0])
        out.header.stamp = self.get_clock().now().to_msg()
        self.pub.publish(out)


def main():
    rclpy.init()
    node = EchoNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
