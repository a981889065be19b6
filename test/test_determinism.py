"""One answer per seed: the demo's whole system (supervisor, recorder, classifier, CPG and
simulator) run twice for one seed beside two busy loops, once composed on a domain of its own
and once as processes on a domain shared with another system's stray cpg_node answering every
frame it hears and stray sensing node publishing touching contacts and their readings on our
topics at our frames' stamps, gives the same trace frame by frame, the same decision at the same
contact, the same label and confidence; and each of our nodes counts what it refused of theirs.

The bags are read back with the mcap library's own reader (not contour_net.bag), and compared
message by message: the simulator's readings by value without their sender's tag, commands
and events by stamp and values (every message carries the sending process's tag).
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip('rclpy')
from mcap.reader import make_reader  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from geometry_msgs.msg import PointStamped  # noqa: E402
from sensor_msgs.msg import JointState, Range  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SEED = 11
RUNS = 1              # alone, then once more beside a stray CPG: two runs compared
# The simulator's stamped topics, frame by frame: a frame sent again (sim_node re-sends one that
# got no answer, stamp and all) is the same frame, so each stamp is compared once.
BYTE_EQUAL = {'/antenna/joint_states': JointState, '/antenna/contact': Range, '/antenna/contact_point': PointStamped,
              '/antenna/contact_distance': Range}
TAGGED = ('/antenna/joint_commands', '/antenna/oscillator_event')


@pytest.fixture(scope='module')
def busy_cores():
    """Two CPU-bound loops beside the runs, as on CI's loaded machine."""
    loops = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(2)]
    yield
    for loop in loops:
        loop.kill()
        loop.wait()


