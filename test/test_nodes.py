"""The three nodes in one process, against the offline core run with the same seed.

Independent truth: the offline closed loop (contour_net.experiments.tracing.run_closed_loop) with the
same SimulatedAntenna scene and a controller at the same initial phase; the ROS run is
observed from the outside, by a probe node subscribed to the topics.
"""
from __future__ import annotations

import os
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')

from geometry_msgs.msg import PointStamped, Vector3Stamped  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rclpy.time import Time  # noqa: E402
from sensor_msgs.msg import JointState, Range  # noqa: E402
from std_msgs.msg import Float32, String, UInt32  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from contour_net.recognition.classifier import ShapeModel  # noqa: E402
from contour_net.model.controller import ContourNetController  # noqa: E402
from contour_net.recognition.scans import single_scan  # noqa: E402
from contour_net.recognition.models import default_model_path  # noqa: E402
from contour_net.nodes.classifier_node import ClassifierNode  # noqa: E402
from contour_net.nodes.cpg_node import CpgNode  # noqa: E402
from contour_net.nodes.node_shell import CONTROL_QOS, LATCHED_QOS, contact_message, is_touching, stamp_to_ns  # noqa: E402
from contour_net.model.params import ParameterError, default_params  # noqa: E402
from contour_net.experiments.tracing import run_closed_loop  # noqa: E402
from sim_bridge.sim_node import SimNode  # noqa: E402
from sim_bridge.simulated_antenna import SimulatedAntenna  # noqa: E402

from contour_net.nodes.testing import RosHarness  # noqa: E402


class Probe(Node):
    """Records what crosses the topics, as any other subscriber would see it."""

    def __init__(self, context):
        super().__init__('probe', context=context)
        self.joint_states, self.contacts, self.commands, self.labels, self.confidences = [], [], [], [], []
        self.create_subscription(JointState, 'antenna/joint_states', self.joint_states.append, CONTROL_QOS)
        self.create_subscription(Range, 'antenna/contact', lambda m: self.contacts.append(is_touching(m)), CONTROL_QOS)
        self.create_subscription(JointState, 'antenna/joint_commands', self.commands.append, CONTROL_QOS)
        self.create_subscription(String, 'antenna/shape_label', lambda m: self.labels.append(m.data), LATCHED_QOS)
        self.create_subscription(Float32, 'antenna/shape_confidence',
                                 lambda m: self.confidences.append(m.data), LATCHED_QOS)
        self.contact_pub = self.create_publisher(Range, 'antenna/contact', CONTROL_QOS)
        self.command_pub = self.create_publisher(JointState, 'antenna/joint_commands', CONTROL_QOS)
        self.normal_pub = self.create_publisher(Vector3Stamped, 'antenna/contact_normal', CONTROL_QOS)


@pytest.fixture
def ros():
    harness = RosHarness()
    yield harness
    harness.close()


def offline_run(dims, seed, steps, params, phase=0.0):
    with SimulatedAntenna(dims, 'random', seed, params.dt) as antenna:
        controller = ContourNetController(params, 1, phase=phase)
        return antenna.shape, run_closed_loop(controller, antenna.world, steps)


def lockstep_system(ros, dims, seed, steps, model_params=None, classifier=True, anchor=0.0):
    model_params = {**(model_params or {}), **({'search_anchor': anchor} if anchor else {})}
    sim = ros.add(SimNode, {'dims': dims, 'seed': seed, 'max_steps': steps,
                            'joint_names': ['j1', 'j2'],
                            'wait_for_subscribers': ['antenna/contact', 'antenna/joint_states']
                            + (['antenna/contact_point'] if classifier else [])})
    cpg = ros.add(CpgNode, {**model_params, 'joint_names': ['j1', 'j2'], 'contact_timeout': 30.0,
                            'wait_for_subscribers': ['antenna/joint_commands']
                            + (['antenna/oscillator_event'] if classifier else [])})
    cls = ros.add(ClassifierNode) if classifier else None
    probe = Probe(ros.context)
    ros.add_node(probe)
    return sim, cpg, cls, probe


@pytest.mark.parametrize('dims, seed, normal_phase, search_recovery, anchor',
                         [(3, 3, False, False, 0.0), (3, 5, True, False, 1.0), (2, 1, True, False, 0.0),
                          (2, 1, False, True, 0.0)])
def test_lockstep_ros_run_equals_offline_core_run(ros, dims, seed, normal_phase, search_recovery, anchor):
    """... and with a search anchor (real servos' drift corrected): the simulator moves the joints
    by the commands exactly, so the anchor never changes one."""
    params = default_params(dims)
    model = {**params.as_dict(), 'normal_phase': normal_phase, 'search_recovery': search_recovery}
    steps = 1500
    sim, cpg, _, probe = lockstep_system(ros, dims, seed, steps, model, classifier=False, anchor=anchor)
    assert ros.spin_until(lambda: len(probe.joint_states) == steps + 1, timeout=120)
    ros.spin_for(0.2)                                        # nothing more may come

    from contour_net.model.params import ContourNetParams
    shape, run = offline_run(dims, seed, steps, ContourNetParams(**model))
    assert sim.antenna.shape == shape
    ros_path = np.array([m.position for m in probe.joint_states])
    stamps = np.array([stamp_to_ns(m.header.stamp) for m in probe.joint_states])
    assert len(ros_path) == steps + 1
    np.testing.assert_array_equal(np.diff(stamps), int(round(params.dt * 1e9)))
    assert np.max(np.abs(ros_path - run.path[:, 0, :])) <= 1e-9
    ros_contact = np.array(probe.contacts[1:])               # frame 0 is the start, no contact
    np.testing.assert_array_equal(ros_contact, run.contact[:, 0])
    # The ROS contact flags of frames 0..steps-1 feed controller steps 0..steps-1: their rising
    # edges are the core's event steps.
    ros_edges = np.flatnonzero(np.diff(np.concatenate([[False], probe.contacts[:steps]]).astype(int)) == 1)
    offline_steps, *_ = run.events.for_antenna(0)
    np.testing.assert_array_equal(ros_edges, offline_steps)
    assert len(offline_steps) >= 8
    all_edges = np.sum(np.diff(np.concatenate([[False], probe.contacts]).astype(int)) == 1)
    assert cpg.controller.phase_forwards[0] == all_edges     # one forward per event, in the node too
    assert cpg.controller.params.search_recovery == search_recovery
    velocity = np.array([m.velocity for m in probe.commands])
    assert len(velocity) == steps + 1                        # one command per frame; the sim stops after `steps`
    free = ~run.contact[:, 0]                                # steps the antenna was not stopped by the object
    np.testing.assert_allclose(ros_path[1:][free], (ros_path[:-1] + params.dt * velocity[:-1])[free], atol=1e-12)
    if anchor:
        assert cpg.anchor.corrected == 0


