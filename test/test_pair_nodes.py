"""A head of two antennae on ROS (issue 25): sim_node ``head: pair`` and a cpg_node per antenna, in
their namespaces, against the offline pair (contour_net.model.pair, run_closed_loop).

Independent truth: the offline closed loop over the same SimulatedHead scene with a controller of
two rows at the same initial phase; the ROS run is watched from outside by a probe subscribed to
both antennae's topics.
"""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip('rclpy')

from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState, Range  # noqa: E402
from std_msgs.msg import String, UInt32MultiArray  # noqa: E402

from contour_net.experiments.tracing import run_closed_loop  # noqa: E402
from contour_net.model.controller import ContourNetController  # noqa: E402
from contour_net.model.pair import HEAD_PAIR, SHAFT_CLEARANCE, SIDES, PairCoordinator, PairParams, shaft_distance  # noqa: E402
from contour_net.recognition.classifier import ShapeModel  # noqa: E402
from contour_net.recognition.fusion import PAIR_FUSION_WEIGHT, fuse_posteriors  # noqa: E402
from contour_net.recognition.models import default_model_path  # noqa: E402
from contour_net.recognition.scans import single_scan  # noqa: E402
from contour_net.model.params import ParameterError, default_params  # noqa: E402
from contour_net.nodes.cpg_node import CpgNode  # noqa: E402
from contour_net.nodes.classifier_node import ClassifierNode  # noqa: E402
from contour_net.nodes.node_shell import CONTROL_QOS, LATCHED_QOS, is_touching, stamp_to_ns  # noqa: E402
from contour_net.nodes.testing import RosHarness  # noqa: E402
from sim_bridge.sim_node import SimNode  # noqa: E402
from sim_bridge.placement import HEAD_PLACED_FOR_PHASE  # noqa: E402
from sim_bridge.simulated_head import SimulatedHead  # noqa: E402


class HeadProbe(Node):
    """Records each antenna's joint states, contacts and commands as any subscriber sees them."""

    def __init__(self, context):
        super().__init__('head_probe', context=context)
        self.joint_states = {side: [] for side in SIDES}
        self.contacts = {side: [] for side in SIDES}
        self.commands = {side: [] for side in SIDES}
        for side in SIDES:
            self.create_subscription(JointState, f'{side}/antenna/joint_states', self.joint_states[side].append,
                                     CONTROL_QOS)
            self.create_subscription(Range, f'{side}/antenna/contact',
                                     lambda m, side=side: self.contacts[side].append(is_touching(m)), CONTROL_QOS)
            self.create_subscription(JointState, f'{side}/antenna/joint_commands', self.commands[side].append,
                                     CONTROL_QOS)
        self.labels, self.antenna_contacts = [], []
        self.create_subscription(String, 'antenna/shape_label', lambda m: self.labels.append(m.data), LATCHED_QOS)
        self.create_subscription(UInt32MultiArray, 'antenna/shape_antenna_contacts',
                                 lambda m: self.antenna_contacts.append(list(m.data)), LATCHED_QOS)


@pytest.fixture
def ros():
    harness = RosHarness()
    yield harness
    harness.close()


def offline_pair(seed, steps, params, coordination='independent', shafts='pass_through'):
    with SimulatedHead('random', seed, params.dt, shafts=shafts) as head:
        coordinator = PairCoordinator(PairParams(coordination=coordination),
                                      ContourNetController(params, 2, phase=HEAD_PLACED_FOR_PHASE))
        run = run_closed_loop(coordinator, head.world, steps)
        return head.shape, run, coordinator.phase_forwards.copy(), head.world.crossings[0]


