"""``contour-net bag play``: publish a bag's messages with their recorded timing, like ``ros2 bag play``.

Messages go out in log-time order at their recorded offsets (divided by ``rate``), as the
recorded bytes (raw publish: no deserialisation), each topic with the QoS its recorded
publishers offered (``qos.playback_qos``). Optionally ``/clock`` is published from the bag's
time, and ``--loop`` starts again at the end. Any rosbag2-layout MCAP bag plays, whoever wrote it.
"""
from __future__ import annotations

import signal
import sys
import threading
import time
from pathlib import Path

from .msgdefs import UnknownMessageType, message_class
from .qos import parse_profiles, playback_qos
from .storage import BagError, bag_files, read_file


# A sleeping process wakes up to about a millisecond late on a busy machine, so the player
# sleeps until SPIN_NS before each message and spins the rest (docs/BAGS.md).
SPIN_NS = 2_000_000


def _ordered(path, topics):
    """The bag's messages in log-time order (files are merged; each is mostly in order already)."""
    messages = [m for file in bag_files(path) for m in read_file(file, topics)]
    messages.sort(key=lambda m: m.log_time)
    return messages


def play(path, rate: float = 1.0, loop: bool = False, start_offset: float = 0.0, topics=None, remap=None,
         clock_hz: float | None = None, delay: float = 0.0, stop: threading.Event | None = None,
         domain_id: int | None = None, on_publish=None, wait_for_subscribers: float = 0.0) -> dict:
    """Play until the end (or forever with ``loop``, until SIGINT/SIGTERM or ``stop``).

    on_publish(topic, data, planned_ns, actual_ns): called after each publish (for timing tests).
    wait_for_subscribers: wait up to this long for every topic to have a subscriber first.
    """
    import rclpy
    from rclpy.context import Context
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    if not rate > 0:
        raise BagError(f'rate must be > 0, got {rate}')
    remap = dict(remap or {})
    messages = _ordered(path, set(topics) if topics else None)
    if not messages:
        raise BagError(f'{path}: no messages to play' + (f' on {", ".join(topics)}' if topics else ''))
    first = messages[0].log_time
    start_ns = first + int(start_offset * 1e9)
    messages = [m for m in messages if m.log_time >= start_ns]
    stop = stop or threading.Event()
    previous = {}
    if threading.current_thread() is threading.main_thread():
        previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    context = Context()
    rclpy.init(context=context, args=[], domain_id=domain_id, signal_handler_options=rclpy.SignalHandlerOptions.NO)
    node = rclpy.create_node('contour_net_player', context=context, start_parameter_services=False)
    publishers = {}
    try:
        for message in messages:
            if message.topic not in publishers:
                try:
                    msg_class = message_class(message.type)
                except UnknownMessageType as exc:
                    raise BagError(f'{path}: topic {message.topic} has unknown message type {message.type!r} '
                                   f'({exc})') from None
                publishers[message.topic] = node.create_publisher(
                    msg_class, remap.get(message.topic, message.topic), playback_qos(parse_profiles(message.qos)))
        clock_pub = node.create_publisher(Clock, '/clock', 10) if clock_hz else None
        deadline = time.monotonic() + wait_for_subscribers
        while time.monotonic() < deadline and any(p.get_subscription_count() == 0 for p in publishers.values()):
            time.sleep(0.01)
        if delay > 0:
            stop.wait(delay)
        sent = loops = 0
        while not stop.is_set():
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
                    if wait > SPIN_NS:            # sleep most of the wait, spin the last SPIN_NS
                        cap = 1e9 / clock_hz if clock_hz else 5e7
                        time.sleep(min(wait - SPIN_NS, cap) / 1e9)
                if stop.is_set():
                    break
                publishers[message.topic].publish(message.data)
                sent += 1
                if on_publish is not None:
                    on_publish(message.topic, message.data, planned, time.perf_counter_ns())
            loops += 1
            if not loop:
                break
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return {'messages': sent, 'loops': loops, 'topics': sorted(publishers)}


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
                       args.clock, args.delay, wait_for_subscribers=args.wait_for_subscribers)
    except BagError as exc:
        print(f'contour-net bag play: {exc}', file=sys.stderr)
        return 2
    print(f'played {summary["messages"]} messages on {len(summary["topics"])} topics', flush=True)
    return 0