def test_a_search_anchor_pulls_a_drifted_antenna_back_onto_its_searching_circle(ros):
    """Two cpg_nodes given the same frames, one anchored (gain 2/s): while the joints move by the
    commands the two command the same to the bit; a frame 0.01 rad ahead in alpha (a servo that
    kept its goal through a stall) makes the anchored one's command 2 x 0.01 rad/s slower in alpha,
    beta unchanged; the same drift in a contact frame changes nothing (not searching)."""
    from contour_net.model.antenna import AntennaModel
    dt, names = default_params(3).dt, ['j1', 'j2']
    with pytest.raises(ParameterError, match='search_anchor'):      # a timer's steps are not the frames
        ros.add(CpgNode, {'step_mode': 'timer', 'search_anchor': 1.0})
    plain = ros.add(CpgNode, {'joint_names': names, 'contact_timeout': 30.0})
    anchored = ros.add(CpgNode, {'joint_names': names, 'contact_timeout': 30.0, 'search_anchor': 2.0},
                       namespace='anchored')
    probe = Probe(ros.context)
    ros.add_node(probe)
    pubs = {ns: (probe.create_publisher(JointState, f'{ns}antenna/joint_states', CONTROL_QOS),
                 probe.create_publisher(Range, f'{ns}antenna/contact', CONTROL_QOS)) for ns in ('', 'anchored/')}
    sent = {'': [], 'anchored/': []}
    for ns in sent:
        probe.create_subscription(JointState, f'{ns}antenna/joint_commands', sent[ns].append, CONTROL_QOS)
    assert ros.spin_until(lambda: all(node.command_pub.get_subscription_count() > 0 and
                                      node.joint_sub.get_publisher_count() > 0 for node in (plain, anchored)), 10)
    joints = np.array([0.1, -0.05])

    def frame(k, position, touching=False):
        for ns, (joint_pub, contact_pub) in pubs.items():
            msg = JointState(name=names, position=position.tolist())
            msg.header.stamp.sec = 100 + k
            joint_pub.publish(msg)
            assert ros.spin_until(lambda: all(n.frame_ns == (100 + k) * 10 ** 9 for n in
                                              ((plain,) if ns == '' else (anchored,))), 10)
            contact_pub.publish(contact_message(touching))
        assert ros.spin_until(lambda: all(len(c) == k + 1 for c in sent.values()), 10)
        return [np.array(sent[ns][-1].velocity) for ns in sent]

    model = AntennaModel()
    for k in range(5):                                           # the joints go where the commands lead
        v_plain, v_anchored = frame(k, joints)
        np.testing.assert_array_equal(v_plain, v_anchored)
        joints = model.moved(joints, v_anchored, dt)
    v_plain, v_anchored = frame(5, joints + [0.01, 0.0])         # 0.01 rad further than commanded
    np.testing.assert_allclose(v_anchored - v_plain, [-0.02, 0.0], atol=1e-12)
    assert anchored.anchor.corrected == 1
    drifted = model.moved(joints + [0.01, 0.0], v_anchored, dt)
    v_plain, v_anchored = frame(6, drifted + [0.01, 0.0], touching=True)   # a contact: not searching
    np.testing.assert_array_equal(v_plain, v_anchored)
    assert anchored.anchor.corrected == 1 and anchored.anchor.intended is not None


def test_a_stray_cpg_node_and_stale_commands_cannot_step_the_simulator(ros, capfd):
    """A second cpg_node (same name, another start phase) joins a running lock-step and answers
    every frame too, and a publisher replays commands of an old frame, as a bag would: sim_node
    takes only its own CPG's command for each frame, so the trace is still the core's."""
    params, steps = default_params(3), 1500
    sim, cpg, _, probe = lockstep_system(ros, 3, 3, steps, params.as_dict(), classifier=False)
    assert ros.spin_until(lambda: len(probe.joint_states) > 100, timeout=60)
    stray = ros.add(CpgNode, {'joint_names': ['j1', 'j2'], 'initial_phase': 1.0, 'contact_timeout': 30.0})
    stale = JointState(name=['j1', 'j2'], velocity=[0.2, -0.2])          # stamped 0: frame 0's, long gone
    for _ in range(20):
        probe.command_pub.publish(stale)
    assert ros.spin_until(lambda: len(probe.joint_states) == steps + 1, timeout=120)
    ros.spin_for(0.2)                                        # nothing more may come
    assert stray.commands_sent > 100                         # it did answer our frames
    _, run = offline_run(3, 3, steps, params)
    ros_path = np.array([m.position for m in probe.joint_states])
    assert np.max(np.abs(ros_path - run.path[:, 0, :])) <= 1e-9
    # each stray command was dropped: refused while its frame was awaited, or for another frame
    # once ours had stepped the simulator (which comes first is the executor's choice)
    assert sim.commander.refused_count + sim.other_frames >= (stray.commands_sent - 2) + 20
    assert sim.commands_received - sim.commander.refused_count - sim.other_frames == steps + 1  # ours: one a frame
    assert sim.commander.bound.startswith('/cpg_node#') and sim.commander.bound == cpg.tag != stray.tag
    warnings = [line for line in capfd.readouterr().err.splitlines() if 'refused a message from' in line]
    assert len(warnings) == (1 if sim.commander.refused_count else 0)
    assert all(stray.tag in line and 'publishers of /antenna/joint_commands' in line for line in warnings)


def test_sim_node_waits_for_the_named_listener_not_for_any(ros):
    """A recorder-like observer subscribed to every topic does not start the run; the CPG does."""
    sim = ros.add(SimNode, {'dims': 3, 'seed': 0, 'max_steps': 50,
                            'wait_for_subscribers': ['antenna/contact@cpg_node', 'antenna/joint_states@cpg_node']})
    probe = ros.add_node(Probe(ros.context))                 # subscribes contact and joint states, publishes commands
    assert ros.spin_until(lambda: sim.ports[0].contact_pub.get_subscription_count() >= 1, timeout=10)
    assert not ros.spin_until(lambda: probe.joint_states, timeout=1.0)   # bounded: the state that must last
    assert not sim.started
    ros.add(CpgNode, {'contact_timeout': 30.0})
    assert ros.spin_until(lambda: len(probe.joint_states) == 51, timeout=60)
    assert sim.started and not sim.other_frames


