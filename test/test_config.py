"""config/ stays true to the parameters the nodes declare (contour_net.nodes.settings)."""
import os
import re

import pytest

from contour_net.nodes.settings import (CLASSIFIER_NODE_SETTINGS, CONTACT_NODE_SETTINGS, CPG_NODE_SETTINGS,
                                        DYNAMIXEL_NODE_SETTINGS, EMULATOR_NODE_SETTINGS, MARKER_NODE_SETTINGS,
                                        SIM_NODE_SETTINGS, defaults)
from contour_net.model.params import CONTOUR_NET_PARAMS, ContourNetParams, read_params_file

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, 'config')
SPECS = {'cpg_node': CPG_NODE_SETTINGS, 'sim_node': SIM_NODE_SETTINGS, 'classifier_node': CLASSIFIER_NODE_SETTINGS,
         'contact_node': CONTACT_NODE_SETTINGS, 'marker_node': MARKER_NODE_SETTINGS,
         'dynamixel_node': DYNAMIXEL_NODE_SETTINGS, 'dynamixel_emulator': EMULATOR_NODE_SETTINGS}
MODEL_NAMES = {spec.name for spec in CONTOUR_NET_PARAMS}


@pytest.mark.parametrize('name', ['cpg_node.yaml', 'sim_node_3d.yaml', 'sim_node_2d.yaml',
                                  'classifier_node.yaml', 'real_antenna.yaml', 'contact_node.yaml',
                                  'marker_node.yaml', 'dynamixel_node.yaml', 'dynamixel_emulator.yaml'])
def test_node_settings_files_hold_declared_parameters_with_valid_values(name):
    for node, values in read_params_file(os.path.join(CONFIG, name)).items():
        specs = {spec.name: spec for spec in SPECS[node]}
        assert set(values) == set(specs), f'{name}: {node} keys differ from the declared settings'
        for key, value in values.items():
            specs[key].check(value)


@pytest.mark.parametrize('name, node', [('cpg_node.yaml', 'cpg_node'), ('sim_node_3d.yaml', 'sim_node'),
                                        ('classifier_node.yaml', 'classifier_node'), ('contact_node.yaml', 'contact_node'),
                                        ('marker_node.yaml', 'marker_node'), ('dynamixel_node.yaml', 'dynamixel_node'),
                                        ('dynamixel_emulator.yaml', 'dynamixel_emulator')])
def test_default_files_repeat_the_declared_defaults(name, node):
    assert read_params_file(os.path.join(CONFIG, name))[node] == defaults(SPECS[node])


@pytest.mark.parametrize('dims', [2, 3])
def test_model_files_hold_exactly_table_1(dims):
    values = read_params_file(os.path.join(CONFIG, f'contour_net_{dims}d.yaml'))['cpg_node']
    assert set(values) == MODEL_NAMES
    ContourNetParams(**values)


def test_the_foxglove_layout_shows_the_topics_the_nodes_publish():
    """config/foxglove_layout.json: every panel its layout tree names is configured, the 3D panel
    shows marker_node's topic in the markers' frame, the message panels the classifier's results."""
    import json

    from contour_net.nodes.settings import MARKER_NODE_SETTINGS
    with open(os.path.join(CONFIG, 'foxglove_layout.json')) as f:
        layout = json.load(f)

    def panels(tree):
        return [tree] if isinstance(tree, str) else panels(tree['first']) + panels(tree['second'])

    assert set(panels(layout['layout'])) == set(layout['configById'])
    view = layout['configById']['3D!contournet']
    assert list(view['topics']) == ['/antenna/markers']
    assert view['followTf'] == defaults(MARKER_NODE_SETTINGS)['frame_id']
    shown = {c['topicPath'] for k, c in layout['configById'].items() if k.startswith('RawMessages')}
    assert shown == {'/antenna/shape_label', '/antenna/shape_confidence'}


MACHINE_PATHS = re.compile(r'(?<![\w.~])/(?:work|home|root|Users|srv)/[\w.-]+')


def test_readme_and_docs_name_no_path_of_a_developers_machine():
    """Pasted output in the README and docs says ~/contour_net or a relative path: a reader's
    checkout is elsewhere, and a path of ours only confuses."""
    found = []
    for folder in ('.', 'docs', 'msg_docs'):
        for name in sorted(os.listdir(os.path.join(ROOT, folder))):
            if name.endswith('.md'):
                with open(os.path.join(ROOT, folder, name)) as f:
                    found += [f'{folder}/{name}:{n}: {line.strip()[:100]}' for n, line in enumerate(f, 1)
                              if MACHINE_PATHS.search(line)]
    assert not found, '\n'.join(found)
    assert MACHINE_PATHS.search('model /work/main/contour_net/x.npz') and not MACHINE_PATHS.search('~/contour_net/x')


def test_the_readmes_servos_are_the_drivers_table():
    """README's real-antenna section offers, for current sensing, exactly the families of
    hardware.dynamixel.SERVO_MODELS that report motor current, and names those that report load."""
    from contour_net.hardware.dynamixel import SERVO_MODELS, models_reporting_current
    text = open(os.path.join(ROOT, 'README.md')).read()
    offered = re.search(r'Two Dynamixel X-series servos \(([^,]+(?:, [^,]+)*) or (\w+), protocol 2\.0', text)
    assert offered, 'README no longer lists the servos'
    families = [*offered.group(1).split(', '), offered.group(2)]
    assert families == models_reporting_current()
    load = {m.name.split('-')[0].lstrip('2') for m in SERVO_MODELS.values() if not m.reports_current}
    sentence = text[offered.end():offered.end() + 300]
    assert all(family in sentence for family in load), (load, sentence)


def test_the_emulators_rod_and_motor_defaults_are_the_physics_own():
    from contour_net.nodes.settings import EMULATOR_NODE_SETTINGS, defaults
    from sim_bridge.bending_rod import RodStiffness
    from sim_bridge.dynamixel_emulator import ServoPhysics

    emulator = defaults(EMULATOR_NODE_SETTINGS)
    assert emulator['bending_stiffness'] == RodStiffness().bending_stiffness
    assert emulator['shaft_length_m'] == RodStiffness().length_m
    assert emulator['torque_constant'] == ServoPhysics().torque_constant
