"""``contour-net bag record``: raw subscriptions into an MCAP bag, like ``ros2 bag record``.

Topics are discovered every ``discovery_period`` (so topics that appear later are picked up),
subscribed raw (the CDR bytes are written as received, never deserialised) with the QoS the
publishers offer (``qos.recording_qos``), and written with the receive time as log time and
the publisher's source time as publish time. SIGINT or SIGTERM stop the recorder cleanly:
the open file is finished (chunk, summary, metadata record) and metadata.yaml written.

Keeping up: rclpy's executor costs ~90 µs a callback, which caps a recorder at ~10 000 messages
a second. So a topic's callback, once woken, takes every message already waiting for it
straight from its subscription (``TopicCounts.drain``) before it returns: one wake-up a batch.

Counting what it lost (rosbag2 makes no promise here): per topic, messages received and written,
and lost ones where they can be known: gaps in the publisher's sequence numbers while the topic
has a single publisher (two writers' sequences interleave) — exactly what a reader of the bag finds
missing between the messages it holds — and rmw's lost-message event, which is the count where
the sequence cannot be used (ones lost before the first or after the last message received only
the middleware may know of). The
counts go to metadata.yaml under ``contour_net_recording`` (rosbag2's readers read only
``rosbag2_bagfile_information``), to ``bag info``, and to a warning while recording.
"""
from __future__ import annotations

import re
import sys
import threading
import time

from contour_net.stop_signals import signals_set
from contour_net.bag.msgdefs import UnknownMessageType, message_class, message_definition
from contour_net.bag.qos import parse_profiles, profiles_to_yaml, recording_qos
from contour_net.bag.format import BagError, TopicInfo
from contour_net.bag.writer import BagWriter

ALWAYS_EXCLUDED = ('/rosout', '/parameter_events')
DRAIN_S = 3.0       # at most this long to write what had arrived (a supervisor waits 5 s, then SIGTERM)
BATCH = 1000        # at most this many messages taken in one callback, so timers and other topics get turns
BESIDE_PERIOD_S = 0.02   # composed (Recorder.run_beside): how often it takes what has arrived
WARN_EVERY_S = 2.0


class TopicCounts:
    """What one topic's subscription received, wrote and (where it can be known) lost."""

    def __init__(self):
        self.received = self.written = 0
        self.lost_events = 0            # rmw's lost-message event (the middleware says it dropped them)
        self.sequence_gaps = 0          # numbers a single publisher sent that never came
        self.single_publisher = True    # gaps are only counted while the topic has one publisher
        self.sequence_counted = True    # ... and they are the loss only if it had one all along
        self.last_sequence = None

    def publishers(self, count: int) -> None:
        self.single_publisher = count <= 1
        self.sequence_counted = self.sequence_counted and self.single_publisher

    def saw(self, sequence) -> int:
        """Note a message's publication sequence number; returns how many it shows were lost."""
        if not sequence:                # 0 or None: the middleware does not number its messages
            return 0
        gap = 0
        if self.last_sequence is not None and sequence > self.last_sequence + 1 and self.single_publisher:
            gap = sequence - self.last_sequence - 1
            self.sequence_gaps += gap
        self.last_sequence = sequence   # lower: a new publisher (respawned), counted from here
        return gap

    @property
    def lost(self) -> int:
        """Both counts see the same losses: the sequence's gaps are exact (the bag's own numbers
        bear them out, bench/bench_recorder_loss.py) where one publisher numbered the topic
        throughout; the middleware's event count stands in where not."""
        return self.sequence_gaps if self.sequence_counted else self.lost_events

    def as_dict(self) -> dict:
        return {'received': self.received, 'written': self.written, 'lost': self.lost,
                'lost_by_sequence': self.sequence_gaps, 'lost_by_event': self.lost_events,
                'sequence_counted': self.sequence_counted}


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


