"""``make demo``: the whole system under the supervisor, on a random object of section 3.3.

config/system_3d.yaml runs with sim_node told a random object (soccer ball, cube or
tetrahedron) and seed, and its recorder writing the run to out/bags/; a small observer node
in this process waits for the label, stops the system, then the demo reads the bag, prints
the true object beside the recognised one and draws the trace (figure 4).

``--pair`` runs config/system_pair_3d.yaml instead: a head of two antennae (beyond the paper),
one bag with both, and the contacts each antenna gave to the fused decision; ``coordination``
couples its two cpg_nodes (over antenna/coordination) in one of the coupled modes.
"""
from __future__ import annotations

import os
import sys
import threading
import time

import numpy as np

from contour_net.nodes.settings import CLASSIFIER_NODE_SETTINGS, SIM_NODE_SETTINGS, defaults
from contour_net.model.params import config_dir
from contour_net.model.shapes import RECOGNITION_SHAPES
from contour_net.stop_signals import StopSignals
from contour_net.system.supervisor import GraphWatcher, Supervisor, SystemDomain, refuse_if_taken
from contour_net.system.system_file import SystemFileError, load_system


def _observer(context):
    from rclpy.node import Node
    from std_msgs.msg import Float32, String, UInt32, UInt32MultiArray

    from contour_net.nodes.node_shell import LATCHED_QOS

    class DemoObserver(Node):
        """What a user would watch: the label, its confidence and the contact it was decided at
        (the rest is in the bag)."""

        def __init__(self):
            super().__init__('demo_observer', context=context, start_parameter_services=False)
            self.label = self.confidence = self.contacts = None
            self.antenna_contacts = None            # a head: the contacts of each antenna in the decision
            self.create_subscription(String, 'antenna/shape_label', self._label, LATCHED_QOS)
            self.create_subscription(Float32, 'antenna/shape_confidence', self._confidence, LATCHED_QOS)
            self.create_subscription(UInt32, 'antenna/shape_contacts', self._contacts, LATCHED_QOS)
            self.create_subscription(UInt32MultiArray, 'antenna/shape_antenna_contacts', self._antenna_contacts,
                                     LATCHED_QOS)

        def _antenna_contacts(self, msg):
            self.antenna_contacts = list(msg.data)

        def _label(self, msg):
            self.label = msg.data

        def _confidence(self, msg):
            self.confidence = msg.data

        def _contacts(self, msg):
            self.contacts = msg.data

        @property
        def decided(self) -> bool:
            return None not in (self.label, self.confidence, self.contacts)

    return DemoObserver()


def read_run(bag, prefix: str = '', system: str = '') -> dict:
    """The antenna's run from the bag, one entry per frame: joint path, contact flags, contact
    points and distances, each with its frame's stamp [ns]. ``prefix``: a head's antenna
    ('left/' or 'right/'); ``system``: only readings whose sender's tag carries that system token
    (a stray publisher of another system on the topics is recorded too, and left out here).

    A frame sim_node sent again (its lockstep_timeout, under load) is in the bag twice; it is
    the same frame and counted once. A frame's contact flag is the one stamped with it."""
    from rclpy.serialization import deserialize_message

    from contour_net.bag.msgdefs import message_class
    from contour_net.bag.reader import read_bag
    from contour_net.nodes.identity import tag_system
    from contour_net.nodes.node_shell import is_touching, stamp_to_ns

    names = ('joint_states', 'contact', 'contact_point', 'contact_distance')
    topic_of = {name: f'/{prefix}antenna/{name}' for name in names}
    topics = set(topic_of.values())
    sent = {topic: [] for topic in topics}
    classes = {}
    for message in read_bag(bag, topics=topics):
        cls = classes.setdefault(message.type, message_class(message.type))
        msg = deserialize_message(message.data, cls)
        if not system or tag_system(msg.header.frame_id) == system:
            sent[message.topic].append(msg)
    contact_at = {}
    for m in sent[topic_of['contact']]:
        contact_at.setdefault(stamp_to_ns(m.header.stamp), is_touching(m))
    run = {'stamps': [], 'joints': [], 'contact': [], 'points': [], 'distances': []}
    lacking = 0
    for state in sent[topic_of['joint_states']]:
        stamp = stamp_to_ns(state.header.stamp)
        if run['stamps'] and stamp <= run['stamps'][-1]:            # a frame sent again is skipped
            continue
        if stamp not in contact_at:
            lacking += 1
            continue
        run['stamps'].append(stamp)
        run['joints'].append(list(state.position))
        run['contact'].append(contact_at[stamp])
    if lacking:                            # one of each per frame went out: the bag lacks some
        print(f'demo: {bag} lacks the {topic_of["contact"]} message of {lacking} frames of '
              f'{topic_of["joint_states"]}: the recorder lost some (contour-net bag info {bag}); the run '
              f'below leaves those frames out', file=sys.stderr)
    for key, topic, value in (('points', topic_of['contact_point'], lambda m: (m.point.x, m.point.y, m.point.z)),
                              ('distances', topic_of['contact_distance'], lambda m: m.range)):
        seen = {}
        for m in sent[topic]:
            seen.setdefault(stamp_to_ns(m.header.stamp), value(m))
        run[key] = [seen[stamp] for stamp in sorted(seen)]
        run[key + '_stamps'] = sorted(seen)
    return run


