"""Layers that only point down: the import graph read from the source, and a run with pybullet blocked."""
from __future__ import annotations

import os
import subprocess
import sys

import import_graph

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_no_import_points_up_a_layer_or_from_the_recognition_path_into_the_simulator():
    assert import_graph.violations(import_graph.project_graph()) == []


def test_the_rules_catch_each_kind_of_wrong_import():
    """The checker itself, on a graph with one wrong edge of each kind added."""
    graph = import_graph.project_graph()
    graph['sim_bridge.world3d'] = graph['sim_bridge.world3d'] | {'contour_net.tracing'}
    graph['contour_net.scans'] = graph['contour_net.scans'] | {'sim_bridge.shapes3d'}
    graph['contour_net.hopf'] = graph['contour_net.hopf'] | {'rclpy'}
    graph['sim_bridge.simulated_antenna'] = graph['sim_bridge.simulated_antenna'] | {'dynamixel_sdk'}
    found = '\n'.join(import_graph.violations(graph))
    assert ('sim_bridge.dynamixel_emulator loads sim_bridge.simulated_antenna, which imports dynamixel_sdk '
            "(the emulator must not share the driver's code)") in found
    assert 'sim_bridge.world3d imports contour_net.tracing' in found
    assert 'contour_net.recognition loads contour_net.scans, which imports sim_bridge.shapes3d' in found
    assert 'contour_net.hopf loads contour_net.hopf, which imports rclpy' in found
    assert 'contour_net.scans (model core (contour_net)) imports sim_bridge.shapes3d (worlds (sim_bridge))' in found


PYBULLET_BLOCKED = r'''
import importlib.abc, sys

class BlockSimulator(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('pybullet', 'pybullet_data', 'sim_bridge', 'matplotlib'):
            raise ImportError(f'{name} is blocked in this test')
        return None

sys.meta_path.insert(0, BlockSimulator())
import numpy as np
import contour_net.recognition, contour_net.classifier, contour_net.features, contour_net.controller
import contour_net.params, contour_net.node_settings, contour_net.scans, contour_net.shapes
import contour_net.nodes.node_shell, contour_net.nodes.cpg_node, contour_net.nodes.classifier_node
import contour_net.contact_sensing, contour_net.nodes.contact_node, contour_net.nodes.marker_node
import contour_net.hardware.dynamixel, contour_net.hardware.dynamixel_node
from contour_net.classifier import ShapeModel
from contour_net.models import default_model_path
from contour_net.recognition import Recognizer
from contour_net.scans import single_scan
model = ShapeModel.load(default_model_path())
rng = np.random.default_rng(0)
scan = single_scan(3, rng.normal(size=(35, 2)), rng.uniform(0.5, 1.0, 35), np.arange(35) * 90, rng.normal(size=(35, 3)),
                   model.class_names)
assert model.predict(scan)[0] in model.class_names
import rclpy
import rclpy.parameter
from contour_net.nodes.classifier_node import ClassifierNode
from contour_net.nodes.contact_node import ContactNode
from contour_net.nodes.cpg_node import CpgNode
from contour_net.nodes.marker_node import MarkerNode
rclpy.init(args=[], domain_id=DOMAIN)
for node_class in (ClassifierNode, CpgNode, ContactNode, MarkerNode):   # built as on the robot, then destroyed
    node_class().destroy_node()
from contour_net.hardware.dynamixel import DynamixelError
from contour_net.hardware.dynamixel_node import DynamixelNode
try:                                        # the driver gets as far as the port: there is none here
    DynamixelNode(parameter_overrides=[rclpy.parameter.Parameter('port', value='/nonexistent/ttyUSB9')])
    raise AssertionError('dynamixel_node started without a port')
except DynamixelError as exc:
    assert 'cannot open port /nonexistent/ttyUSB9' in str(exc), exc
rclpy.shutdown()
assert not [m for m in sys.modules if m.split('.')[0] in ('pybullet', 'sim_bridge', 'matplotlib')]
print('RECOGNITION-WITHOUT-SIMULATOR-OK')
'''


def test_the_recognition_path_and_the_node_shells_import_and_classify_with_pybullet_blocked():
    """What runs on the real antenna: recognition, classifier, features, controller, params and
    the cpg/classifier node shells (imported, and built as nodes), in a fresh interpreter that cannot import the simulator (nor
    matplotlib, which a robot need not have)."""
    from contour_net.nodes.testing import unique_domain_id
    program = PYBULLET_BLOCKED.replace('DOMAIN', str(unique_domain_id()))
    proc = subprocess.run([sys.executable, '-c', program], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert 'RECOGNITION-WITHOUT-SIMULATOR-OK' in proc.stdout