def test_classifier_label_equals_offline_classifier_on_same_samples(ros):
    sim, cpg, cls, probe = lockstep_system(ros, 3, 3, 0)
    assert ros.spin_until(lambda: probe.labels and probe.confidences, timeout=120), 'no label published'
    shape, run = offline_run(3, 3, sim.antenna.step_count, default_params(3))
    steps, points, derivatives, distances = run.events.for_antenna(0)
    assert len(steps) >= 35
    model = ShapeModel.load(default_model_path())
    on_the_wire = distances.astype(np.float32).astype(float)    # sensor_msgs/Range.range is float32
    probabilities = model.probabilities(single_scan(3, derivatives, on_the_wire, steps, points, model.class_names))[0]
    expected = model.class_names[int(np.argmax(probabilities))]
    assert probe.labels == [expected] == [cls.result.label]
    assert cls.result.confidence == pytest.approx(float(probabilities.max()), abs=1e-12)
    assert probe.confidences[0] == pytest.approx(probabilities.max(), abs=1e-6)   # Float32 on the wire
    assert expected == shape            # and the shipped model recognises this tetrahedron


class ScanPlayer(Node):
    """Plays a traced scan onto classifier_node's inputs, one contact at a time, as the CPG and
    the antenna would; records what it answers."""

    def __init__(self, context, dataset, row, dt=0.02):
        super().__init__('scan_player', context=context)
        self.dataset, self.row, self.dt, self.sent = dataset, row, dt, 0
        self.offset_s = 0.0            # a later scan of the same run: its stamps after the earlier ones'
        self.answers = {'label': [], 'confidence': [], 'contacts': [], 'novelty': []}
        for key, kind in (('label', String), ('confidence', Float32), ('contacts', UInt32), ('novelty', Float32)):
            self.create_subscription(kind, f'antenna/shape_{key}', lambda m, key=key: self.answers[key].append(m.data),
                                     LATCHED_QOS)
        self.event_pub = self.create_publisher(JointState, 'antenna/oscillator_event', CONTROL_QOS)
        self.point_pub = self.create_publisher(PointStamped, 'antenna/contact_point', CONTROL_QOS)
        self.distance_pub = self.create_publisher(Range, 'antenna/contact_distance', CONTROL_QOS)

    def send_next(self) -> None:
        i, ds = self.sent, self.dataset
        stamp = Time(nanoseconds=int(round((ds.event_steps[self.row, i] * self.dt + self.offset_s) * 1e9))).to_msg()
        event = JointState(name=['hopf_x', 'hopf_y'], velocity=ds.samples[self.row, i, :2].tolist())
        event.header.stamp = stamp                     # as cpg_node stamps it: the frame it answered
        self.event_pub.publish(event)
        point = PointStamped()
        point.header.stamp = stamp
        point.point.x, point.point.y, point.point.z = ds.points[self.row, i].tolist()
        self.point_pub.publish(point)
        distance = Range(range=float(ds.samples[self.row, i, 2]))
        distance.header.stamp = stamp
        self.distance_pub.publish(distance)
        self.sent += 1


def play_until_answered(ros, player, contacts=35, answers=('label', 'confidence', 'contacts')):
    """Send contacts one by one, each once the node has it, until the node answers on every topic of ``answers``."""
    cls = next(n for n in ros.nodes if isinstance(n, ClassifierNode))
    assert ros.spin_until(lambda: player.event_pub.get_subscription_count() > 0, timeout=10)
    while not player.answers['contacts'] and player.sent < contacts:
        player.send_next()
        assert ros.spin_until(lambda: len(cls.scan) == player.sent or player.answers['contacts'], timeout=10)
    assert ros.spin_until(lambda: all(player.answers[key] for key in answers), timeout=10)
    return player.answers


WITH_NOVELTY = ('label', 'confidence', 'contacts', 'novelty')


@pytest.fixture(scope='module')
def scans_of_known_and_unknown_objects():
    from contour_net.experiments.dataset import generate_dataset
    params = default_params(3)
    known = generate_dataset(3, 1, params, seed=11, workers=1)                                # ball, cube, tetrahedron
    unknown = generate_dataset(3, 3, params, seed=11, workers=1, shapes=('torus', 'octahedron'))
    return known, unknown


def test_classifier_decides_early_at_the_first_contact_its_calibrated_confidence_allows(
        ros, scans_of_known_and_unknown_objects):
    known, _ = scans_of_known_and_unknown_objects
    ros.add(ClassifierNode, {'confidence_threshold': 0.99, 'min_contacts': 10})
    player = ros.add_node(ScanPlayer(ros.context, known, 1))                 # a cube
    answers = play_until_answered(ros, player)
    decided_at = answers['contacts'][0]
    model = ShapeModel.load(default_model_path())
    confidence = [model.probabilities(known.first_contacts(k).subset([1]))[0].max() for k in range(10, 36)]
    expected = next((k for k, c in zip(range(10, 36), confidence) if c >= 0.99), 35)
    assert decided_at == expected < 35                                      # early, and at the first chance
    assert answers['label'] == ['cube'] and answers['confidence'][0] >= 0.99


def test_with_reject_unknown_the_node_publishes_unknown_where_the_detector_sees_an_unknown_object(
        ros, scans_of_known_and_unknown_objects):
    # torus and octahedron scans: not among the model's classes. At its threshold the detector
    # turns away ~59 % of such scans (docs/REPRODUCTION.md); here each of six goes over the wire
    _, unknown = scans_of_known_and_unknown_objects
    model = ShapeModel.load(default_model_path())
    offline = model.novelty.relative(unknown)
    assert (offline > 1).any()
    for row in range(len(unknown.labels)):
        ros.add(ClassifierNode, {'reject_unknown': True})
        answers = play_until_answered(ros, ros.add_node(ScanPlayer(ros.context, unknown, row)), answers=WITH_NOVELTY)
        expected = 'unknown' if offline[row] > 1 else model.predict(unknown.subset([row]))[0]
        assert answers['label'] == [expected] and answers['contacts'] == [35]
        assert answers['novelty'][0] == pytest.approx(offline[row], rel=1e-4)     # distances are float32 on the wire
        for node in ros.nodes[:]:
            ros.remove(node)


def test_with_reject_unknown_a_known_object_keeps_its_name(ros, scans_of_known_and_unknown_objects):
    known, _ = scans_of_known_and_unknown_objects
    ros.add(ClassifierNode, {'reject_unknown': True})
    answers = play_until_answered(ros, ros.add_node(ScanPlayer(ros.context, known, 0)), answers=WITH_NOVELTY)  # a ball
    assert answers['label'] == ['soccer_ball'] and 0 < answers['novelty'][0] <= 1.0


def test_reject_unknown_with_early_decisions_is_refused_with_a_reason(ros):
    with pytest.raises(ParameterError) as info:
        ros.add(ClassifierNode, {'reject_unknown': True, 'confidence_threshold': 0.9})
    assert info.value.name == 'reject_unknown' and 'whole scans' in str(info.value)