def head_system(ros, seed, steps, classifier=False, coordination='independent', shafts='pass_through', anchor=0.0):
    readings = [f'{side}/antenna/{topic}@classifier_node' for side in SIDES
                for topic in ('contact_point', 'contact_distance')] if classifier else []
    sim = ros.add(SimNode, {'head': 'pair', 'dims': 3, 'seed': seed, 'max_steps': steps, 'joint_names': ['j1', 'j2'],
                            'commander': 'cpg_node', 'shafts': shafts,
                            'wait_for_subscribers': [f'{side}/antenna/{topic}@cpg_node' for side in SIDES
                                                     for topic in ('contact', 'joint_states')] + readings})
    def coupling(side):           # coupled, or telling the partner's shaft: each CPG knows its side
        told = {'shafts': shafts} if shafts != 'pass_through' else {}
        return {'coordination': coordination, 'head_side': side, **told} if told or coordination != 'independent' \
            else {}
    cpgs = [ros.add(CpgNode, {'joint_names': [f'{side}_j1', f'{side}_j2'], 'contact_timeout': 30.0,
                              'initial_phase': HEAD_PLACED_FOR_PHASE, **coupling(side),
                              **({'search_anchor': anchor} if anchor else {}),
                              'wait_for_subscribers': ['antenna/joint_commands@sim_node']
                              + (['antenna/oscillator_event@classifier_node'] if classifier else [])}, namespace=side)
            for side in SIDES]
    cls = ros.add(ClassifierNode, {'head': 'pair', 'confidence_threshold': 0.99, 'min_contacts': 10,
                                   'event_source': 'cpg_node'}) if classifier else None
    probe = ros.add_node(HeadProbe(ros.context))
    return sim, cpgs, cls, probe


def test_the_pair_over_dds_equals_the_offline_pair_and_marker_node_draws_it(ros):
    from geometry_msgs.msg import PointStamped
    from visualization_msgs.msg import MarkerArray

    from contour_net.nodes.marker_node import MarkerNode
    params, seed, steps = default_params(3), 4, 1200
    sim, cpgs, _, probe = head_system(ros, seed, steps)
    ros.add(MarkerNode, {'head': 'pair', 'rate': 20.0, 'joint_names': ['j1', 'j2']})
    arrays, points = [], {side: [] for side in SIDES}
    probe.create_subscription(MarkerArray, 'antenna/markers', arrays.append, CONTROL_QOS)
    for side in SIDES:
        probe.create_subscription(PointStamped, f'{side}/antenna/contact_point', points[side].append, CONTROL_QOS)
    assert ros.spin_until(lambda: all(len(probe.joint_states[side]) == steps + 1 for side in SIDES), timeout=180)
    count = len(arrays)
    assert ros.spin_until(lambda: len(arrays) >= count + 3, timeout=10)      # drawn after the last step

    shape, run, forwards, crossings = offline_pair(seed, steps, params)
    assert sim.antenna.shape == shape
    for row, (side, cpg) in enumerate(zip(SIDES, cpgs)):
        states = probe.joint_states[side]
        assert all(m.name == [f'{side}_j1', f'{side}_j2'] for m in states)
        path = np.array([m.position for m in states])
        stamps = np.array([stamp_to_ns(m.header.stamp) for m in states])
        np.testing.assert_array_equal(np.diff(stamps), int(round(params.dt * 1e9)))
        assert np.max(np.abs(path - run.path[:, row, :])) <= 1e-9
        np.testing.assert_array_equal(np.array(probe.contacts[side][1:]), run.contact[:, row])
        offline_steps, *_ = run.events.for_antenna(row)
        assert len(offline_steps) >= 5                       # both antennae trace the object
        assert cpg.controller.phase_forwards[0] == forwards[row]
        assert cpg.get_namespace() == f'/{side}'
        assert len(probe.commands[side]) == steps + 1        # one command per frame from each
    # the shafts' distance from the ROS joint states, by the core's function, as the world measured it
    joints = np.empty((steps + 1, 2, 2))
    for row, side in enumerate(SIDES):
        joints[:, row] = [m.position for m in probe.joint_states[side]]
    distances = shaft_distance(joints.reshape(-1, 2))
    assert np.isclose(distances[-1], sim.antenna.shaft_distance)
    assert sim.antenna.world.crossings[0] == crossings
    check_markers(arrays[-1], probe, points)


