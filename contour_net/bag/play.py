"""``contour-net bag play``: publish a bag's messages with their recorded timing, like ``ros2 bag play``.

Messages go out in log-time order at their recorded offsets (divided by ``rate``), as the
recorded bytes (raw publish: no deserialisation), each topic with the QoS its recorded
publishers offered (``qos.playback_qos``). Optionally ``/clock`` is published from the bag's
time, and ``--loop`` starts again at the end. Any rosbag2-layout MCAP bag plays, whoever wrote it.
"""
from __future__ import annotations

import itertools
import queue
import sys
import threading
import time
from pathlib import Path

from contour_net.stop_signals import signals_set
from contour_net.bag.msgdefs import UnknownMessageType, message_class
from contour_net.bag.qos import parse_profiles, playback_qos
from contour_net.bag.format import BagError
from contour_net.bag.reader import bag_contents, iter_log_time_order


# A sleeping process wakes up to about a millisecond late on a busy machine, so the player
# sleeps until SPIN_NS before each message and spins the rest (docs/BAGS.md).
SPIN_NS = 2_000_000

# A publisher sees a subscriber when its side of discovery is done; the subscriber drops what
# arrives before its own side is (volatile: nothing from before it matched), which lags behind
# (docs/BENCHMARKS.md, "measured facts"), so after the subscribers appear the player waits this long more.
DISCOVERY_SETTLE_S = 0.5
# The default wait for subscribers. A participant that already runs is found when it announces
# itself, and FastDDS's default announcement period is 3 s; the bound covers one period and load.
DISCOVERY_WAIT_S = 5.0

# The last messages may still be on their way (or due a resend) when playing ends; a player that
# exited at once lost the last of 400 in about half the runs here. It waits for the reliable
# subscribers' acknowledgements first, this long at most (rosbag2's --wait-for-all-acked).
ACK_TIMEOUT_S = 2.0


class _ReadAhead:
    """A bag's messages read by a background thread, at most ``depth`` ahead of the player.

    Unpacking a chunk is Python work of milliseconds; done in line it would delay the publish
    that needed it. The thread keeps the next messages ready while the player waits for their
    time, and memory stays at ``depth`` messages however long the bag is.
    """

    _END = object()

    def __init__(self, messages, depth: int = 20_000):
        self._queue = queue.Queue(maxsize=depth)
        self._closed = threading.Event()
        self._error = None
        self._thread = threading.Thread(target=self._fill, args=(messages,), name='bag-read-ahead', daemon=True)
        self._thread.start()

    def _put(self, item) -> bool:
        while not self._closed.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return True
            except queue.Full:
                pass
        return False

    def _fill(self, messages):
        try:
            for message in messages:
                if not self._put(message):
                    return
        except Exception as exc:                  # handed to the player, which raises it
            self._error = exc
        finally:
            messages.close()                      # closes the bag's files if the player stopped early
        self._put(self._END)

    def __iter__(self):
        while True:
            item = self._queue.get()
            if item is self._END:
                if self._error is not None:
                    raise self._error
                return
            yield item

    def close(self):
        self._closed.set()
        self._thread.join()