def test_classifier_reset_service_clears_the_scan(ros):
    cls = ros.add(ClassifierNode)
    client_node = ros.add_node(Node('client', context=ros.context))
    cls.scan.add_event([0.1, 0.2])
    cls.scan.add_reading(0, point=[1.0, 2.0, 3.0], distance=4.0)
    client = client_node.create_client(Trigger, 'classifier_node/reset')
    assert ros.spin_until(client.service_is_ready, timeout=10)
    future = client.call_async(Trigger.Request())
    assert ros.spin_until(future.done, timeout=10)
    assert future.result().success and 'cleared 1 contact samples' in future.result().message
    assert len(cls.scan) == 0 and cls.scan.events == []


@pytest.fixture(scope='module')
def torus_scans():
    """Ten torus scans to teach from and three unseen ones, of seeds the shipped model never saw."""
    from contour_net.experiments.dataset import generate_dataset
    params = default_params(3)
    return (generate_dataset(3, 10, params, seed=31, workers=1, shapes=('torus',)),
            generate_dataset(3, 3, params, seed=32, workers=1, shapes=('torus',)))


def test_an_object_rejected_as_unknown_is_taught_over_antenna_teach_then_named_and_saved(ros, torus_scans, tmp_path):
    import subprocess
    import sys
    teach, unseen = torus_scans
    shipped = ShapeModel.load(default_model_path())
    offline = ShapeModel.load(default_model_path())
    offline.learn(teach, label='torus')                # the same ten scans, learnt offline
    rejected = shipped.novelty.relative(unseen) > 1
    named = offline.predict(unseen) == 'torus'
    row = int(np.flatnonzero(rejected & named)[0])     # unknown to the shipped model, a torus once taught
    cls = ros.add(ClassifierNode, {'reject_unknown': True, 'teach_scans': 10,
                                   'save_path': str(tmp_path / 'taught.npz')})
    player = ros.add_node(ScanPlayer(ros.context, unseen, row))
    status = []
    player.create_subscription(String, 'antenna/teach_status', lambda m: status.append(m.data), LATCHED_QOS)
    assert play_until_answered(ros, player, answers=WITH_NOVELTY)['label'] == ['unknown']

    teacher = player.create_publisher(String, 'antenna/teach', LATCHED_QOS)
    teacher.publish(String(data='torus'))
    assert ros.spin_until(lambda: cls.teaching == ('torus', 0), timeout=10)
    for k in range(len(teach.labels)):                 # ten whole scans, one after the other
        player.dataset, player.row, player.sent, player.offset_s = teach, k, 0, 1000.0 * (k + 1)
        while player.sent < 35:                        # a scan at once: the node pairs its halves by stamp
            player.send_next()
        expected = (f'torus: {k + 1} of 10 scans learnt', 'torus: learnt from 10 scans')
        assert ros.spin_until(lambda: status and status[-1] in expected, timeout=30), status
    assert status[-1] == 'torus: learnt from 10 scans' and cls.teaching is None
    assert cls.model.class_names == shipped.class_names + ('torus',)

    client = player.create_client(Trigger, 'classifier_node/reset')
    assert ros.spin_until(client.service_is_ready, timeout=10)
    done = client.call_async(Trigger.Request())
    assert ros.spin_until(done.done, timeout=10)
    player.dataset, player.row, player.sent, player.offset_s = unseen, row, 0, 20000.0
    before = len(player.answers['label'])
    while len(player.answers['label']) == before and player.sent < 35:
        player.send_next()
        assert ros.spin_until(lambda: len(cls.scan) == player.sent or len(player.answers['label']) > before, timeout=10)
    assert ros.spin_until(lambda: len(player.answers['label']) > before, timeout=10)
    assert player.answers['label'][-1] == 'torus'

    saver = player.create_client(Trigger, 'classifier_node/save_model')
    assert ros.spin_until(saver.service_is_ready, timeout=10)
    saved = saver.call_async(Trigger.Request())
    assert ros.spin_until(saved.done, timeout=30)
    assert saved.result().success, saved.result().message
    data = unseen.save(tmp_path / 'tori.npz')
    out = subprocess.run([sys.executable, '-m', 'contour_net', 'score', '--model', str(tmp_path / 'taught.npz'),
                          '--data', data, '--json'], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert 'torus' in out.stdout and ShapeModel.load(tmp_path / 'taught.npz').class_names[-1] == 'torus'


def test_with_save_on_exit_a_node_that_learnt_leaves_its_model_when_it_stops(ros, torus_scans, tmp_path):
    teach, _ = torus_scans
    path = tmp_path / 'kept.npz'
    cls = ros.add(ClassifierNode, {'teach_scans': 1, 'save_path': str(path), 'save_on_exit': True})
    player = ros.add_node(ScanPlayer(ros.context, teach, 0))
    teacher = player.create_publisher(String, 'antenna/teach', LATCHED_QOS)
    teacher.publish(String(data='ring'))
    assert ros.spin_until(lambda: cls.teaching == ('ring', 0), timeout=10)
    assert ros.spin_until(lambda: player.event_pub.get_subscription_count() > 0, timeout=10)
    while player.sent < 35:
        player.send_next()
    assert ros.spin_until(lambda: cls.teaching is None, timeout=30)
    assert cls.model.class_names[-1] == 'ring' and not path.exists()
    ros.remove(cls)                                   # the node stops: it writes what it learnt
    assert ShapeModel.load(path).class_names[-1] == 'ring'


def test_teaching_a_model_that_cannot_learn_is_refused_with_the_reason_on_teach_status(ros):
    cls = ros.add(ClassifierNode, {'model': 'search_recovery'})          # a packaged model of format 1
    client_node = ros.add_node(Node('teacher', context=ros.context))
    status = []
    client_node.create_subscription(String, 'antenna/teach_status', lambda m: status.append(m.data), LATCHED_QOS)
    client_node.create_publisher(String, 'antenna/teach', LATCHED_QOS).publish(String(data='torus'))
    assert ros.spin_until(lambda: status, timeout=10)
    assert status[0].startswith('torus: refused:') and 'format 2' in status[0] and cls.teaching is None


def test_save_model_without_a_save_path_refuses_saying_so(ros):
    ros.add(ClassifierNode)
    client_node = ros.add_node(Node('client', context=ros.context))
    saver = client_node.create_client(Trigger, 'classifier_node/save_model')
    assert ros.spin_until(saver.service_is_ready, timeout=10)
    saved = saver.call_async(Trigger.Request())
    assert ros.spin_until(saved.done, timeout=10)
    assert not saved.result().success and 'save_path is not set' in saved.result().message


# -- refusals --------------------------------------------------------------------------------------

@pytest.mark.parametrize('overrides, name', [
    ({'gamma': -1.0}, 'gamma'),
    ({'gamma': 0.0}, 'gamma'),                      # inside the ROS range, refused by the open bound
    ({'omega_searching': 60.0}, 'omega_searching'),  # omega * dt >= 1
    ({'step_mode': 'sometimes'}, 'step_mode'),
    ({'joint_names': ['only_one']}, 'joint_names'),
    ({'wait_for_subscribers': ['antenna/nowhere']}, 'wait_for_subscribers'),
])
def test_cpg_refuses_bad_parameters_at_start(ros, overrides, name):
    with pytest.raises(ParameterError) as info:
        ros.add(CpgNode, overrides)
    assert info.value.name == name and str(info.value)


def test_cpg_refuses_bad_parameters_at_run_time(ros):
    cpg = ros.add(CpgNode)
    for parameter, words in [(Parameter('gamma', value=-2.0), 'gamma out of range Min: 0.0'),
                             (Parameter('dt', value=0.5), 'must be < 1'),
                             (Parameter('step_mode', value='timer'), 'read-only'),
                             (Parameter('max_joint_velocity', value=float('nan')), 'max_joint_velocity out of range')]:
        result = cpg.set_parameters([parameter])[0]
        assert not result.successful and words in result.reason, result.reason
    assert cpg.params.gamma == 4.0 and cpg.params.dt == 0.02
    assert cpg.set_parameters([Parameter('mu_searching', value=0.4)])[0].successful
    assert cpg.params.mu_searching == 0.4 and cpg.controller.params.mu_searching == 0.4


def test_fixed_parameters_say_read_only_and_a_change_of_one_is_refused_over_the_ros_services(ros):
    """What `ros2 param describe` and `ros2 param set` see, asked over each node's own services
    by another node: read_only exactly where the ParamSpec is not ``runtime``; setting a fixed
    parameter (even to its own value) is refused and changes nothing, a run-time one is taken."""
    from rcl_interfaces.srv import DescribeParameters, SetParameters

    from contour_net.model.params import CONTOUR_NET_PARAMS
    from contour_net.nodes.settings import CLASSIFIER_NODE_SETTINGS, CPG_NODE_SETTINGS, SIM_NODE_SETTINGS
    asker = ros.add_node(Node('asker', context=ros.context))

    def ask(kind, node, request):
        client = asker.create_client(kind, f'/{node.get_name()}/{"describe" if kind is DescribeParameters else "set"}'
                                           '_parameters')
        assert ros.spin_until(client.service_is_ready, timeout=30)
        future = client.call_async(request)
        assert ros.spin_until(future.done, timeout=30)
        return future.result()

    for node_class, specs, overrides in ((CpgNode, CPG_NODE_SETTINGS + CONTOUR_NET_PARAMS, {}),
                                         (SimNode, SIM_NODE_SETTINGS, {'dims': 3, 'seed': 0}),
                                         (ClassifierNode, CLASSIFIER_NODE_SETTINGS, {})):
        node = ros.add(node_class, overrides)
        described = ask(DescribeParameters, node, DescribeParameters.Request(names=[s.name for s in specs]))
        assert {d.name: d.read_only for d in described.descriptors} == {s.name: not s.runtime for s in specs}
        fixed = next(s for s in specs if not s.runtime)
        runtime = next(s for s in specs if s.runtime)
        before = node.get_parameter(fixed.name).value
        results = ask(SetParameters, node, SetParameters.Request(parameters=[
            node.get_parameter(fixed.name).to_parameter_msg(), node.get_parameter(runtime.name).to_parameter_msg()]))
        refused, taken = results.results
        assert not refused.successful and 'read-only' in refused.reason, (node_class, refused.reason)
        assert taken.successful, (node_class, taken.reason)
        assert node.get_parameter(fixed.name).value == before
    assert sum(not s.runtime for s in CPG_NODE_SETTINGS) == 11 and all(s.runtime for s in CONTOUR_NET_PARAMS)


def test_sim_and_classifier_refuse_bad_parameters(ros, tmp_path):
    with pytest.raises(ParameterError, match='shape'):
        ros.add(SimNode, {'shape': 'banana'})
    with pytest.raises(ParameterError, match='dims'):
        ros.add(SimNode, {'dims': 4})
    bad = tmp_path / 'model.npz'
    bad.write_bytes(b'not a zip file')
    with pytest.raises(ValueError, match=str(bad)):
        ros.add(ClassifierNode, {'model': str(bad)})


def test_bad_commands_never_reach_the_simulated_antenna(ros, capfd):
    sim = ros.add(SimNode, {'dims': 3, 'seed': 0, 'mode': 'lockstep'})
    probe = Probe(ros.context)
    ros.add_node(probe)
    assert ros.spin_until(lambda: len(probe.joint_states) == 1, timeout=10)   # frame 0, awaiting a command
    start = sim.antenna.frame.joints.copy()
    bad = [JointState(name=['alpha', 'beta'], velocity=[float('nan'), 0.0]),
           JointState(name=['alpha', 'beta'], velocity=[0.0, float('inf')]),
           JointState(name=['alpha', 'beta'], velocity=[0.1]),
           JointState(name=['alpha', 'gamma'], velocity=[0.1, 0.1]),
           JointState(velocity=[0.1, 0.1, 0.1])] * 3
    for msg in bad:
        probe.command_pub.publish(msg)
    assert ros.spin_until(lambda: sim.dropped_commands == len(bad), timeout=10)
    assert sim.antenna.step_count == 0 and np.array_equal(sim.antenna.frame.joints, start)
    assert len(probe.joint_states) == 1
    probe.command_pub.publish(JointState(name=['beta', 'alpha'], velocity=[0.0, 0.5]))   # names in any order
    assert ros.spin_until(lambda: len(probe.joint_states) == 2, timeout=10)
    np.testing.assert_allclose(probe.joint_states[1].position, start + [0.5 * 0.02, 0.0], atol=1e-15)
    warnings = [line for line in capfd.readouterr().err.splitlines() if 'dropped a joint command' in line]
    assert 1 <= len(warnings) < len(bad)                  # throttled


def test_bad_normals_are_dropped_and_the_command_stays_finite(ros, capfd):
    cpg = ros.add(CpgNode, {'normal_phase': True, 'normal_wait': 0.05})
    probe = Probe(ros.context)
    ros.add_node(probe)
    assert ros.spin_until(lambda: probe.contact_pub.get_subscription_count() and cpg.command_pub.get_subscription_count(), 10)
    for value in (float('nan'), float('inf'), 0.0):
        normal = Vector3Stamped()
        normal.vector.x = normal.vector.y = value
        probe.normal_pub.publish(normal)
    assert ros.spin_until(lambda: cpg.dropped_normals == 3, timeout=10)
    probe.contact_pub.publish(contact_message(False))
    probe.contact_pub.publish(contact_message(True))            # an event with no usable normal
    assert ros.spin_until(lambda: len(probe.commands) == 2, timeout=10)
    v0, v1 = (np.array(c.velocity) for c in probe.commands)
    assert np.all(np.isfinite(v1)) and cpg.controller.phase_forwards[0] == 1
    assert np.dot(v0, v1) < 0                             # fell back to the 180 degree forward
    assert 'no surface normal within' in capfd.readouterr().err


def test_watchdog_zeroes_the_command_when_contact_messages_stop(ros, capfd):
    cpg = ros.add(CpgNode, {'contact_timeout': 0.2})
    probe = Probe(ros.context)
    ros.add_node(probe)
    assert ros.spin_until(lambda: cpg.command_pub.get_subscription_count() > 0, 10)
    for _ in range(5):
        probe.contact_pub.publish(contact_message(False))
    assert ros.spin_until(lambda: len(probe.commands) == 5, timeout=10)
    assert np.linalg.norm(probe.commands[-1].velocity) > 0.1
    assert ros.spin_until(lambda: len(probe.commands) == 6, timeout=10)   # after contact_timeout 0.2 s
    ros.spin_for(0.5)                                                      # one zero command, not a stream
    assert len(probe.commands) == 6 and probe.commands[-1].velocity.tolist() == [0.0, 0.0]
    assert cpg.stopped and 'zero velocity commanded' in capfd.readouterr().err
    probe.contact_pub.publish(contact_message(False))           # messages resume: so does the oscillator
    assert ros.spin_until(lambda: len(probe.commands) == 7, timeout=10)
    assert np.linalg.norm(probe.commands[-1].velocity) > 0.1 and not cpg.stopped


def test_a_contact_that_comes_once_the_outputs_match_supersedes_the_held_one(ros):
    """Real time (a driver at 50 Hz): the first contact is held until every output is matched;
    the next one may then arrive before the hold timer retries. It is answered, the held one
    dropped, and the timer gone (it once fired on and crashed the node)."""
    cpg = ros.add(CpgNode, {'wait_for_subscribers': ['antenna/joint_commands', 'antenna/oscillator_event']})
    probe = Probe(ros.context)                       # subscribes the commands, not the events
    ros.add_node(probe)
    assert ros.spin_until(lambda: cpg.command_pub.get_subscription_count() > 0, 10)
    probe.contact_pub.publish(contact_message(False))
    assert ros.spin_until(lambda: cpg.held_contact is not None, 10)
    events = Node('events', context=ros.context)
    events.create_subscription(JointState, 'antenna/oscillator_event', lambda m: None, CONTROL_QOS)
    deadline = time.monotonic() + 10                 # matched: discovery runs without spinning
    while cpg.event_pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    cpg._on_contact(contact_message(False))                # the next period's message, before the timer retries
    assert cpg.held_contact is None and cpg.hold_timer is None and cpg.commands_sent == 1
    ros.add_node(events)
    for i in range(5):                               # and on it goes, one command per contact
        probe.contact_pub.publish(contact_message(False))
        assert ros.spin_until(lambda: len(probe.commands) == i + 2, timeout=10)
    assert cpg.commands_sent == 6


def test_a_contact_in_before_its_frames_joint_state_is_stepped_when_that_comes_and_a_repeat_is_not(ros):
    """A driver's joint state and contact_node's contact for it reach the CPG by two paths, and the
    contact may come first (on the Dynamixel systems 1-7 % of periods, when the CPG stepped them as
    repeats and skipped them). Such a contact waits for the new frame and is stepped with its stamp;
    a contact of a frame answered already, with no new frame within half a period, is not."""
    cpg = ros.add(CpgNode, {'joint_names': ['j1', 'j2'], 'contact_timeout': 30.0})   # no zero command between
    probe = Probe(ros.context)
    ros.add_node(probe)
    joint_pub = probe.create_publisher(JointState, 'antenna/joint_states', CONTROL_QOS)
    assert ros.spin_until(lambda: cpg.command_pub.get_subscription_count() > 0
                          and cpg.joint_sub.get_publisher_count() > 0, 10)

    def joint_state(k):
        msg = JointState(name=['j1', 'j2'], position=[0.0, 0.0])
        msg.header.stamp.sec = 100 + k
        return msg

    def frame(k):
        joint_pub.publish(joint_state(k))
        assert ros.spin_until(lambda: cpg.frame_ns == (100 + k) * 10 ** 9, 10)

    frame(0)
    probe.contact_pub.publish(contact_message(False))                  # in order: stepped at once
    assert ros.spin_until(lambda: len(probe.commands) == 1, 10)
    probe.contact_pub.publish(contact_message(False))                  # frame 1's contact, before frame 1
    assert ros.spin_until(lambda: cpg.early_contact is not None, 10)
    assert len(probe.commands) == 1
    # Frame 1 comes before the half-period wait ends: handed to the subscription's callback before
    # the executor spins again (its timer cannot fire between), so a loaded host cannot outwait it.
    cpg._on_joint_state(serialize_message(joint_state(1)))
    assert ros.spin_until(lambda: len(probe.commands) == 2, 10)
    assert stamp_to_ns(probe.commands[1].header.stamp) == 101 * 10 ** 9
    assert cpg.early_contacts == 1 and cpg.repeated_frames == 0
    probe.contact_pub.publish(contact_message(False))                  # frame 1 again: no new frame follows
    assert ros.spin_until(lambda: cpg.repeated_frames == 1, 10)
    assert cpg.early_contact is None and cpg.early_timer is None and len(probe.commands) == 2
    frame(2)                                                     # the repeat is not stepped with it
    ros.spin_for(0.1)
    assert len(probe.commands) == 2 and cpg.controller.steps == 2


def test_commands_are_clamped_to_max_joint_velocity(ros):
    cpg = ros.add(CpgNode, {'max_joint_velocity': 0.05})
    probe = Probe(ros.context)
    ros.add_node(probe)
    assert ros.spin_until(lambda: cpg.command_pub.get_subscription_count() > 0, 10)
    for i in range(40):
        probe.contact_pub.publish(contact_message(False))
        assert ros.spin_until(lambda: len(probe.commands) == i + 1, timeout=10)
    velocity = np.array([c.velocity for c in probe.commands])
    assert np.abs(velocity).max() == pytest.approx(0.05)   # the unclamped searching command reaches 0.25


def test_the_ros2_control_interface_commands_the_same_velocities_as_joint_state(ros):
    """Two CPGs fed one contact sequence (searching, events, the clamp at 0.2 rad/s): the
    ros2_control one's Float64MultiArray data equal the JointState one's velocities, number for
    number, in joint_names order, on the velocity controller's topic."""
    from std_msgs.msg import Float64MultiArray
    ros.add(CpgNode, {'max_joint_velocity': 0.2})
    ros.add(CpgNode, {'max_joint_velocity': 0.2, 'command_interface': 'ros2_control',
                      'joint_names': ['alpha', 'beta']}, namespace='r2c')
    probe = Probe(ros.context)
    ros.add_node(probe)
    arrays = []
    probe.create_subscription(Float64MultiArray, '/r2c/velocity_controller/commands', arrays.append, CONTROL_QOS)
    r2c_contact = probe.create_publisher(Range, '/r2c/antenna/contact', CONTROL_QOS)
    assert ros.spin_until(lambda: probe.contact_pub.get_subscription_count() and r2c_contact.get_subscription_count()
                          and len(probe.commands) == 0, timeout=10)
    sequence = [False] * 40 + [True] * 3 + [False] * 25 + [True] * 2 + [False] * 30
    for i, contact in enumerate(sequence):
        probe.contact_pub.publish(contact_message(contact))
        r2c_contact.publish(contact_message(contact))
        assert ros.spin_until(lambda: len(probe.commands) == len(arrays) == i + 1, timeout=10)
    joint_state = [list(c.velocity) for c in probe.commands]
    assert [list(a.data) for a in arrays] == joint_state
    assert max(abs(v) for row in joint_state for v in row) == pytest.approx(0.2)     # the clamp acted
    assert len({tuple(row) for row in joint_state}) > 50                              # real, changing commands


def test_contact_node_turns_motor_currents_into_the_contacts_the_core_finds_with_the_tip_as_point(ros):
    """Joint states of a servo driver (synthetic: known contacts load the motors) in; the
    contacts out equal contact_sensing's on the same samples, one per message; on contact
    periods the point is the tip, L (cos b cos a, cos b sin a, sin b), and the distance L."""
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import Range

    from contour_net.hardware.contact_sensing import CurrentContactSensor, Hysteresis
    from contour_net.nodes.contact_node import ContactNode
    from test_contact_sensing import RATE, antenna_signals
    velocity, _, current, truth = antenna_signals(seed=5, minutes=0.75, contacts=8)
    position = np.cumsum(velocity, axis=0) / RATE
    length = 2.5
    ros.add(ContactNode, {'calibration_periods': 400, 'antenna_length': length})
    probe = Probe(ros.context)
    ros.add_node(probe)
    points, distances = [], []
    probe.create_subscription(PointStamped, 'antenna/contact_point', points.append, CONTROL_QOS)
    probe.create_subscription(Range, 'antenna/contact_distance', distances.append, CONTROL_QOS)
    joints_pub = probe.create_publisher(JointState, 'antenna/joint_states', CONTROL_QOS)
    assert ros.spin_until(lambda: joints_pub.get_subscription_count() > 0, timeout=10)
    from contour_net.nodes.settings import CONTACT_NODE_SETTINGS, defaults
    core = CurrentContactSensor(400, Hysteresis(on=5.0, off=2.5, min_on=2, min_off=3),
                                defaults(CONTACT_NODE_SETTINGS)['velocity_deadband'])
    expected = []
    for k in range(len(truth)):
        msg = JointState(name=['beta', 'alpha'], position=position[k, ::-1].tolist(),       # any name order
                         velocity=velocity[k, ::-1].tolist(), effort=current[k, ::-1].tolist())
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(round(k * 1e9 / RATE)), 10**9)
        joints_pub.publish(msg)
        expected.append(core.update(k / RATE, velocity[k], current[k]))
        assert ros.spin_until(lambda: len(probe.contacts) == k + 1, timeout=10)
    assert probe.contacts == expected
    assert sum(expected) > 20 and not any(expected[:400])                     # contacts found, none while calibrating
    on = np.flatnonzero(expected)
    assert len(points) == len(distances) == len(on)
    a, b = position[on, 0], position[on, 1]
    tip = length * np.stack([np.cos(b) * np.cos(a), np.cos(b) * np.sin(a), np.sin(b)], axis=1)
    np.testing.assert_allclose([[p.point.x, p.point.y, p.point.z] for p in points], tip, atol=1e-12)
    assert all(d.range == length for d in distances)
    from rclpy.parameter import Parameter
    node = ros.nodes[0]
    refused = node.set_parameters([Parameter('on_sigma', value=9.0)])[0]
    assert not refused.successful and 'read-only' in refused.reason
    stamps = [p.header.stamp.sec * 10**9 + p.header.stamp.nanosec for p in points]
    assert stamps == [int(round(k * 1e9 / RATE)) for k in on]                  # the period's sensing time