def test_shafts_that_stop_each_other_over_dds_never_give_a_partner_touch_to_the_recogniser(ros):
    """sim_node and both cpg_nodes with ``shafts: obstacles``: independent antennae meet, the shafts
    stop each other (sampled densely along both, from the ROS joint states: never within the
    clearance), both antennae's contact says touching, and no point is published for it. Each CPG
    tells its partner's shaft from what the two said on antenna/coordination: no oscillator event
    for it, so the recogniser never has it; one 180 degree forward per object contact event. Every
    contact point that crosses DDS is finite, one per object contact period of the offline run on
    the same world, whose joint paths, events and told touches the ROS run equals; with the CPGs'
    search anchor on, for a shaft stopped by its partner's is not a servo that drifted."""
    from geometry_msgs.msg import PointStamped
    from test_pair import _dense_shaft_distance
    params, seed, steps = default_params(3), 4, 1200
    sim, cpgs, _, probe = head_system(ros, seed, steps, shafts='obstacles', anchor=1.0)
    points = {side: [] for side in SIDES}
    events = {side: [] for side in SIDES}
    for side in SIDES:
        probe.create_subscription(PointStamped, f'{side}/antenna/contact_point', points[side].append, CONTROL_QOS)
        probe.create_subscription(JointState, f'{side}/antenna/oscillator_event', events[side].append, CONTROL_QOS)
    assert ros.spin_until(lambda: all(len(probe.joint_states[side]) == steps + 1 for side in SIDES), timeout=180)
    assert ros.spin_until(lambda: all(len(probe.contacts[side]) == steps + 1 for side in SIDES), timeout=10)
    with SimulatedHead('random', seed, params.dt, shafts='obstacles') as head:     # offline, each step's partner flags
        world = _PartnerLog(head.world)
        coordinator = PairCoordinator(PairParams(coordination='independent', shafts='obstacles'),
                                      ContourNetController(params, 2, phase=HEAD_PLACED_FOR_PHASE))
        run = run_closed_loop(coordinator, world, steps)
        shape, crossings, partner = head.shape, head.world.crossings[0], np.array(world.partner)
    assert sim.antenna.shape == shape and crossings == 0
    assert sim.antenna.partner_contacts > 0 and partner.any()   # they met, and were stopped
    joints = np.stack([np.array([m.position for m in probe.joint_states[side]]) for side in SIDES], axis=1)
    assert min(_dense_shaft_distance(frame) for frame in joints[::5]) >= SHAFT_CLEARANCE
    for row, side in enumerate(SIDES):
        assert np.max(np.abs(joints[:, row] - run.path[:, row, :])) <= 1e-9
        np.testing.assert_array_equal(np.array(probe.contacts[side][1:]), run.contact[:, row])
        assert all(np.isfinite([p.point.x, p.point.y, p.point.z]).all() for p in points[side])
        assert len(points[side]) == int(np.sum(run.contact[:, row] & ~partner[:, row]))   # the object's only
        event_steps, event_points, *_ = run.events.for_antenna(row)
        assert np.isfinite(event_points).all()                       # no event at a partner touch
        assert ros.spin_until(lambda: len(events[side]) == len(event_steps), timeout=10)
        assert [stamp_to_ns(m.header.stamp) for m in events[side]] == \
            [stamp_to_ns(probe.joint_states[side][k].header.stamp) for k in event_steps]
        assert cpgs[row].controller.phase_forwards[0] == len(event_steps) == coordinator.phase_forwards[row]
        assert cpgs[row].partner_touches == coordinator.partner_touches[row] > 0
        assert cpgs[row].anchor.corrected == 0           # a partner's block is no drift: nothing anchored


class _PartnerLog:
    """A PairWorld that keeps each step's partner flags (what run_closed_loop does not record)."""

    def __init__(self, world):
        self.world, self.partner = world, []

    def __getattr__(self, name):
        return getattr(self.world, name)

    def step(self, velocity):
        result = self.world.step(velocity)
        self.partner.append(result.partner.copy())
        return result