def make_recorder_node(context, writer: BagWriter, select: TopicFilter, discovery_period: float = 0.1,
                       **node_options):
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.node import Node

    from contour_net.nodes.node_shell import say_on_exit

    class Recorder(Node):
        """Subscribes every selected topic as it appears and writes what arrives."""

        def __init__(self):
            super().__init__('contour_net_recorder', context=context, start_parameter_services=False,
                             **node_options)
            self.writer = writer
            self.subscriptions_by_topic = {}
            self.counts = {}                  # topic -> TopicCounts
            self.skipped = set()
            self.received = 0
            self.lock = threading.Lock()
            self.finish_on_destroy = False       # recorder_component: the bag is finished with the node
            self.writer.recording_counts = self.count_table
            self.create_timer(discovery_period, self.discover)
            self.create_timer(max(0.01, writer.flush_interval / 4), self.flush)
            self.discover()

        def count_table(self) -> dict:
            return {name: counts.as_dict() for name, counts in sorted(self.counts.items())}

        def discover(self):
            for name, types in self.get_topic_names_and_types():
                if name in self.counts:
                    # gaps in the sequence mean losses only while one publisher numbers them
                    self.counts[name].publishers(self.count_publishers(name))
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
                counts = self.counts[name] = TopicCounts()
                counts.publishers(len(publishers))
                events = SubscriptionEventCallbacks(message_lost=lambda status, c=counts, n=name: self._lost(c, n, status))
                subscription = self.create_subscription(msg_class, name, lambda *_: None,
                                                        recording_qos(parse_profiles(offered)), raw=True,
                                                        event_callbacks=events)
                subscription.callback = self._callback_for(name, subscription, counts)
                self.subscriptions_by_topic[name] = subscription
                self.get_logger().info(f'recording {name} ({type_name})')

        def _lost(self, counts, name, status):
            counts.lost_events += status.total_count_change
            self.get_logger().warning(f'{name}: the middleware reports {status.total_count_change} messages lost '
                                      f'({counts.lost} so far)', throttle_duration_sec=WARN_EVERY_S)

        def _callback_for(self, name, subscription, counts):
            def on_message(data, info):
                self._write(name, counts, data, info)
                # the executor woke for one; take the others already waiting without a wake-up each
                for _ in range(BATCH):
                    taken = subscription.handle.take_message(subscription.msg_type, True)
                    if taken is None:
                        break
                    self._write(name, counts, *taken)
            return on_message

        def _write(self, name, counts, data, info):
            received = info.get('received_timestamp') or time.time_ns()
            counts.received += 1
            with self.lock:
                self.writer.write(name, data, received, info.get('source_timestamp') or received)
            counts.written += 1
            self.received += 1
            if counts.saw(info.get('publication_sequence_number')):
                self.get_logger().warning(f'{name}: {counts.lost} messages lost so far (gaps in the publisher\'s '
                                          'sequence numbers): the recorder does not keep up',
                                          throttle_duration_sec=WARN_EVERY_S)

        def flush(self):
            with self.lock:
                self.writer.maybe_flush()

        def destroy_node(self):
            """Composed (``finish_on_destroy``), the node owns the bag: what arrived is written and the
            file finished here, after the nodes built after it (destroyed first) sent their last."""
            if not self.finish_on_destroy:
                return super().destroy_node()
            self.drain()
            name = self.get_name()
            super().destroy_node()
            with self.lock:
                path = self.writer.close()
            lost = sum(c['lost'] for c in self.count_table().values())
            say_on_exit(self, name=name, text=f'recorded {self.received} messages on {len(self.writer.topics)} topics into {path}'
                        f'{f"; {lost} lost (contour-net bag info)" if lost else "; none known lost"}')

        def run_beside(self, done: threading.Event, period_s: float = BESIDE_PERIOD_S) -> None:
            """Composed beside other nodes (contour_net.system.container runs it in a thread of its own,
            the node on no executor): every ``period_s`` take all that waits in every subscription, so
            the recorder wakes 50 times a second, not once a message (an executor's wake-up costs
            ~150 µs, more than the lock-step's frame); topics are discovered every discovery period.
            What rmw reports lost needs an executor and is not counted here; the sequence gaps are."""
            next_discovery = 0.0
            while not done.wait(period_s):
                if time.monotonic() >= next_discovery:
                    self.discover()
                    next_discovery = time.monotonic() + discovery_period
                self.drain()
                self.flush()

        def drain(self, within_s: float = DRAIN_S) -> None:
            """Write what has already arrived and waits in the subscriptions' caches (a recorder
            behind on a loaded machine can have thousands), taken straight from them, within_s at most."""
            deadline = time.monotonic() + within_s
            for name, subscription in list(self.subscriptions_by_topic.items()):
                while time.monotonic() < deadline:
                    taken = subscription.handle.take_message(subscription.msg_type, True)
                    if taken is None:
                        break
                    self._write(name, self.counts[name], *taken)

    return Recorder()


