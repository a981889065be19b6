"""``contour-net bag record``: raw subscriptions into an MCAP bag, like ``ros2 bag record``.

Topics are discovered every ``discovery_period`` (so topics that appear later are picked up),
subscribed raw (the CDR bytes are written as received, never deserialised) with the QoS the
publishers offer (``qos.recording_qos``), and written with the receive time as log time and
the publisher's source time as publish time. SIGINT or SIGTERM stop the recorder cleanly:
the open file is finished (chunk, summary, metadata record) and metadata.yaml written.
"""
from __future__ import annotations

import re
import sys
import threading
import time

from ..stop_signals import signals_set
from .msgdefs import UnknownMessageType, message_class, message_definition
from .qos import parse_profiles, profiles_to_yaml, recording_qos
from .storage import BagError, BagWriter, TopicInfo

ALWAYS_EXCLUDED = ('/rosout', '/parameter_events')
DRAIN_S = 3.0       # at most this long to write what had arrived (a supervisor waits 5 s, then SIGTERM)


class TopicFilter:
    """Which topics to record: --topics, --all, --regex, --exclude-regex (rosbag2's rules)."""

    def __init__(self, topics=(), all_topics=False, regex=None, exclude_regex=None, include_hidden=False):
        if not topics and not all_topics and not regex:
            raise ValueError('nothing to record: give --topics, --all or --regex')
        self.topics = set(topics)
        self.all = all_topics
        self.regex = re.compile(regex) if regex else None
        self.exclude = re.compile(exclude_regex) if exclude_regex else None
        self.include_hidden = include_hidden

    def __call__(self, name: str) -> bool:
        if name in self.topics:
            return True
        if name in ALWAYS_EXCLUDED or (not self.include_hidden and any(p.startswith('_') for p in name.split('/'))):
            return False
        if self.exclude and self.exclude.search(name):
            return False
        return self.all or bool(self.regex and self.regex.search(name))


def make_recorder_node(context, writer: BagWriter, select: TopicFilter, discovery_period: float = 0.1):
    from rclpy.node import Node

    class Recorder(Node):
        """Subscribes every selected topic as it appears and writes what arrives."""

        def __init__(self):
            super().__init__('contour_net_recorder', context=context, start_parameter_services=False)
            self.writer = writer
            self.subscriptions_by_topic = {}
            self.skipped = set()
            self.received = 0
            self.lock = threading.Lock()
            self.create_timer(discovery_period, self.discover)
            self.create_timer(max(0.01, writer.flush_interval / 4), self.flush)
            self.discover()

        def discover(self):
            for name, types in self.get_topic_names_and_types():
                if name in self.subscriptions_by_topic or name in self.skipped or not select(name):
                    continue
                publishers = self.get_publishers_info_by_topic(name)
                if not publishers:
                    continue                      # a subscriber only: nothing to record yet
                type_name = types[0]
                try:
                    msg_class = message_class(type_name)
                    message_definition(type_name)
                except UnknownMessageType as exc:
                    self.skipped.add(name)
                    self.get_logger().warning(f'not recording {name}: unknown message type {type_name} ({exc})')
                    continue
                offered = profiles_to_yaml([p.qos_profile for p in publishers])
                with self.lock:
                    self.writer.add_topic(TopicInfo(name, type_name, offered))
                self.subscriptions_by_topic[name] = self.create_subscription(
                    msg_class, name, self._callback_for(name), recording_qos(parse_profiles(offered)), raw=True)
                self.get_logger().info(f'recording {name} ({type_name})')

        def _callback_for(self, name):
            def on_message(data, info):
                received = info.get('received_timestamp') or time.time_ns()
                with self.lock:
                    self.writer.write(name, data, received, info.get('source_timestamp') or received)
                self.received += 1
            return on_message

        def flush(self):
            with self.lock:
                self.writer.maybe_flush()

    return Recorder()


def record(output, select: TopicFilter, compression='zstd', max_bag_size=0, max_bag_duration=0.0,
           flush_interval=1.0, discovery_period=0.1, stop: threading.Event | None = None,
           domain_id: int | None = None, on_ready=None, ros_args=()) -> dict:
    """Record until SIGINT/SIGTERM (or ``stop`` is set); returns a summary."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    writer = BagWriter(output, compression=compression, max_bag_size=max_bag_size,
                       max_bag_duration=max_bag_duration, flush_interval=flush_interval,
                       definitions=message_definition)
    stop = stop or threading.Event()
    with signals_set(stop):
        context = Context()
        rclpy.init(context=context, args=['contour_net_bag', *ros_args], domain_id=domain_id,
                   signal_handler_options=rclpy.SignalHandlerOptions.NO)
        executor = SingleThreadedExecutor(context=context)
        node = make_recorder_node(context, writer, select, discovery_period)
        executor.add_node(node)
        if on_ready is not None:
            on_ready(node)
        try:
            while not stop.is_set():
                executor.spin_once(timeout_sec=0.05)
        finally:
            # What has already arrived still goes in: DDS holds it in the subscriptions' caches (a
            # recorder behind on a loaded machine can have thousands waiting), so take messages
            # until a few turns bring nothing, within DRAIN_S.
            deadline, idle = time.monotonic() + DRAIN_S, 0
            while idle < 5 and time.monotonic() < deadline:
                before = node.received
                executor.spin_once(timeout_sec=0.01)
                idle = idle + 1 if node.received == before else 0
            executor.remove_node(node)
            node.destroy_node()
            executor.shutdown()
            rclpy.try_shutdown(context=context)
            with node.lock:
                path = writer.close()
    return {'bag': str(path), 'messages': node.received, 'topics': sorted(writer.topics),
            'files': [f.path for f in writer.files]}


def main_record(args) -> int:
    try:
        select = TopicFilter(args.topics or (), args.all, args.regex, args.exclude_regex,
                             include_hidden=args.include_hidden_topics)
    except (ValueError, re.error) as exc:
        print(f'contour-net bag record: {exc}', file=sys.stderr)
        return 2
    output = args.output or time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
    try:
        summary = record(output, select, args.compression, args.max_bag_size, args.max_bag_duration,
                         args.flush_interval, ros_args=getattr(args, 'ros_args', ()))
    except BagError as exc:
        print(f'contour-net bag record: {exc}', file=sys.stderr)
        return 2
    print(f'recorded {summary["messages"]} messages on {len(summary["topics"])} topics into {summary["bag"]} '
          f'({", ".join(summary["files"]) or "no file: nothing arrived"})', flush=True)
    return 0
