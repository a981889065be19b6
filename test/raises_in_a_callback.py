"""A node whose timer raises (the supervisor's composition test: a node that takes its group down)."""
from rclpy.node import Node

from contour_net.nodes.node_shell import component_of


class RaisesInACallback(Node):
    NODE_NAME = 'raises_in_a_callback'

    def __init__(self, **node_options):
        super().__init__(self.NODE_NAME, **node_options)
        self.declare_parameter('after_s', 1.0)
        self.create_timer(self.get_parameter('after_s').value, self._tick)

    def _tick(self):
        self.get_logger().info('about to divide by zero')
        return 1 / 0


COMPONENT = component_of(RaisesInACallback)
