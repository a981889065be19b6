"""MCAP bag speed, one run: offline writing, live recording without loss, replay timing.

  offline  - BagWriter (rosbag2 layout, zstd chunks, time-bound flushing) against the bare
             mcap Writer on the same pre-serialised JointState messages: msg/s and ratio;
  system   - sim_node (realtime, dt = 1 ms: a 1 kHz control rate), cpg_node and classifier_node
             as processes, recorded with `contour-net bag record --all`: messages published
             (from sim_node's step count) against messages recorded, per topic;
  rate     - one publisher here at rising rates to a recorder process: the highest rate with
             nothing lost;
  replay   - `bag play` (a process) of messages 10 ms and 1 ms apart into a subscriber here:
             inter-message timing error (arrival intervals against recorded intervals), p50/p99;
  readahead - the player's own publish lateness (publish call against its planned time) fed by
             its read-ahead thread from the file, against the same loop fed from a list already
             in memory (the baseline: no reading at all), one after the other in one run.

    .venv/bin/python bench/bench_bag.py [--seconds 10] [--parts offline system rate replay]
"""
from __future__ import annotations

import argparse
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from rclpy.node import Node  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from contour_net.bag.info import bag_info  # noqa: E402
from contour_net.bag.msgdefs import message_definition  # noqa: E402
from contour_net.bag.format import TopicInfo  # noqa: E402
from contour_net.bag.writer import BagWriter  # noqa: E402
from contour_net.nodes.node_shell import OBSERVER_QOS  # noqa: E402
from contour_net.nodes.testing import RosHarness  # noqa: E402


def offline(workdir, count=200_000):
    from mcap.writer import CompressionType, Writer

    payloads = []
    for i in range(1000):
        msg = JointState(name=['alpha', 'beta'], position=[0.001 * i, 0.2], velocity=[0.1, -0.1])
        msg.header.stamp.sec = i
        payloads.append(serialize_message(msg))
    t0 = time.perf_counter()
    with BagWriter(os.path.join(workdir, 'ours'), definitions=message_definition) as writer:
        writer.add_topic(TopicInfo('/antenna/joint_states', 'sensor_msgs/msg/JointState'))
        for i in range(count):
            writer.write('/antenna/joint_states', payloads[i % 1000], i * 1000)
    ours = count / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    with open(os.path.join(workdir, 'bare.mcap'), 'wb') as stream:
        bare = Writer(stream, compression=CompressionType.ZSTD)
        bare.start(profile='ros2')
        schema = bare.register_schema('sensor_msgs/msg/JointState', 'ros2msg', b'')
        channel = bare.register_channel('/antenna/joint_states', 'cdr', schema)
        for i in range(count):
            bare.add_message(channel, log_time=i * 1000, data=payloads[i % 1000], publish_time=i * 1000)
        bare.finish()
    return ours, count / (time.perf_counter() - t0)


