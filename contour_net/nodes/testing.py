"""Spinning the nodes in-process, for integration tests (ours and yours).

    from contour_net.nodes.cpg_node import CpgNode
    from sim_bridge.sim_node import SimNode
    from contour_net.nodes.testing import RosHarness

    with RosHarness() as ros:                      # own Context, a domain id of this process
        cpg = ros.add(CpgNode, {'contact_timeout': 30.0})
        sim = ros.add(SimNode, {'seed': 3, 'max_steps': 500})
        assert ros.spin_until(lambda: sim.antenna.step_count >= 500, timeout=60)

Each harness has a Context of its own, so tests do not share ROS state, on the ROS domain of
``unique_domain_id``: under this package's pytest every test gets a domain of its own
(test/conftest.py leases one, contour_net.system.ros_domain), so tests and test runs side by side do not
hear each other.
"""
from __future__ import annotations

import os
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor


def unique_domain_id() -> int:
    """The ROS domain for this test: ROS_DOMAIN_ID where it is set (test/conftest.py sets a leased
    one for every test), else one derived from the pid (1-100: not the default 0, low ports)."""
    chosen = os.environ.get('ROS_DOMAIN_ID', '').strip()
    return int(chosen) if chosen.isdigit() else 1 + os.getpid() % 100


class RosHarness:
    """Nodes on one executor in their own Context, spun until a condition holds."""

    def __init__(self, executor_class=SingleThreadedExecutor, domain_id: int | None = None):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=unique_domain_id() if domain_id is None else domain_id)
        self.executor = executor_class(context=self.context)
        self.nodes = []

    def add(self, node_class, parameters: dict | None = None, **kwargs):
        from rclpy.parameter import Parameter
        overrides = [Parameter(k, value=v) for k, v in (parameters or {}).items()]
        node = node_class(context=self.context, parameter_overrides=overrides, **kwargs)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def add_node(self, node):
        """A node made elsewhere (in this harness's context), spun and destroyed with the others."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def remove(self, node) -> None:
        """Take a node out of the spin and destroy it (the next test case in the same harness)."""
        self.nodes.remove(node)
        self.executor.remove_node(node)
        node.destroy_node()

    def spin_until(self, condition, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return condition()

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        for node in self.nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