def up_to(run: dict, until_ns: int) -> dict:
    """The run's frames, points and distances stamped at or before ``until_ns``."""
    frames = sum(stamp <= until_ns for stamp in run['stamps'])
    out = {key: run[key][:frames] for key in ('stamps', 'joints', 'contact')}
    for key in ('points', 'distances'):
        kept = sum(stamp <= until_ns for stamp in run[key + '_stamps'])
        out[key], out[key + '_stamps'] = run[key][:kept], run[key + '_stamps'][:kept]
    return out


# demo --recover: the controller that strides and turns (beyond the paper) and the recogniser
# trained on its scans (the default one is trained on the paper's, docs/MODEL.md)
RECOVER_OVERRIDES = {'cpg_node': {'search_recovery': True}, 'classifier_node': {'model': 'search_recovery'}}


def head_overrides(coordination: str, shafts: str) -> dict:
    """Both cpg_nodes of the pair system in one coordination mode (their sides are in the file), and
    the head's shafts as the simulator makes them and both CPGs know them."""
    from contour_net.model.pair import SIDES
    cpg = {}
    if coordination != 'independent':
        cpg['coordination'] = coordination
    if shafts != 'pass_through':
        cpg['shafts'] = shafts
    overrides = {f'{side}/cpg_node': dict(cpg) for side in SIDES} if cpg else {}
    if shafts != 'pass_through':
        overrides['sim_node'] = {'shafts': shafts}
    return overrides


def run_demo(seed=None, out_dir='out', timeout=120.0, recover=False, pair=False, coordination='independent',
             compose=True, shafts='pass_through') -> int:
    """compose: the system's nodes in one process (the default: the same bags frame by frame as
    processes, test/test_composition.py, and faster, docs/BENCHMARKS.md); False: a process each."""

    rng = np.random.default_rng(seed)
    shape = str(rng.choice(RECOGNITION_SHAPES[3]))
    scene_seed = int(rng.integers(0, 2 ** 31 - 1))
    try:
        overrides = {'sim_node': {'shape': shape, 'seed': scene_seed}, **(RECOVER_OVERRIDES if recover else {})}
        if coordination != 'independent' or shafts != 'pass_through':
            if not pair:
                what = (f'--coordination {coordination} couples' if coordination != 'independent'
                        else f'--shafts {shafts} is for')
                raise SystemFileError(f'{what} the two antennae of a head: add --pair')
            for node, values in head_overrides(coordination, shafts).items():
                overrides[node] = {**overrides.get(node, {}), **values}
        system = load_system(config_dir() / ('system_pair_3d.yaml' if pair else 'system_3d.yaml'), overrides=overrides,
                             compose=compose)
    except SystemFileError as exc:
        print(f'demo: {exc}', file=sys.stderr)
        return 2
    bag = os.path.join(out_dir, 'bags', time.strftime('demo_%Y_%m_%d-%H_%M_%S'))
    recorder = system.node('recorder')
    if recorder is not None:
        recorder.arguments = ['record', '-o', os.path.abspath(bag), '--all']
    try:
        domain = SystemDomain(system, own_by_default=True)    # two demos side by side never meet
    except (ValueError, RuntimeError) as exc:
        print(f'demo: {exc}', file=sys.stderr)
        return 2
    try:
        with StopSignals() as stop:
            return _run(system, domain, shape, scene_seed, bag, recorder, stop, out_dir, timeout, pair)
    finally:
        domain.close()