def test_a_coupled_pair_over_dds_coordinates_as_the_offline_pair_each_cpg_hearing_only_its_partner(ros):
    """Two cpg_nodes coupled over antenna/coordination (each hears only what the other said of
    itself, one frame late) move the head as the offline PairCoordinator does, to 1e-9, with
    no crossing; each says one state per frame, and a touch once it has touched. (One mode over
    DDS: test_pair.py runs every coupled mode as two antennae that hear each other so.)"""
    params, seed, steps, coordination = default_params(3), 5, 900, 'attention_beside'
    sim, cpgs, _, probe = head_system(ros, seed, steps, coordination=coordination)
    said = {side: [] for side in SIDES}
    for side in SIDES:
        probe.create_subscription(JointState, f'{side}/antenna/coordination', said[side].append, CONTROL_QOS)
    assert ros.spin_until(lambda: all(len(probe.joint_states[side]) == steps + 1 for side in SIDES)
                          and all(len(said[side]) == steps + 1 for side in SIDES), timeout=180)
    shape, run, forwards, crossings = offline_pair(seed, steps, params, coordination)
    independent = offline_pair(seed, steps, params)[1]
    assert sim.antenna.shape == shape and crossings == 0 == sim.antenna.world.crossings[0]
    for row, (side, cpg) in enumerate(zip(SIDES, cpgs)):
        path = np.array([m.position for m in probe.joint_states[side]])
        assert np.max(np.abs(path - run.path[:, row, :])) <= 1e-9
        assert np.max(np.abs(path - independent.path[:, row, :])) > 1e-3     # the coupling changed the paths
        assert cpg.controller.phase_forwards[0] == forwards[row] > 0
        # what it said: its joints and command of each frame, stamped with the frame
        states = said[side]
        assert [stamp_to_ns(m.header.stamp) for m in states] == [stamp_to_ns(m.header.stamp)
                                                                  for m in probe.joint_states[side]]
        np.testing.assert_array_equal([m.position[:2] for m in states], path)
        np.testing.assert_array_equal([m.velocity[:2] for m in states], [m.velocity for m in probe.commands[side]])
        assert states[0].name == [f'{side}_j1', f'{side}_j2', 'touch_x', 'touch_y', 'touch_z']
        touched = [m for m in states if np.isfinite(m.position[2:]).all()]
        assert touched and np.isnan(states[0].position[2:]).all()
        assert cpg.uncoupled_steps == 1                     # frame 0 only: nothing heard before it
        # the coupling's work was done ahead, off the contact path: the simulator brought the joints
        # each command led to (all but blocked steps; a partner heard late is worked out on time)
        assert cpg.ahead_taken > steps // 2, cpg.ahead_taken
    distances = shaft_distance(np.stack([[m.position for m in probe.joint_states[side]] for side in SIDES],
                                        axis=1).reshape(-1, 2))
    assert distances.min() >= SHAFT_CLEARANCE


def test_a_coupled_cpg_node_needs_its_side_and_takes_only_its_partners_well_formed_state(ros):
    with pytest.raises(ParameterError, match='set head_side'):
        ros.add(CpgNode, {'coordination': 'attention'})
    cpg = ros.add(CpgNode, {'coordination': 'attention', 'head_side': 'left', 'joint_names': ['left_a', 'left_b']},
                  namespace='left')
    stranger = ros.add_node(Node('partner_stand_in', context=ros.context))
    pub = stranger.create_publisher(JointState, '/right/antenna/coordination', CONTROL_QOS)
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0, timeout=30)
    bad = JointState(name=['right_a', 'right_b', 'touch_x', 'touch_y', 'touch_z'],
                     position=[float('nan'), 0.0, 1.0, 2.0, 3.0], velocity=[0.0] * 5)
    bad.header.frame_id = '/right/cpg_node#stand-in'
    pub.publish(bad)
    short = JointState(name=['right_a'], position=[0.1], velocity=[0.0])
    short.header.frame_id = '/right/cpg_node#stand-in'
    pub.publish(short)
    stray = JointState(name=bad.name, position=[0.1, 0.0, 1.0, 2.0, 3.0], velocity=[0.0] * 5)
    stray.header.frame_id = '/stray_cpg_node#1234'                     # well formed, but not the partner
    pub.publish(stray)
    assert ros.spin_until(lambda: cpg.dropped_partner == 2 and cpg.refused_partner == 1, timeout=30)
    assert not cpg.partner_said                             # none reached the coupling