def play(path, rate: float = 1.0, loop: bool = False, start_offset: float = 0.0, topics=None, remap=None,
         clock_hz: float | None = None, delay: float = 0.0, stop: threading.Event | None = None,
         domain_id: int | None = None, on_publish=None, wait_for_subscribers: float = DISCOVERY_WAIT_S,
         ack_timeout: float = ACK_TIMEOUT_S, report=None) -> dict:
    """Play until the end (or forever with ``loop``, until SIGINT/SIGTERM or ``stop``).

    on_publish(topic, data, planned_ns, actual_ns): called after each publish (for timing tests).
    wait_for_subscribers: wait up to this long for every topic to have a subscriber first
    (0: start at once, as ros2 bag play does); ``report(line)`` is told what it waited for.
    ack_timeout: at the end, wait up to this long (0: no limit) until the subscribers of the
    reliable topics acknowledged everything, so the last messages are not lost with the player.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.duration import Duration
    from rosgraph_msgs.msg import Clock

    if not rate > 0:
        raise BagError(f'rate must be > 0, got {rate}')
    remap = dict(remap or {})
    topics = set(topics) if topics else None
    contents = bag_contents(path, topics)               # types and QoS from the summaries
    start_ns = contents.start + int(start_offset * 1e9)
    stop = stop or threading.Event()
    with signals_set(stop):
        context = Context()
        rclpy.init(context=context, args=[], domain_id=domain_id, signal_handler_options=rclpy.SignalHandlerOptions.NO)
        node = rclpy.create_node('contour_net_player', context=context, start_parameter_services=False)
        publishers = {}
        switch_interval = sys.getswitchinterval()
        try:
            for name, topic in sorted(contents.topics.items()):
                try:
                    msg_class = message_class(topic.type)
                except UnknownMessageType as exc:
                    raise BagError(f'{path}: topic {name} has unknown message type {topic.type!r} ({exc})') from None
                publishers[name] = node.create_publisher(
                    msg_class, remap.get(name, name), playback_qos(parse_profiles(topic.offered_qos_profiles)))
            clock_pub = node.create_publisher(Clock, '/clock', 10) if clock_hz else None
            if wait_for_subscribers > 0:
                line = _wait_for_subscribers(publishers, wait_for_subscribers, stop)
                if report is not None:
                    report(line)
            if delay > 0:
                stop.wait(delay)
            sent = loops = 0
            sys.setswitchinterval(1e-4)                 # the read-ahead thread yields the GIL within 0.1 ms
            while not stop.is_set():
                reader = _ReadAhead(iter_log_time_order(path, topics, start_ns))
                try:
                    messages = iter(reader)
                    first = next(messages, None)            # files opened and a chunk unpacked before t0
                    if first is not None:
                        sent += _publish_on_time(itertools.chain([first], messages), publishers, start_ns, rate,
                                                 clock_pub, clock_hz, stop, on_publish)
                finally:
                    reader.close()
                loops += 1
                if not loop:
                    break
            for publisher in publishers.values():
                publisher.wait_for_all_acked(Duration(seconds=-1 if ack_timeout == 0 else ack_timeout))
        finally:
            sys.setswitchinterval(switch_interval)
            node.destroy_node()
            rclpy.try_shutdown(context=context)
    return {'messages': sent, 'loops': loops, 'topics': sorted(publishers)}


def _publish_on_time(messages, publishers, start_ns, rate, clock_pub, clock_hz, stop, on_publish) -> int:
    """Publish each message at its recorded offset from now (divided by rate); returns how many went out."""
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    sent = 0
    t0 = time.perf_counter_ns()
    next_clock = 0.0
    for message in messages:
        planned = t0 + int((message.log_time - start_ns) / rate)
        while True:
            now = time.perf_counter_ns()
            if clock_pub is not None and now >= next_clock:
                bag_now = start_ns + int((now - t0) * rate)
                clock_pub.publish(Clock(clock=Time(sec=bag_now // 10**9, nanosec=bag_now % 10**9)))
                next_clock = now + 1e9 / clock_hz
            wait = planned - now
            if wait <= 0 or stop.is_set():
                break
            if wait > SPIN_NS:                    # sleep most of the wait, spin the last SPIN_NS
                cap = 1e9 / clock_hz if clock_hz else 5e7
                time.sleep(min(wait - SPIN_NS, cap) / 1e9)
        if stop.is_set():
            break
        publishers[message.topic].publish(message.data)
        sent += 1
        if on_publish is not None:
            on_publish(message.topic, message.data, planned, time.perf_counter_ns())
    return sent


def _wait_for_subscribers(publishers: dict, timeout: float, stop) -> str:
    """Until every topic has a matched subscriber (then DISCOVERY_SETTLE_S more: the subscriber's
    side of matching can finish later than ours), or ``timeout``; returns what it waited for."""
    started = time.monotonic()
    deadline = started + timeout
    while not stop.is_set() and time.monotonic() < deadline and any(
            p.get_subscription_count() == 0 for p in publishers.values()):
        time.sleep(0.01)
    waited = time.monotonic() - started
    missing = sorted(name for name, p in publishers.items() if p.get_subscription_count() == 0)
    if stop.is_set():
        return f'discovery: stopped after {waited:.1f} s'
    stop.wait(DISCOVERY_SETTLE_S)
    if not missing:
        return (f'discovery: every played topic ({len(publishers)}) has a subscriber after {waited:.1f} s '
                f'(+{DISCOVERY_SETTLE_S:g} s to settle)')
    shown = ', '.join(missing[:3]) + (f' and {len(missing) - 3} more' if len(missing) > 3 else '')
    return (f'discovery: waited {waited:.1f} s; no subscriber on {shown} ({len(missing)} of {len(publishers)} '
            f'topics); playing (--wait-for-subscribers 0 starts at once)')


def main_play(args) -> int:
    remap = {}
    for item in args.remap or ():
        if ':=' not in item:
            print(f'contour-net bag play: --remap takes FROM:=TO, got {item!r}', file=sys.stderr)
            return 2
        source, target = item.split(':=', 1)
        remap[source] = target
    try:
        summary = play(Path(args.path), args.rate, args.loop, args.start_offset, args.topics, remap,
                       args.clock, args.delay, wait_for_subscribers=args.wait_for_subscribers,
                       ack_timeout=args.wait_for_all_acked / 1000, report=lambda line: print(line, flush=True))
    except BagError as exc:
        print(f'contour-net bag play: {exc}', file=sys.stderr)
        return 2
    print(f'played {summary["messages"]} messages on {len(summary["topics"])} topics', flush=True)
    return 0