def _run(system, domain, shape, scene_seed, bag, recorder, stop, out_dir, timeout, pair=False) -> int:
    from rclpy.executors import SingleThreadedExecutor

    graph = GraphWatcher(domain.domain_id)
    if refuse_if_taken(graph, system, domain, sys.stderr):
        graph.close()
        return 2
    observer = _observer(graph.context)
    executor = SingleThreadedExecutor(context=graph.context)
    executor.add_node(observer)
    spinner = threading.Thread(target=executor.spin, daemon=True)   # the observer keeps up on its own
    spinner.start()
    supervisor = Supervisor(system, graph=graph, domain_id=domain.domain_id)
    recovering = ''
    if system.node('cpg_node').parameter('search_recovery', False):
        model = system.node('classifier_node').parameter('model', 'default')
        recovering = f', cpg_node with search_recovery, classifier model {model}'
    supervisor.say(f'demo on {domain.describe()}')
    groups = [child for child in supervisor.children.values() if child.composed]
    supervisor.say('demo: ' + ('; '.join(f'composed: {child.describe()}, one executor' for child in groups)
                               if groups else 'every node a process of its own') +
                   (' (--processes: a process each)' if groups else ' (--processes)'))
    who = 'a head of two antennae' if pair else 'the antenna'
    if pair:
        mode = system.node('left/cpg_node').parameter('coordination', 'independent')
        shafts = system.node('sim_node').parameter('shafts', 'pass_through')
        who += f' ({mode}; shafts {shafts.replace("_", " ")})'
    supervisor.say(f'demo: a {shape} (seed {scene_seed}) for {who} to find; system {system.path}{recovering}')
    t0 = time.monotonic()
    ended_by_itself = False
    try:
        while not supervisor.finished and not stop.requested and time.monotonic() - t0 < timeout:
            supervisor.poll()
            if observer.decided:
                break       # the classifier's log line comes too: it stops between callbacks
            stop.wait(Supervisor.POLL_S)
        ended_by_itself = supervisor.finished and not observer.decided
    finally:
        supervisor.shutdown()
        executor.shutdown()
        spinner.join(timeout=5)
        executor.remove_node(observer)
        observer.destroy_node()
        graph.close()
    wall = time.monotonic() - t0
    if not observer.decided:
        reason = ('interrupted' if stop.requested else
                  'the system stopped before it named the object (the supervisor\'s lines above say why)'
                  if ended_by_itself else f'no label within {timeout:g} s')
        print(f'demo: {reason}; logs in {supervisor.log_dir}', file=sys.stderr)
        return 1
    dt = float(system.node('sim_node').parameter('dt', defaults(SIM_NODE_SETTINGS)['dt']))   # the control period
    if recorder is None:
        print(f'\ntrue object:  {shape}\nrecognised:   {observer.label}, confidence {observer.confidence:.3f}')
        return supervisor.exit_code
    report = _report_pair if pair else _report_single
    return report(system, observer, shape, scene_seed, bag, out_dir, dt, wall, supervisor)


def _contact_events(run: dict) -> np.ndarray:
    """The frames of a run at which a contact begins (rising edges of its contact flags)."""
    flags = np.array(run['contact'], dtype=bool)
    return np.flatnonzero(flags & ~np.concatenate([[False], flags[:-1]]))