def selected_topics(args) -> TopicFilter:
    """The topics ``record``'s arguments select (ValueError or re.error for a bad selection)."""
    return TopicFilter(args.topics or (), args.all, args.regex, args.exclude_regex,
                       include_hidden=args.include_hidden_topics)


def output_folder(args) -> str:
    """The bag folder ``record``'s arguments name, or rosbag2's default name."""
    return args.output or time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


def new_writer(output, compression='zstd', max_bag_size=0, max_bag_duration=0.0, flush_interval=1.0) -> BagWriter:
    return BagWriter(output, compression=compression, max_bag_size=max_bag_size, max_bag_duration=max_bag_duration,
                     flush_interval=flush_interval, definitions=message_definition)


def recorder_component(arguments, context=None, **node_options):
    """``contour-net bag record ARGS`` as a node of a composed process: the bag is finished (what
    arrived drained, the file closed, metadata.yaml written) when the node is destroyed."""
    import argparse

    from contour_net.bag.cli import add_bag_verbs
    parser = argparse.ArgumentParser(prog='contour-net bag', exit_on_error=False)
    add_bag_verbs(parser)
    try:
        args = parser.parse_args(list(arguments))
    except (argparse.ArgumentError, SystemExit) as exc:
        raise ValueError(f'recorder arguments {list(arguments)}: {exc}') from None
    if args.bag_func != 'record':
        raise ValueError(f'only "record" runs composed, got {args.bag_func!r}')
    writer = new_writer(output_folder(args), args.compression, args.max_bag_size, args.max_bag_duration,
                        args.flush_interval)
    node = make_recorder_node(context, writer, selected_topics(args), **node_options)
    node.finish_on_destroy = True
    return node


def record(output, select: TopicFilter, compression='zstd', max_bag_size=0, max_bag_duration=0.0,
           flush_interval=1.0, discovery_period=0.1, stop: threading.Event | None = None,
           domain_id: int | None = None, on_ready=None, ros_args=()) -> dict:
    """Record until SIGINT/SIGTERM (or ``stop`` is set); returns a summary."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    writer = new_writer(output, compression, max_bag_size, max_bag_duration, flush_interval)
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
    counts = node.count_table()
    return {'bag': str(path), 'messages': node.received, 'topics': sorted(writer.topics),
            'files': [f.path for f in writer.files], 'lost': sum(c['lost'] for c in counts.values()),
            'counts': counts}


def main_record(args) -> int:
    try:
        select = selected_topics(args)
    except (ValueError, re.error) as exc:
        print(f'contour-net bag record: {exc}', file=sys.stderr)
        return 2
    output = output_folder(args)
    try:
        summary = record(output, select, args.compression, args.max_bag_size, args.max_bag_duration,
                         args.flush_interval, ros_args=getattr(args, 'ros_args', ()))
    except BagError as exc:
        print(f'contour-net bag record: {exc}', file=sys.stderr)
        return 2
    lost = f'; {summary["lost"]} lost (contour-net bag info)' if summary['lost'] else '; none known lost'
    print(f'recorded {summary["messages"]} messages on {len(summary["topics"])} topics into {summary["bag"]} '
          f'({", ".join(summary["files"]) or "no file: nothing arrived"}){lost}', flush=True)
    return 0