def test_contact_node_hears_a_touch_on_the_tip_accelerometer(ros):
    """signal: accelerometer. Imu samples at 1 kHz (noise; at a touch, the rod's damped 45 Hz
    ring along y), a joint state after each 20 ms of them: contact is reported for the periods
    that follow the touch, and not before it or once the ring has died away."""
    from sensor_msgs.msg import Imu

    from contour_net.nodes.contact_node import ContactNode
    from contour_net.nodes.node_shell import IMU_QOS
    node = ros.add(ContactNode, {'signal': 'accelerometer', 'calibration_samples': 400})
    probe = Probe(ros.context)
    ros.add_node(probe)
    imu_pub = probe.create_publisher(Imu, 'antenna/tip_imu', IMU_QOS)
    joints_pub = probe.create_publisher(JointState, 'antenna/joint_states', CONTROL_QOS)
    assert ros.spin_until(lambda: imu_pub.get_subscription_count() and joints_pub.get_subscription_count(), 10)
    rng = np.random.default_rng(3)
    quiet = rng.normal(0, 0.02, (1500, 3)) + [0.0, 0.0, 9.81]        # gravity is a constant: not a vibration
    t = np.arange(300) / 1000.0
    ring = quiet[:300].copy()
    ring[:, 1] += 0.5 * np.exp(-t / 0.08) * np.sin(2 * np.pi * 45 * t)
    signal = np.concatenate([quiet[:800], ring, quiet[800:1500]])   # the touch at sample 800
    reports = []
    for period in range(len(signal) // 20):
        for sample in signal[period * 20:(period + 1) * 20]:
            msg = Imu()
            msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = (float(v) for v in sample)
            imu_pub.publish(msg)
        expected = (period + 1) * 20
        assert ros.spin_until(lambda: node.imu_samples == expected, timeout=10), (node.imu_samples, expected)
        joints_pub.publish(JointState(name=['alpha', 'beta'], position=[0.1, 0.2], velocity=[0.0, 0.0]))  # no effort
        assert ros.spin_until(lambda: len(probe.contacts) == period + 1, timeout=10)
        reports.append(probe.contacts[-1])
    touched = 800 // 20                                              # the period the ring starts in
    assert not any(reports[:touched]), [i for i, r in enumerate(reports) if r]
    assert reports[touched] and all(reports[touched:touched + 5])   # within one period, for 100 ms at least
    assert not any(reports[-10:])                                    # the ring has died away


def test_the_live_view_draws_the_antenna_its_contacts_and_the_object_where_they_are(ros):
    """sim_node + cpg_node tracing, marker_node at 20 Hz: the last MarkerArray's antenna ends at
    L u(alpha, beta) of the last joint state, its contact spheres are the contact points sent,
    and the object is the scene's mesh (every vertex on its circumsphere)."""
    from geometry_msgs.msg import PointStamped
    from visualization_msgs.msg import Marker, MarkerArray

    from contour_net.model.antenna import DEFAULT_LENGTH
    from contour_net.nodes.marker_node import MarkerNode
    ros.add(CpgNode, {'contact_timeout': 30.0})
    sim = ros.add(SimNode, {'seed': 3, 'max_steps': 1500})
    ros.add(MarkerNode, {'rate': 20.0})
    probe = Probe(ros.context)
    ros.add_node(probe)
    arrays, points = [], []
    probe.create_subscription(MarkerArray, 'antenna/markers', arrays.append, CONTROL_QOS)
    probe.create_subscription(PointStamped, 'antenna/contact_point', points.append, CONTROL_QOS)
    assert ros.spin_until(lambda: sim.finished or sim.antenna.step_count >= 1500, timeout=120)
    count = len(arrays)
    assert ros.spin_until(lambda: len(arrays) >= count + 3, timeout=10)      # drawn after the last step
    antenna, contacts, mesh = arrays[-1].markers
    a, b = probe.joint_states[-1].position
    tip = DEFAULT_LENGTH * np.array([np.cos(b) * np.cos(a), np.cos(b) * np.sin(a), np.sin(b)])
    np.testing.assert_allclose([[p.x, p.y, p.z] for p in antenna.points], [np.zeros(3), tip], atol=1e-9)
    assert contacts.type == Marker.SPHERE_LIST and len(points) > 10
    np.testing.assert_allclose([[p.x, p.y, p.z] for p in contacts.points],
                               [[p.point.x, p.point.y, p.point.z] for p in points], atol=1e-12)
    scene = sim.antenna.scene
    vertices, triangles = scene.mesh()
    assert mesh.type == Marker.TRIANGLE_LIST and len(mesh.points) == 3 * len(triangles)
    drawn = np.array([[p.x, p.y, p.z] for p in mesh.points]) - np.array(scene.position)
    np.testing.assert_allclose(np.linalg.norm(drawn, axis=1), scene.radius, rtol=1e-9)


def search_turns(velocity, params):
    """Measured turn per tick against one Euler step of the searching oscillator, which turns
    the state by atan(omega dt / (1 + dt gamma (mu^2 - r^2))) at radius r = |velocity| / s."""
    turn = np.diff(np.unwrap(np.arctan2(velocity[:, 1], velocity[:, 0])))
    r = np.linalg.norm(velocity[:-1], axis=1) / params.s1
    expected = np.arctan(params.omega_searching * params.dt
                         / (1 + params.dt * params.gamma * (params.mu_searching ** 2 - r ** 2)))
    return turn, expected


def test_timer_mode_steps_the_oscillator_on_the_node_clock(ros):
    params = default_params(3)
    cpg = ros.add(CpgNode, {'step_mode': 'timer', 'contact_timeout': 30.0})
    probe = Probe(ros.context)
    ros.add_node(probe)
    assert ros.spin_until(lambda: probe.contact_pub.get_subscription_count() > 0, 10)
    probe.contact_pub.publish(contact_message(False))            # one message; the timer keeps stepping
    assert ros.spin_until(lambda: len(probe.commands) >= 12, timeout=20)
    turn, expected = search_turns(np.array([c.velocity for c in probe.commands[:12]]), params)
    np.testing.assert_allclose(turn, expected, rtol=1e-9)
    assert cpg.controller.steps >= 12


def test_realtime_sim_holds_still_without_commands_and_moves_with_them(ros):
    sim = ros.add(SimNode, {'dims': 3, 'seed': 0, 'mode': 'realtime', 'command_timeout': 0.2})
    probe = Probe(ros.context)
    ros.add_node(probe)
    assert ros.spin_until(lambda: len(probe.joint_states) >= 10, timeout=20)
    positions = np.array([m.position for m in probe.joint_states])
    assert np.all(positions == positions[0])               # no CPG: it holds still
    stamps = [stamp_to_ns(m.header.stamp) for m in probe.joint_states]
    assert np.all(np.diff(stamps) > 0)
    count = len(probe.joint_states)
    for _ in range(3):
        probe.command_pub.publish(JointState(name=['alpha', 'beta'], velocity=[0.0, 0.1]))
        ros.spin_for(0.05)
    assert ros.spin_until(lambda: len(probe.joint_states) >= count + 10, timeout=20)
    assert probe.joint_states[-1].position[1] > positions[0][1]   # it moved along beta
    assert sim.antenna.step_count >= 10


@pytest.mark.parametrize('executor_name', ['EventsExecutor', 'SingleThreadedExecutor'])
def test_a_stop_that_lands_inside_a_callback_lets_the_callback_finish_and_exits_0(executor_name):
    """SIGINT arrives while the executor runs a callback that goes on using rclpy. rclpy's own
    handler shut the context down from its signal thread right then, and the callback's next
    publish failed inside the executor (issue 11: exit 1 with "Unable to convert call
    argument"); the node's main must let the callback finish, stop, and exit 0. A real error
    in a callback still ends the node with that error."""
    import signal

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import String

    from contour_net.nodes.node_shell import run
    executor_class = {'EventsExecutor': EventsExecutor, 'SingleThreadedExecutor': SingleThreadedExecutor}[executor_name]
    published = []

    class SignalledMidCallback(Node):
        NODE_NAME = 'signalled_mid_callback'

        def __init__(self):
            super().__init__(self.NODE_NAME)
            self.publisher = self.create_publisher(String, 'chatter', 10)
            self.create_timer(0.01, self.tick)

        def tick(self):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.2)                      # rclpy's signal thread had shut the context down by now
            for i in range(50):
                self.publisher.publish(String(data=str(i)))
                published.append(i)
            assert self.context.ok()

    class Broken(SignalledMidCallback):
        def tick(self):
            raise RuntimeError('a real bug')

    before = signal.getsignal(signal.SIGINT)
    assert run(SignalledMidCallback, args=[], executor_class=executor_class) == 0
    assert published == list(range(50))                    # the callback ran to its end, once
    assert signal.getsignal(signal.SIGINT) is before        # the caller's Ctrl-C is back
    with pytest.raises(RuntimeError, match='a real bug'):
        run(Broken, args=[], executor_class=executor_class)
    assert not rclpy.ok()


def test_the_readmes_harness_example_runs_as_written():
    """The README shows users how to spin the nodes in their own tests; it must stay true."""
    import re
    with open(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'README.md')) as f:
        example = re.search(r'```python\n(from contour_net\.nodes\.cpg_node.*?)```', f.read(), re.S).group(1)
    exec(compile(example, 'README.md', 'exec'), {})
