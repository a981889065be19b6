"""A node whose timer raises once its trigger file exists (the supervisor's composition test: a
node that takes its group down, at the moment the test chooses)."""
import os

from rclpy.node import Node

from contour_net.nodes.node_shell import component_of


class RaisesInACallback(Node):
    NODE_NAME = 'raises_in_a_callback'

    def __init__(self, **node_options):
        super().__init__(self.NODE_NAME, **node_options)
        self.trigger = self.declare_parameter('trigger', '').value
        self.create_timer(0.05, self._tick)

    def _tick(self):
        if self.trigger and os.path.exists(self.trigger):
            self.get_logger().info('about to divide by zero')
            return 1 / 0


COMPONENT = component_of(RaisesInACallback)