def check_markers(array, probe, points):
    """marker_node's last MarkerArray: both antennae from their mounts, each antenna's contacts,
    one colour per antenna; each tip computed another way (the antenna's own direction, mirrored
    for the right one, turned by its mount's yaw)."""
    from visualization_msgs.msg import Marker

    from contour_net.model.antenna import DEFAULT_LENGTH
    from contour_net.model.pair import MOUNT_OFFSET, MOUNT_YAW
    left, left_contacts, right, right_contacts, mesh = array.markers
    for marker, side, sign in ((left, 'left', 1.0), (right, 'right', -1.0)):
        a, b = probe.joint_states[side][-1].position
        own = np.array([np.cos(b) * np.cos(a), sign * np.cos(b) * np.sin(a), np.sin(b)])
        yaw = sign * MOUNT_YAW
        turned = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]]) @ own
        base = np.array([0.0, sign * MOUNT_OFFSET, 0.0])
        np.testing.assert_allclose([[p.x, p.y, p.z] for p in marker.points], [base, base + DEFAULT_LENGTH * turned],
                                   atol=1e-9)
        assert marker.ns == f'{side}/antenna'
    for marker, side in ((left_contacts, 'left'), (right_contacts, 'right')):
        assert marker.type == Marker.SPHERE_LIST and marker.ns == f'{side}/contacts' and len(points[side]) >= 3
        np.testing.assert_allclose([[p.x, p.y, p.z] for p in marker.points],
                                   [[p.point.x, p.point.y, p.point.z] for p in points[side]], atol=1e-12)
    assert left.color != right.color and left_contacts.color != right_contacts.color
    assert mesh.type == Marker.TRIANGLE_LIST


def test_a_head_needs_3d_and_each_antenna_needs_its_own_commander(ros):
    with pytest.raises(ParameterError, match='3D only'):
        ros.add(SimNode, {'head': 'pair', 'dims': 2})
    sim = ros.add(SimNode, {'head': 'pair', 'seed': 2, 'commander': 'cpg_node',
                            'wait_for_subscribers': ['left/antenna/contact']})
    assert [port.commander.name for port in sim.ports] == ['/left/cpg_node', '/right/cpg_node']
    wanted = {'/left/antenna/joint_states', '/right/antenna/contact', '/antenna/object_marker'}
    assert ros.spin_until(lambda: wanted <= {name for name, _ in sim.get_topic_names_and_types()}, timeout=10)
    # the left antenna's CPG, and a stand-in for the right's that answers when told: frame 0's step
    # waits for both commands
    ros.add(CpgNode, {'joint_names': ['left_alpha', 'left_beta'], 'contact_timeout': 30.0,
                      'initial_phase': HEAD_PLACED_FOR_PHASE}, namespace='left')
    right = ros.add_node(Node('stand_in', context=ros.context))
    command_pub = right.create_publisher(JointState, 'right/antenna/joint_commands', CONTROL_QOS)
    assert ros.spin_until(lambda: sim.ports[0].pending is not None, timeout=30)
    assert sim.antenna.step_count == 0 and sim.ports[1].pending is None
    command = JointState(name=['right_alpha', 'right_beta'], velocity=[0.1, 0.0])
    command.header.frame_id = '/right/cpg_node#stand-in'           # the tag of a node of the commander's name
    command_pub.publish(command)                                   # stamped 0: frame 0's
    assert ros.spin_until(lambda: sim.antenna.step_count == 1, timeout=30)
    assert np.allclose(sim.antenna.frames[1].velocity, [0.1, 0.0])


def test_classifier_node_recognises_the_head_from_both_antennae_as_the_offline_fusion(ros):
    sim, _cpgs, cls, probe = head_system(ros, 7, 0, classifier=True)
    assert ros.spin_until(lambda: probe.labels and probe.antenna_contacts, timeout=180), 'no label published'
    counts = probe.antenna_contacts[0]
    assert counts == [len(scan) for scan in cls.scans] and sum(counts) == cls.result.contacts >= 10
    assert all(counts), 'both antennae contributed'
    # offline: the same head, each antenna's first contacts as its own scan (its own frame), fused
    _shape, run, _, _ = offline_pair(7, sim.antenna.step_count, default_params(3))
    model = ShapeModel.load(default_model_path())
    posteriors = []
    for row, n in enumerate(counts):
        steps, points, derivatives, distances = (column[:n] for column in run.events.for_antenna(row))
        own = HEAD_PAIR[row].own_frame(points)
        scan = single_scan(3, derivatives, distances.astype(np.float32).astype(float), steps, own, model.class_names)
        posteriors.append(model.probabilities(scan))
    fused = fuse_posteriors(posteriors, [np.array([n]) for n in counts], weight=PAIR_FUSION_WEIGHT)[0]
    assert probe.labels == [model.class_names[int(np.argmax(fused))]] == [cls.result.label]
    assert cls.result.confidence == pytest.approx(float(fused.max()), abs=1e-12) and fused.max() >= 0.99
    assert cls.result.label == sim.antenna.shape