def run_demo(out: Path, env: dict, *flags) -> dict:
    proc = subprocess.run([sys.executable, '-m', 'contour_net', 'demo', '--seed', str(SEED), '--out-dir', str(out),
                           *flags],
                          cwd=out.parent, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    bag = Path(re.search(r'^bag:\s+(\S+)', proc.stdout, re.M).group(1))
    return {'stdout': proc.stdout, 'bag': bag, **read_bag_with_mcap(bag)}


def read_bag_with_mcap(bag: Path) -> dict:
    topics = {}
    for file in sorted(bag.glob('*.mcap')):
        with open(file, 'rb') as handle:
            for _, channel, message in make_reader(handle).iter_messages(log_time_order=False):
                topics.setdefault(channel.topic, []).append(bytes(message.data))
    tagged = {}
    for topic in TAGGED:
        msgs = [deserialize_message(data, JointState) for data in topics.get(topic, [])]
        tagged[topic] = [(m.header.frame_id, m.header.stamp.sec, m.header.stamp.nanosec, tuple(m.velocity))
                         for m in msgs]
    return {'topics': topics, 'tagged': tagged}


def decision(run: dict, from_bag: bool = True) -> tuple:
    """Label, confidence and contact as the classifier said them (its confidence to 3 decimals:
    the latched result topics may miss a recorder stopped right after the decision), and before
    them, with ``from_bag``, label, confidence, contact and sim time as the demo printed them (the
    demo counts contacts and sim time from its bag)."""
    said = re.search(r'\[classifier_node\].*recognised (\w+) \(confidence ([\d.]+); (?:early, )?at contact (\d+)\)',
                     run['stdout'])
    assert said, run['stdout'][-2000:]
    if not from_bag:
        return said.groups()
    line = re.search(r'recognised:\s+(\w+), confidence ([\d.]+).*\n.*decided at contact (\d+) \((?:early, )?of 35, '
                     r'([\d.]+) s of sim time\)', run['stdout'])
    assert line, run['stdout'][-2000:]
    return line.groups() + said.groups()


def from_sim_node(messages, kind) -> dict:
    """stamp -> message of the system's own sim_node, without its tag (which names the process),
    compared by value (the CDR's padding after a string is not defined): a frame sent again is the
    same frame; a stray's readings are left out."""
    frames = {}
    for data in messages:
        msg = deserialize_message(data, kind)
        if msg.header.frame_id.startswith('/sim_node#'):
            stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
            msg.header.frame_id = ''
            frames.setdefault(stamp, msg)
    return frames


def from_cpg_node(entries) -> dict:
    """(stamp) -> velocities of the system's own cpg_node (its tag names the process, so it is left out)."""
    return {entry[1:3]: entry[3] for entry in entries if entry[0].startswith('/cpg_node#')}


def recorder_said(run: dict) -> str:
    return next((line for line in run['stdout'].splitlines() if line.startswith('[recorder] recorded')), '')


def lost_by_recorder(run: dict) -> int:
    said = re.search(r'; (\d+) lost \(contour-net bag info\)', recorder_said(run))
    return int(said.group(1)) if said else 0


def assert_same_run(first: dict, other: dict, what: str) -> None:
    """The same decision, and every frame both bags hold the same; a bag holds every frame up to
    the decision unless its recorder said it lost messages (a starved recorder, counted)."""
    what = f'{what} (recorders: {recorder_said(first)!r} / {recorder_said(other)!r})'
    # a bag that lost messages is not the run's record: the demo's count of contacts and sim time
    # from it are not compared, the classifier's own decision is (as every frame both bags hold)
    whole = [run for run in (first, other) if lost_by_recorder(run) == 0]
    assert decision(other, len(whole) == 2) == decision(first, len(whole) == 2), what
    steps = int(round(float(decision(whole[0])[3]) / 0.02)) if whole else 0
    contacts = int(decision(first, False)[2])
    streams = [(t, from_sim_node(first['topics'].get(t, []), kind), from_sim_node(other['topics'].get(t, []), kind))
               for t, kind in BYTE_EQUAL.items()]
    streams += [(t, from_cpg_node(first['tagged'][t]), from_cpg_node(other['tagged'][t])) for t in TAGGED]
    for topic, a, b in streams:
        common = a.keys() & b.keys()
        assert all(a[k] == b[k] for k in common), f'{what}: {topic} differs'
        enough = steps if topic in ('/antenna/joint_states', '/antenna/contact', '/antenna/joint_commands') else contacts
        for run, held in ((first, a), (other, b)):
            assert len(held) >= enough or lost_by_recorder(run) > 0, (what, topic, len(held), enough)
        assert len(common) >= min(enough, len(a), len(b)) // 2, (what, topic, len(common))


def test_one_seed_gives_one_answer_every_run_and_beside_another_systems_stray_nodes(tmp_path, busy_cores, ros_domain):
    own_domains = {k: v for k, v in os.environ.items() if k != 'ROS_DOMAIN_ID'}     # demo leases its own
    runs = [run_demo(tmp_path / f'run{i}', own_domains) for i in range(RUNS)]
    for i, run in enumerate(runs):
        assert 'a domain of its own' in run['stdout'].splitlines()[0], run['stdout'][:500]
        assert 'demo: composed: process contour_net_3d' in run['stdout'], run['stdout'][:1000]
        assert 'refused' not in run['stdout']
    for i, run in enumerate(runs[1:], 1):
        assert_same_run(runs[0], run, f'run {i}')
    # what `make demo` prints is right, too: the true object recognised, the figure drawn, a clean stop
    out = runs[0]['stdout']
    truth = re.search(r'true object:\s+(\w+)', out).group(1)
    label = re.search(r'recognised:\s+(\w+), confidence ([\d.]+)', out)
    assert truth in ('soccer_ball', 'cube', 'tetrahedron') and label.group(1) == truth, out[-3000:]
    decided = re.search(r'the classifier decided at contact (\d+) \((early, )?of 35, ([\d.]+) s of sim time\)', out)
    assert decided and 10 <= int(decided.group(1)) <= 35         # early decisions from the 10th contact on
    assert (tmp_path / 'run0' / 'demo_trace.png').stat().st_size > 10_000
    assert 'stopped cleanly' in out

    # once more on a domain shared with another system's strays (other names, so the supervisor lets
    # the system start beside them), there before the system: a sensing node publishing contacts and
    # readings on our topics at our stamps, and a CPG answering each of its frames (commands and
    # oscillator events on our topics; it took the sensing node's readings, there before ours)
    shared = {**os.environ, 'PYTHONUNBUFFERED': '1'}
    sensor = subprocess.Popen([sys.executable, str(ROOT / 'test' / 'stray_readings.py'), '--ros-args',
                               '-p', 'rate:=50.0'], cwd=ROOT, env=shared, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    stray = subprocess.Popen([sys.executable, '-m', 'contour_net.nodes.cpg_node', '--ros-args',
                              '-r', '__node:=stray_cpg_node', '-p', 'initial_phase:=1.5', '-p', 'contact_timeout:=30.0'],
                             env=shared, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        for proc, says in ((sensor, 'stray readings: publishing'), (stray, 'Contour-Net CPG')):
            for line in proc.stdout:
                if says in line:
                    break
        # as processes: composed, the run may be over before the stray has matched it under load (and
        # the answer must equal the composed run alone's, test_composition's claim once more)
        beside = run_demo(tmp_path / 'beside_a_stray', shared, '--processes')
    finally:
        for proc in (stray, sensor):
            proc.send_signal(signal.SIGINT)
        rest = stray.communicate(timeout=30)[0]
        sensed = sensor.communicate(timeout=30)[0]
    assert f'ROS domain {ros_domain} (from ROS_DOMAIN_ID' in beside['stdout'].splitlines()[0]
    assert 'every node a process of its own' in beside['stdout']       # composed alone == processes beside
    answered = int(re.search(r'stopped after \d+ steps, (\d+) commands', rest).group(1))
    assert answered > 100, rest[-3000:]                        # it answered its frames on our topics
    assert_same_run(runs[0], beside, 'beside a stray cpg_node')
    # every stray command was dropped and counted: refused while its frame was awaited, or for
    # another frame once ours had stepped the simulator (which comes first is up to the DDS race)
    # (what the sim never received under load is not its to count: taken = one command a step)
    sim_end = re.search(r'\[sim_node\].*stopped after (\d+) steps; (\d+) commands received(?:; (\d+) for another '
                        r'frame than the awaited one dropped)?(?:; refused (\d+) joint commands from other sources '
                        r'\(\d+ from (/stray_cpg_node#\S+)\))?', beside['stdout'])
    assert sim_end, beside['stdout'][-3000:]
    steps, received = int(sim_end.group(1)), int(sim_end.group(2))
    other_frames, refused = int(sim_end.group(3) or 0), int(sim_end.group(4) or 0)
    assert received - other_frames - refused in (steps, steps + 1), beside['stdout'][-3000:]   # ours alone
    # the stray's commands reached the simulator and were dropped (how many reach it depends on when
    # DDS matches the stray, there first, with the system's new nodes: 30 of ~1000 in a loaded run)
    assert other_frames + refused > 0, beside['stdout'][-3000:]
    if refused:
        assert 'refused a message from /stray_cpg_node#' in beside['stdout']
    assert re.search(r'\[classifier_node\].*refused \d+ oscillator events from other sources', beside['stdout'])
    assert any(entry[0].startswith('/stray_cpg_node#') for entry in beside['tagged']['/antenna/joint_commands'])
    # the stray sensing node's readings reached our nodes, and each refused and counted them, naming it
    assert re.search(r'stray readings: published \d+ periods as /stray_sensor#', sensed), sensed[-2000:]
    for node, topics in (('cpg_node', ('antenna/joint_states', 'antenna/contact')),
                         ('classifier_node', ('antenna/contact_point', 'antenna/contact_distance'))):
        said = next((line for line in beside['stdout'].splitlines() if f'[{node}]' in line and 'stopped' in line), '')
        for topic in topics:
            refused = re.search(rf'refused (\d+) {topic} messages from other sources \(\d+ from /stray_sensor#', said)
            assert refused and int(refused.group(1)) > 0, (node, topic, said)
    assert 'not of this system' in beside['stdout']
