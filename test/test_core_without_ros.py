"""The core imports and runs with rclpy absent: a fresh interpreter that cannot import it."""
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

PROGRAM = r'''
import importlib.abc, sys

class BlockROS(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('rclpy', 'rosidl_runtime_py', 'std_msgs', 'sensor_msgs', 'geometry_msgs', 'std_srvs',
                                  'rosgraph_msgs', 'rcl_interfaces'):
            raise ImportError(f'{name} is blocked in this test')
        return None

sys.meta_path.insert(0, BlockROS())
import contour_net, contour_net.model.hopf, contour_net.model.controller, contour_net.model.params
import contour_net.experiments.tracing, contour_net.experiments.robustness, contour_net.cli.main
import sim_bridge.planar_world, sim_bridge.shapes2d
import contour_net.recognition.live, contour_net.nodes.settings, sim_bridge.simulated_antenna
import contour_net.bag.format, contour_net.bag.reader, contour_net.bag.writer, contour_net.bag.recovery, contour_net.bag.msgdefs, contour_net.bag.info, contour_net.system.supervisor
from contour_net.model.params import default_params
from contour_net.experiments.tracing import trace_planar_shape
summary, _, _ = trace_planar_shape('circle', default_params(2), seed=1, steps=800)
assert summary['contacts'] > 3, summary
for module in list(sys.modules):   # the node shells are the only ROS users; their settings (ParamSpecs) and
    # the system token the supervisor hands them (identity) are ROS-free
    assert module in ('contour_net.nodes', 'contour_net.nodes.settings', 'contour_net.nodes.identity') or not module.startswith(
        ('contour_net.nodes', 'sim_bridge.sim_node')), module
try:
    import rclpy
except ImportError:
    print('CORE-OK')
'''


def test_core_runs_without_rclpy():
    proc = subprocess.run([sys.executable, '-c', PROGRAM], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert 'CORE-OK' in proc.stdout
