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
    """The checker itself, on the project's graph with one wrong module or edge of each kind planted."""
    graph = import_graph.project_graph()
    graph['contour_net.loose_module'] = {'numpy'}                                     # in no room
    graph['contour_net.model.hopf'] = graph['contour_net.model.hopf'] | {'contour_net.experiments.tracing'}
    graph['sim_bridge.world3d'] = graph['sim_bridge.world3d'] | {'contour_net.experiments.tracing'}
    graph['contour_net.recognition.scans'] = graph['contour_net.recognition.scans'] | {'sim_bridge.shapes3d'}
    graph['contour_net.model.antenna'] = graph['contour_net.model.antenna'] | {'rclpy'}
    graph['sim_bridge.simulated_antenna'] = graph['sim_bridge.simulated_antenna'] | {'dynamixel_sdk'}
    graph['contour_net.recognition.features'] = graph['contour_net.recognition.features'] | {
        'contour_net.hardware.contact_sensing'}
    found = '\n'.join(import_graph.violations(graph))
    assert 'contour_net.loose_module is in no layer' in found
    assert ('contour_net.model.hopf (model) imports contour_net.experiments.tracing (offline engine), '
            'a layer above it') in found
    assert 'sim_bridge.world3d (worlds) imports contour_net.experiments.tracing (offline engine)' in found
    assert ('contour_net.recognition.live loads contour_net.recognition.scans, which imports sim_bridge.shapes3d '
            '(what runs on the robot must not load the simulator)') in found
    assert 'contour_net.model.antenna loads contour_net.model.antenna, which imports rclpy' in found
    assert ('sim_bridge.dynamixel_emulator loads sim_bridge.simulated_antenna, which imports dynamixel_sdk '
            "(the emulator must not share the driver's code)") in found
    assert 'contour_net.recognition.features imports contour_net.hardware.contact_sensing: ' in found
    # and without the plants, none of it
    clean = '\n'.join(import_graph.violations(import_graph.project_graph()))
    assert 'loose_module' not in clean and 'a layer above' not in clean


def test_every_module_of_contour_net_lives_in_a_room_and_the_root_holds_only_what_architecture_names():
    """contour_net/ itself: __init__, __main__ and the one module ARCHITECTURE.md names there."""
    root = [name for name in sorted(os.listdir(os.path.join(ROOT, 'contour_net'))) if name.endswith('.py')]
    assert root == ['__init__.py', '__main__.py', 'stop_signals.py'], root
    with open(os.path.join(ROOT, 'docs', 'ARCHITECTURE.md')) as f:
        assert 'contour_net/stop_signals.py' in f.read()


PYBULLET_BLOCKED = r'''
import importlib.abc, sys

class BlockSimulator(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('pybullet', 'pybullet_data', 'sim_bridge', 'matplotlib'):
            raise ImportError(f'{name} is blocked in this test')
        return None

sys.meta_path.insert(0, BlockSimulator())
import numpy as np
import contour_net.recognition.live, contour_net.recognition.classifier, contour_net.recognition.features, contour_net.model.controller
import contour_net.model.params, contour_net.nodes.settings, contour_net.recognition.scans, contour_net.model.shapes
import contour_net.nodes.node_shell, contour_net.nodes.cpg_node, contour_net.nodes.classifier_node
import contour_net.hardware.contact_sensing, contour_net.nodes.contact_node, contour_net.nodes.marker_node
import contour_net.hardware.dynamixel, contour_net.nodes.dynamixel_node
from contour_net.recognition.classifier import ShapeModel
from contour_net.recognition.models import default_model_path
from contour_net.recognition.live import Recognizer
from contour_net.recognition.scans import single_scan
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
from contour_net.nodes.dynamixel_node import DynamixelNode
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