def _report_single(system, observer, shape, scene_seed, bag, out_dir, dt, wall, supervisor) -> int:
    from sim_bridge.simulated_antenna import scene_for
    run = read_run(bag, system=supervisor.system_token)
    flags = np.array(run['contact'], dtype=bool)
    edges = _contact_events(run)
    needed = int(system.node('classifier_node').parameter('contacts', defaults(CLASSIFIER_NODE_SETTINGS)['contacts']))
    decided = 0 < observer.contacts <= len(edges)
    decided_at = run['stamps'][edges[observer.contacts - 1]] * 1e-9 if decided else None
    png = None
    try:
        from contour_net.experiments.plotting import plot_antenna_scan
        os.makedirs(out_dir, exist_ok=True)
        _, scene = scene_for(3, shape, scene_seed)
        shown = up_to(run, run['stamps'][edges[observer.contacts - 1]]) if decided else run   # what was recognised
        png = plot_antenna_scan(os.path.join(out_dir, 'demo_trace.png'), scene, np.array(shown['joints']),
                                np.array(shown['points']).reshape(-1, 3), np.array(shown['distances']),
                                f'{shape}, seed {scene_seed}: recognised {observer.label} '
                                f'({observer.confidence:.3f})')
    except (OSError, ValueError) as exc:
        print(f'demo: no figure: {exc}', file=sys.stderr)
    _print_decision(observer, shape, f'seed {scene_seed}, section 3.3 randomisation', needed, decided_at,
                    str(len(edges)), len(flags), dt)
    _print_where(wall, png, bag, supervisor)
    return supervisor.exit_code


def _report_pair(system, observer, shape, scene_seed, bag, out_dir, dt, wall, supervisor) -> int:
    """The single demo's lines for a head, and each antenna's contacts: the decision's sim time is
    when the later of the two reached the contacts it gave (shape_antenna_contacts)."""
    from contour_net.model.pair import SIDES, topic_prefix
    from sim_bridge.simulated_head import head_scene_for
    runs = [read_run(bag, topic_prefix(side), supervisor.system_token) for side in SIDES]
    edges = [_contact_events(run) for run in runs]
    needed = int(system.node('classifier_node').parameter('contacts', defaults(CLASSIFIER_NODE_SETTINGS)['contacts']))
    given = observer.antenna_contacts or []
    decided = len(given) == len(SIDES) and all(n <= len(e) for n, e in zip(given, edges))
    until = (max(run['stamps'][e[n - 1]] for run, e, n in zip(runs, edges, given) if n) if decided and any(given)
             else None)
    png = None
    try:
        from contour_net.experiments.plotting import plot_pair_scan
        os.makedirs(out_dir, exist_ok=True)
        _, scene = head_scene_for(shape, scene_seed)
        shown = [up_to(run, until) if until is not None else run for run in runs]
        png = plot_pair_scan(os.path.join(out_dir, 'demo_pair_trace.png'), scene,
                             [np.array(r['joints']) for r in shown], [np.array(r['points']).reshape(-1, 3) for r in shown],
                             [np.array(r['distances']) for r in shown],
                             f'{shape}, seed {scene_seed}: recognised {observer.label} ({observer.confidence:.3f})')
    except (OSError, ValueError) as exc:
        print(f'demo: no figure: {exc}', file=sys.stderr)
    _print_decision(observer, shape, f'seed {scene_seed}, section 3.3 randomisation, a head of two antennae',
                    needed, until * 1e-9 if until is not None else None,
                    f'{" + ".join(str(len(e)) for e in edges)} ({", ".join(SIDES)})', len(runs[0]['contact']), dt)
    if decided:
        print(f'per antenna:  {", ".join(f"{side} {n}" for side, n in zip(SIDES, given))} contacts in the decision')
    _print_where(wall, png, bag, supervisor)
    return supervisor.exit_code


def _print_decision(observer, shape, scene, needed, decided_at_s, contacts, frames, dt) -> None:
    """The truth beside the label, and the contacts and sim time the decision took."""
    verdict = 'correct' if observer.label == shape else 'WRONG'
    print(f'\ntrue object:  {shape} ({scene})')
    print(f'recognised:   {observer.label}, confidence {observer.confidence:.3f} ({verdict})')
    early = f'early, of {needed}' if observer.contacts < needed else f'of {needed}'
    when = f', {decided_at_s:.1f} s of sim time' if decided_at_s is not None else ''
    print(f'contacts:     {contacts} in {frames * dt:.1f} s of sim time ({frames} steps); '
          f'the classifier decided at contact {observer.contacts} ({early}{when})')


def _print_where(wall, png, bag, supervisor) -> None:
    print(f'wall time:    {wall:.1f} s with start-up and shutdown')
    if png:
        print(f'trace:        {png}')
    print(f'bag:          {bag} (contour-net bag info {bag})')
    print(f'logs:         {supervisor.log_dir}')
