"""Recording live topics and playing them back, with real processes and an independent reader."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')

from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import JointState, Range  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from contour_net.bag.msgdefs import message_definition  # noqa: E402
from contour_net.bag.play import play  # noqa: E402
from contour_net.bag.format import BagError, TopicInfo  # noqa: E402
from contour_net.bag.reader import read_bag  # noqa: E402
from contour_net.bag.writer import BagWriter  # noqa: E402
from contour_net.nodes.cpg_node import CpgNode  # noqa: E402
from contour_net.nodes.node_shell import CONTROL_QOS, OBSERVER_QOS  # noqa: E402
from sim_bridge.sim_node import SimNode  # noqa: E402

from contour_net.nodes.testing import RosHarness, unique_domain_id  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def stop_recording(recorder) -> str:
    """SIGINT, as Ctrl-C: the recorder must finish its bag and exit 0; returns its output."""
    recorder.send_signal(signal.SIGINT)
    out, _ = recorder.communicate(timeout=30)
    assert recorder.returncode == 0, out
    return out


def start_recorder(output, *args, env):
    return subprocess.Popen([sys.executable, '-m', 'contour_net.bag', 'record', '-o', str(output), *args],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.fixture
def env():
    return {**os.environ, 'ROS_DOMAIN_ID': str(unique_domain_id()), 'PYTHONUNBUFFERED': '1'}


def test_a_live_run_recorded_is_read_back_byte_exact_by_another_reader(tmp_path, env):
    steps = 600
    harness = RosHarness()
    raw = {'/antenna/contact': [], '/antenna/joint_commands': []}
    probe = Node('raw_probe', context=harness.context)
    for topic, kind in (('/antenna/contact', Range), ('/antenna/joint_commands', JointState)):
        probe.create_subscription(kind, topic, lambda data, info, t=topic: raw[t].append((data, info['source_timestamp'])),
                                  OBSERVER_QOS, raw=True)
    harness.add_node(probe)
    recorder = start_recorder(tmp_path / 'live', '--topics', '/antenna/contact', '/antenna/joint_commands',
                              '/antenna/joint_states', '--flush-interval', '0.2', env=env)
    try:
        # joint_states@the recorder: cpg_node subscribes joint_states too, so the entry names the recorder
        cpg = harness.add(CpgNode, {'contact_timeout': 30.0})
        sim = harness.add(SimNode, {'seed': 3, 'max_steps': steps,
                                    'wait_for_subscribers': ['antenna/contact', 'antenna/joint_states@contour_net_recorder']})
        assert harness.spin_until(lambda: sim.finished or sim.antenna.step_count >= steps, timeout=120)
        # lock-step: one command answers each of the steps + 1 frames; the probe has them all
        assert harness.spin_until(lambda: len(raw['/antenna/contact']) == cpg.commands_sent == steps + 1
                                  and len(raw['/antenna/joint_commands']) == steps + 1, timeout=20)
        recorded = {'/antenna/contact', '/antenna/joint_commands', '/antenna/joint_states'}
        for node in harness.nodes:             # everything sent is in the recorder's reader cache
            for publisher in node.publishers:
                if publisher.topic_name in recorded:
                    assert publisher.wait_for_all_acked(Duration(seconds=30)), publisher.topic_name
        stop_recording(recorder)
    finally:
        if recorder.poll() is None:
            recorder.kill()
        harness.close()
    files = sorted((tmp_path / 'live').glob('*.mcap'))
    got = {}
    with open(files[0], 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            got.setdefault(channel.topic, []).append((message, decoded))
    for topic, expected in raw.items():
        assert len(got[topic]) == len(expected), topic
        for (message, _), (data, source_time) in zip(got[topic], expected):
            # the bytes as DDS delivered them across processes: the probe's (same participant as the
            # publisher) plus the wire's zero padding to a 4-byte boundary
            assert message.data[:len(data)] == bytes(data) and not any(message.data[len(data):])
            assert len(message.data) % 4 == 0 and len(message.data) - len(data) < 4
            assert message.publish_time == source_time, topic
    joint_states = got['/antenna/joint_states']
    assert len(joint_states) == steps + 1                                 # every frame, from step 0
    stamps = [d.header.stamp.sec * 10**9 + d.header.stamp.nanosec for _, d in joint_states]
    assert stamps == [k * 20_000_000 for k in range(steps + 1)]
    log_times = [m.log_time for m, _ in joint_states]
    assert all(b >= a for a, b in zip(log_times, log_times[1:]))
    assert abs(log_times[0] / 1e9 - time.time()) < 600                    # receive time, wall clock


def write_timed_bag(path, count, period_ns, topic='/timed', type_name='std_msgs/msg/String'):
    t0 = 1_800_000_000_000_000_000
    with BagWriter(path, definitions=message_definition) as writer:
        writer.add_topic(TopicInfo(topic, type_name, '- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n'))
        for i in range(count):
            writer.write(topic, serialize_message(String(data=str(i))), t0 + i * period_ns)


def test_playback_keeps_the_recorded_timing(tmp_path, env):
    """`contour-net bag play` as its own process, as a user runs it; the subscriber here takes the
    arrival time DDS stamped on each message (received_timestamp), not when its Python callback
    ran, so the figure is the player's and the transport's, not this test's executor's."""
    count, period = 400, 10_000_000
    write_timed_bag(tmp_path / 'timed', count, period)
    harness = RosHarness()
    received = []
    node = Node('timing_probe', context=harness.context)
    node.create_subscription(String, '/timed', lambda m, info: received.append((int(m.data), info['received_timestamp'])),
                             OBSERVER_QOS)
    harness.add_node(node)
    player = subprocess.Popen([sys.executable, '-m', 'contour_net', 'bag', 'play', str(tmp_path / 'timed'),
                               '--wait-for-subscribers', '30'], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True)
    try:
        arrived = harness.spin_until(lambda: len(received) == count, timeout=60)
        out, _ = player.communicate(timeout=30)
        missing = sorted(set(range(count)) - {i for i, _ in received})
        assert arrived, f'{len(received)} of {count} arrived, missing {missing[:20]}; player: {out}'
    finally:
        if player.poll() is None:
            player.kill()
        harness.close()
    assert player.returncode == 0 and f'played {count} messages' in out, out
    index = np.array([i for i, _ in received])
    assert np.array_equal(index, np.arange(count))
    t = np.array([r for _, r in received], dtype=np.int64)
    planned = index * period
    offset = t - t[0] - planned                                          # each arrival against its slot [ns]
    quarter = count // 4                                                 # drift: the last quarter's median offset
    drift = (np.median(offset[-quarter:]) - np.median(offset[:quarter])) / (  # against the first's, per ns
        planned[-quarter:].mean() - planned[:quarter].mean())
    lateness_ms = np.abs(offset - np.median(offset)) / 1e6               # off its slot
    error_ms = np.abs(np.diff(t) - period) / 1e6                          # inter-message timing error
    print(f'playback timing error p50 {np.median(error_ms):.3f} ms, p99 {np.percentile(error_ms, 99):.3f} ms; '
          f'off its slot p50 {np.median(lateness_ms):.3f} ms, p90 {np.percentile(lateness_ms, 90):.3f} ms, '
          f'p99 {np.percentile(lateness_ms, 99):.3f} ms; drift {drift:.2e}')
    # The 2 ms p99 target is measured by bench/bench_bag.py (docs/BENCHMARKS.md) on a quiet machine;
    # this test runs on shared ones, so it asks what holds under any load that still lets the test
    # run: no drift from the bag's clock (medians of the first and last quarters, which a process
    # descheduled for a while does not move), most messages nearer their own 10 ms slot than a
    # neighbour's and 90 % within a slot of it. With the suite and two busy loops on the two cores:
    # p50 2.4 ms, p90 6.3 ms, p99 54 ms (the stalls of a starved process). A player that bursts,
    # sleeps whole periods or drifts fails.
    assert abs(drift) < 2e-3               # 0.2 %: a player off its clock is off by far more
    assert np.median(lateness_ms) < period / 2e6 and np.percentile(lateness_ms, 90) < period / 1e6


def test_a_subscriber_already_running_gets_every_message_of_a_bag_played_with_no_flags(tmp_path, env):
    """What a user does: a node listening, then `contour-net bag play BAG`. Without the default
    wait for discovery, the first ~2 s of a 100 Hz bag went out before the player had matched
    the subscriber (8 of 200 arrived). The bag is written by mcap-ros2-support's own writer."""
    from mcap_ros2.writer import Writer as McapRos2Writer
    count, period = 200, 10_000_000
    bag = tmp_path / 'other_writer'
    bag.mkdir()
    t0 = 1_800_000_000_000_000_000
    with open(bag / 'other_writer_0.mcap', 'wb') as stream:
        writer = McapRos2Writer(stream)
        schema = writer.register_msgdef('std_msgs/msg/String', 'string data')
        for i in range(count):
            writer.write_message('/chatter', schema, {'data': str(i)}, log_time=t0 + i * period)
        writer.finish()
    harness = RosHarness()
    received = []
    node = Node('listener', context=harness.context)
    node.create_subscription(String, '/chatter', lambda m: received.append(int(m.data)), OBSERVER_QOS)
    harness.add_node(node)
    harness.executor.spin_once(timeout_sec=0.1)          # the listener exists before the player starts
    player = subprocess.Popen([sys.executable, '-m', 'contour_net', 'bag', 'play', str(bag)], cwd=ROOT, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert harness.spin_until(lambda: player.poll() is not None, timeout=120)
        harness.spin_until(lambda: len(received) == count, timeout=10)
        out, _ = player.communicate(timeout=30)
    finally:
        if player.poll() is None:
            player.kill()
        harness.close()
    assert player.returncode == 0, out
    assert received == list(range(count)), f'{len(received)} of {count} arrived; player: {out}'
    assert 'discovery: every played topic (1) has a subscriber' in out, out


def test_playback_at_double_rate_and_from_an_offset_with_remapping(tmp_path):
    write_timed_bag(tmp_path / 'timed', 200, 10_000_000)
    harness = RosHarness()
    received = []
    node = Node('rate_probe', context=harness.context)
    node.create_subscription(String, '/elsewhere', lambda m: received.append((int(m.data), time.perf_counter_ns())),
                             OBSERVER_QOS)
    harness.add_node(node)
    player = threading.Thread(target=play, args=(tmp_path / 'timed',), kwargs=dict(
        rate=2.0, start_offset=1.0, remap={'/timed': '/elsewhere'}, domain_id=unique_domain_id(),
        wait_for_subscribers=10.0))
    player.start()
    try:
        assert harness.spin_until(lambda: len(received) == 100, timeout=60)
    finally:
        player.join(timeout=20)
        harness.close()
    assert [i for i, _ in received] == list(range(100, 200))              # the first second skipped
    span = (received[-1][1] - received[0][1]) / 1e9
    assert span == pytest.approx(99 * 0.010 / 2, abs=0.05)                # twice as fast


def test_a_recorder_killed_with_sigkill_loses_at_most_one_flush_interval(tmp_path, env):
    flush, rate = 0.5, 200.0
    harness = RosHarness()
    node = Node('publisher', context=harness.context)
    pub = node.create_publisher(String, '/counter', CONTROL_QOS)
    harness.add_node(node)
    recorder = start_recorder(tmp_path / 'crash', '--topics', '/counter', '--flush-interval', str(flush), env=env)
    try:
        assert harness.spin_until(lambda: pub.get_subscription_count() > 0, timeout=30)
        sent = 0
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:
            pub.publish(String(data=str(sent)))
            sent += 1
            harness.executor.spin_once(timeout_sec=1 / rate)
        recorder.kill()                                                   # SIGKILL, mid-run
        recorder.wait(timeout=10)
    finally:
        if recorder.poll() is None:
            recorder.kill()
        harness.close()
    files = sorted((tmp_path / 'crash').glob('*.mcap'))
    assert files and not (tmp_path / 'crash' / 'metadata.yaml').exists()   # it never finished
    with pytest.raises(BagError, match='recover'):
        list(read_bag(files[0]))
    proc = subprocess.run([sys.executable, '-m', 'contour_net', 'bag', 'recover', str(files[0]), str(tmp_path / 'saved')],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    kept = [int(m.data[8:].split(b'\x00')[0]) for m in read_bag(tmp_path / 'saved')]
    assert kept == list(range(len(kept)))                                 # a complete prefix
    lost = sent - len(kept)
    print(f'sent {sent}, recovered {len(kept)}, lost {lost} (one flush interval = {rate * flush:.0f} messages)')
    assert lost <= rate * flush * 1.5 + 10    # one interval, with slack for this shared machine's timing


def test_unknown_message_types_and_bad_bags_are_refused_clearly(tmp_path):
    with BagWriter(tmp_path / 'odd') as writer:
        writer.add_topic(TopicInfo('/odd', 'nosuch_msgs/msg/Thing'))
        writer.write('/odd', b'\x00\x01\x00\x00', 1)
    with pytest.raises(BagError, match="unknown message type 'nosuch_msgs/msg/Thing'"):
        play(tmp_path / 'odd', domain_id=unique_domain_id())
    proc = subprocess.run([sys.executable, '-m', 'contour_net', 'bag', 'play', str(tmp_path / 'nothing')],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and 'no such bag' in proc.stderr
    proc = subprocess.run([sys.executable, '-m', 'contour_net', 'bag', 'record', '-o', str(tmp_path / 'x')],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and 'nothing to record' in proc.stderr


def test_a_bag_written_by_another_writer_plays_with_clock_and_loop(tmp_path):
    """mcap-ros2's own Writer (its own CDR encoder, no metadata.yaml, no QoS metadata)."""
    from mcap_ros2.writer import Writer as Ros2Writer

    path = tmp_path / 'foreign.mcap'
    t0 = 1_900_000_000_000_000_000
    with open(path, 'wb') as stream:
        writer = Ros2Writer(stream)
        schema = writer.register_msgdef('std_msgs/msg/String', 'string data\n')
        for i in range(50):
            writer.write_message('/foreign', schema, {'data': f'm{i}'}, log_time=t0 + i * 10_000_000)
        writer.finish()
    harness = RosHarness()
    received, clocks = [], []
    node = Node('foreign_probe', context=harness.context)
    node.create_subscription(String, '/foreign', lambda m: received.append(m.data), OBSERVER_QOS)
    from rosgraph_msgs.msg import Clock
    node.create_subscription(Clock, '/clock', lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), 10)
    harness.add_node(node)
    stop = threading.Event()
    result = {}
    player = threading.Thread(target=lambda: result.update(play(
        path, loop=True, clock_hz=100.0, domain_id=unique_domain_id(), stop=stop, wait_for_subscribers=10.0)))
    player.start()
    try:
        assert harness.spin_until(lambda: len(received) >= 100, timeout=60)     # twice round the loop
    finally:
        stop.set()
        player.join(timeout=10)
        harness.close()
    assert received[:100] == [f'm{i}' for i in range(50)] * 2
    assert result['loops'] >= 2
    assert len(clocks) >= 20 and all(t0 <= c <= t0 + 600_000_000 for c in clocks)   # bag time, not wall time


def test_the_recorder_writes_its_whole_backlog_when_stopped(tmp_path, env):
    """SIGINT right after a burst: every message the recorder's subscription had acknowledged
    (DDS holds it in the reader cache, the callbacks behind) is in the finished bag."""
    count = 5000
    harness = RosHarness()
    node = Node('burst', context=harness.context)
    pub = node.create_publisher(String, '/burst', OBSERVER_QOS)
    harness.add_node(node)
    recorder = start_recorder(tmp_path / 'burst', '--topics', '/burst', env=env)
    try:
        assert harness.spin_until(lambda: pub.get_subscription_count() > 0, timeout=30)
        # no wait for the recorder's side of matching: a reliable writer keeps every sample for a
        # matched reader until that reader acknowledges it (wait_for_all_acked below)
        for i in range(count):
            pub.publish(String(data=str(i)))
        assert pub.wait_for_all_acked(Duration(seconds=30))
        out = stop_recording(recorder)
    finally:
        if recorder.poll() is None:
            recorder.kill()
        harness.close()
    kept = [int(m.data[8:].split(b'\x00')[0]) for m in read_bag(tmp_path / 'burst')]
    assert kept == list(range(count)), f'{len(kept)} of {count} in the bag; {out}'


def numbers_in_bag(bag) -> dict:
    """Per topic, the UInt32 values the bag holds, read with mcap's own reader."""
    import struct
    found = {}
    for file in sorted(bag.glob('*.mcap')):
        with open(file, 'rb') as handle:
            for _, channel, message in make_reader(handle).iter_messages(log_time_order=False):
                found.setdefault(channel.topic, []).append(struct.unpack_from('<I', message.data, 4)[0])
    return found


def test_the_recorder_counts_what_it_received_wrote_and_lost_as_a_second_reader_finds(tmp_path, env):
    """Three publishers flat out: whether or not the recorder keeps up, its counts in metadata.yaml
    and `bag info` are what mcap's reader finds in the bag and missing from 0 .. N-1."""
    import yaml
    from std_msgs.msg import UInt32

    from contour_net.bag.info import bag_info, format_info
    topics, count = ['/numbered_0', '/numbered_1', '/numbered_2'], 20000
    harness = RosHarness()
    node = Node('numberer', context=harness.context)
    publishers = [node.create_publisher(UInt32, t, 10) for t in topics]
    harness.add_node(node)
    recorder = start_recorder(tmp_path / 'numbers', '--topics', *topics, env=env)
    try:
        assert harness.spin_until(lambda: all(p.get_subscription_count() for p in publishers), timeout=30)
        for k in range(count):
            for publisher in publishers:
                publisher.publish(UInt32(data=k))
        for publisher in publishers:
            publisher.wait_for_all_acked(Duration(seconds=30))
        said = stop_recording(recorder)
    finally:
        harness.close()
    found = numbers_in_bag(tmp_path / 'numbers')
    counts = yaml.safe_load((tmp_path / 'numbers' / 'metadata.yaml').read_text())['contour_net_recording']['topics']
    for topic in topics:
        values = found[topic]
        assert values == sorted(set(values))                      # each once, in order
        missing = values[-1] + 1 - values[0] - len(values)        # what a reader of the bag finds missing
        assert counts[topic]['received'] == counts[topic]['written'] == len(values)
        assert counts[topic]['sequence_counted'] and counts[topic]['lost'] == missing, (topic, counts[topic], missing)
    total_lost = sum(counts[t]['lost'] for t in topics)
    assert (f'{total_lost} lost' if total_lost else 'none known lost') in said
    text = format_info(bag_info(tmp_path / 'numbers'))
    assert f'Lost:              {total_lost} messages' in text
    assert f'Topic: /numbered_0 | Received: {len(found["/numbered_0"])} | Written: {len(found["/numbered_0"])}' in text
    kept = sum(len(v) for v in found.values())
    print(f'{3 * count} published flat out: {kept} in the bag, {total_lost} lost between and counted, '
          f'{3 * count - kept - total_lost} after the last one the recorder got')


def test_sequence_gaps_count_losses_only_while_one_publisher_numbers_the_topic():
    from contour_net.bag.record import TopicCounts
    counts = TopicCounts()
    for sequence in (1, 2, 5, 6, 9):                   # 3, 4, 7, 8 never came
        counts.saw(sequence)
    assert counts.sequence_gaps == 4 and counts.lost == 4
    counts.saw(1)                                       # a respawned publisher starts again: no loss
    counts.saw(2)
    assert counts.lost == 4
    counts.lost_events = 10
    counts.publishers(2)                                # a second publisher: gaps mean nothing now
    counts.saw(7)
    assert counts.sequence_gaps == 4 and not counts.sequence_counted and counts.lost == 10
    counts.publishers(1)                                # and the count stays the middleware's
    assert counts.lost == 10