def system_at_1khz(workdir, seconds, domain):
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain), 'PYTHONPATH': ROOT}
    bag = os.path.join(workdir, 'system')

    def start(*args):
        return subprocess.Popen([sys.executable, *args], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
    recorder = start('-m', 'contour_net.bag', 'record', '-o', bag, '--all')
    time.sleep(2.0)
    nodes = [start('-m', 'contour_net.nodes.classifier_node', '--ros-args', '-p', 'dt:=0.001'),
             start('-m', 'contour_net.nodes.cpg_node', '--ros-args', '-p', 'dt:=0.001', '-p', 'contact_timeout:=30.0',
                   '-p', 'wait_for_subscribers:=[antenna/joint_commands, antenna/oscillator_event]'),
             start('-m', 'sim_bridge.sim_node', '--ros-args', '-p', 'mode:=realtime', '-p', 'dt:=0.001',
                   '-p', 'seed:=3', '-p', f'max_steps:={int(seconds * 1000)}',
                   '-p', 'wait_for_subscribers:=[antenna/contact, antenna/joint_states@contour_net_recorder]')]
    time.sleep(seconds + 8.0)       # start-up, then `seconds` of stepping at 1 kHz
    for proc in nodes:
        proc.send_signal(signal.SIGINT)
    outputs = [proc.communicate(timeout=20)[0] for proc in nodes]
    time.sleep(1.0)
    recorder.send_signal(signal.SIGINT)
    recorder.communicate(timeout=30)
    info = bag_info(bag)
    frames = info['topics'].get('/antenna/joint_states', {}).get('count', 0)
    import re
    steps = re.search(r'stopped after (\d+) steps', outputs[2])
    return info, frames, int(steps.group(1)) + 1 if steps else None


def highest_rate(workdir, domain, rates=(1000, 2000, 5000, 10000, 20000), seconds=3.0):
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain), 'PYTHONPATH': ROOT}
    results = []
    for rate in rates:
        bag = os.path.join(workdir, f'rate_{rate}')
        recorder = subprocess.Popen([sys.executable, '-m', 'contour_net.bag', 'record', '-o', bag, '--topics', '/load'],
                                    cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        harness = RosHarness(domain_id=domain)
        node = Node('load', context=harness.context)
        harness.nodes.append(node)
        pub = node.create_publisher(String, '/load', OBSERVER_QOS)
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        sent, t0 = 0, time.perf_counter()
        period = 1.0 / rate
        while time.perf_counter() - t0 < seconds:
            target = t0 + sent * period
            while time.perf_counter() < target:
                pass
            pub.publish(String(data=str(sent)))
            sent += 1
        achieved = sent / (time.perf_counter() - t0)
        time.sleep(2.0)
        recorder.send_signal(signal.SIGINT)
        recorder.wait(timeout=60)
        harness.close()
        got = bag_info(bag)['topics'].get('/load', {}).get('count', 0)
        results.append((rate, achieved, sent, got))
        if got < sent:
            break
    return results


def replay(workdir, domain, count, period_ns):
    """`contour-net bag play` as a process of its own; the subscriber here times the arrivals.

    The messages carry 150 bytes of padding and the chunks are 64 KiB (a recorder's are about a
    flush interval of data), so playback crosses a chunk every ~400 messages, as in a real run.
    """
    path = os.path.join(workdir, f'replay_{period_ns}')
    with BagWriter(path, definitions=message_definition, chunk_size=64 * 1024) as writer:
        writer.add_topic(TopicInfo('/timed', 'std_msgs/msg/String', '- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n'))
        for i in range(count):
            writer.write('/timed', serialize_message(String(data=f'{i} ' + 'x' * 150)), i * period_ns)
    harness = RosHarness(domain_id=domain)
    received = []
    node = Node('timing', context=harness.context)
    # the arrival time DDS stamps on each message, not when this process's callback ran
    node.create_subscription(String, '/timed', lambda m, info: received.append((int(m.data.split()[0]),
                                                                                 info['received_timestamp'])),
                             OBSERVER_QOS)
    harness.add_node(node)
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain), 'PYTHONPATH': ROOT}
    player = subprocess.Popen([sys.executable, '-m', 'contour_net.bag', 'play', path, '--wait-for-subscribers', '30'],
                              cwd=ROOT,
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    harness.spin_until(lambda: len(received) == count, timeout=120)
    player.wait(timeout=60)
    harness.close()
    index = np.array([i for i, _ in received])
    t = np.array([r for _, r in received], dtype=np.int64)
    # inter-message error: each arrival interval against the recorded interval
    error = np.abs(np.diff(t) - np.diff(index) * period_ns) / 1e6
    return len(received), float(np.median(error)), float(np.percentile(error, 99))


def publish_lateness(workdir, domain, count=5000, period_ns=1_000_000, rounds=3):
    """p50/p99 publish lateness (ms) of the player loop: streamed from the bag vs from a list."""
    import threading
    import rclpy
    from rclpy.context import Context
    from contour_net.bag.play import _ReadAhead, _publish_on_time
    from contour_net.bag.reader import iter_log_time_order
    path = os.path.join(workdir, 'readahead')
    with BagWriter(path, definitions=message_definition, chunk_size=64 * 1024) as writer:
        writer.add_topic(TopicInfo('/timed', 'std_msgs/msg/String', '- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n'))
        for i in range(count):
            writer.write('/timed', serialize_message(String(data=f'{i} ' + 'x' * 150)), i * period_ns)
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('readahead_bench', context=context)
    publishers = {'/timed': node.create_publisher(String, '/timed', 10)}
    results = {'streamed': [], 'in memory': []}
    try:
        for _ in range(rounds):
            for name in results:
                late = []
                def on_publish(topic, data, planned, actual):
                    late.append((actual - planned) / 1e6)
                if name == 'streamed':
                    # depth 500 < count: the thread reads chunks (every ~400 messages) while playing
                    source = _ReadAhead(iter_log_time_order(path), depth=500)
                    _publish_on_time(iter(source), publishers, 0, 1.0, None, None, threading.Event(), on_publish)
                    source.close()
                else:
                    messages = list(iter_log_time_order(path))
                    _publish_on_time(messages, publishers, 0, 1.0, None, None, threading.Event(), on_publish)
                results[name].extend(late)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return {name: (float(np.median(v)), float(np.percentile(v, 99))) for name, v in results.items()}


PARTS = ('offline', 'system', 'rate', 'replay', 'readahead')


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='stepping time of the 1 kHz system run')
    parser.add_argument('--parts', nargs='+', choices=PARTS, default=list(PARTS), help='which measurements to run')
    args = parser.parse_args()
    domain = 150 + os.getpid() % 80
    workdir = tempfile.mkdtemp(prefix='bench_bag_')
    try:
        offline_rates = offline(workdir) if 'offline' in args.parts else None
        system = system_at_1khz(workdir, args.seconds, domain) if 'system' in args.parts else None
        rates = highest_rate(workdir, domain) if 'rate' in args.parts else []
        replays = [(period, *replay(workdir, domain, count, period)) for period, count in
                   ((10_000_000, 1000), (1_000_000, 3000))] if 'replay' in args.parts else []
        lateness = publish_lateness(workdir, domain) if 'readahead' in args.parts else None
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    print(f'# {time.strftime("%Y-%m-%d")} {platform.node()} {platform.machine()}, {os.cpu_count()} cores, '
          f'Python {platform.python_version()}')
    if offline_rates:
        ours, bare = offline_rates
        print(f'offline write: BagWriter {ours:,.0f} msg/s, bare mcap Writer {bare:,.0f} msg/s, ratio {ours / bare:.2f}')
    if system:
        info, frames, published = system
        print(f'system at 1 kHz ({args.seconds:g} s): {frames} of {published} frames sim_node published recorded '
              f'({"none lost" if frames == published else f"{(published or 0) - frames} lost"}); per topic:')
        for name, entry in sorted(info['topics'].items()):
            print(f'    {name:28s} {entry["count"]:7d}  {entry["rate_hz"]:8.1f} Hz')
    for rate, achieved, sent, got in rates:
        print(f'rate {rate:6d}/s (achieved {achieved:8.0f}/s): sent {sent:6d}, recorded {got:6d}, lost {sent - got}')
    for period, received, p50, p99 in replays:
        print(f'replay, messages {period / 1e6:g} ms apart: {received} received, inter-message timing error '
              f'p50 {p50:.3f} ms, p99 {p99:.3f} ms')
    if lateness:
        (s50, s99), (m50, m99) = lateness['streamed'], lateness['in memory']
        print(f'player publish lateness, 1 ms apart, 3 x 5000: streamed (read-ahead 500 deep) p50 {s50:.3f} ms, '
              f'p99 {s99:.3f} ms; from a list in memory p50 {m50:.3f} ms, p99 {m99:.3f} ms; '
              f'p99 ratio {s99 / m99:.2f}')


if __name__ == '__main__':
    main()
