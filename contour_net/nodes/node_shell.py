"""What every node shell shares: QoS, parameter declaration from ParamSpecs, and ``main``.

Parameters: each ``ParamSpec`` becomes a declared parameter with a ``ParameterDescriptor``
(description, unit, range), so a params file or ``-p`` override out of range is refused at
start, and an ``on_set_parameters`` callback refuses bad values at run time with the
ParamSpec's reason. Open lower bounds (gamma > 0) are checked by the spec, since ROS ranges
are closed.
"""
from __future__ import annotations

import faulthandler
import json
import math
import os
import secrets
import sys
import threading
import time

import numpy as np
import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Range

from contour_net.model.params import ParameterError, ParamsFileError
from contour_net.nodes.identity import own_system, tag_system
from contour_net.stop_signals import StopSignals

# The control loop: every contact and command matters (lock-step counts them), so reliable. The
# depth is the writer's history too: a reliable KEEP_LAST writer overwrites what a slow reader
# (a recorder starved of CPU beside a lock-step run at ~1000 steps/s) has not acknowledged, so
# it holds a second of that.
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
# Observers (the demo, recorders): a deep reader cache, so a subscriber whose callbacks fall
# behind a lock-step run loses nothing (DDS acknowledges into the cache, not the callback).
OBSERVER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100000, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
# Results: the last label stays available to late subscribers.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# High-rate sensor streams (a tip accelerometer at 1 kHz): the sensor QoS of ROS, a lost sample is no harm.
IMU_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                     durability=DurabilityPolicy.VOLATILE)
# /clock, as ros2 bag play and gazebo publish it.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)

_TYPES = {float: ParameterType.PARAMETER_DOUBLE, bool: ParameterType.PARAMETER_BOOL,
          int: ParameterType.PARAMETER_INTEGER, str: ParameterType.PARAMETER_STRING,
          list: ParameterType.PARAMETER_STRING_ARRAY}
_ARRAY_TYPES = {str: ParameterType.PARAMETER_STRING_ARRAY, int: ParameterType.PARAMETER_INTEGER_ARRAY,
                float: ParameterType.PARAMETER_DOUBLE_ARRAY}


def descriptor_for(spec) -> ParameterDescriptor:
    text = spec.description + (f' [{spec.unit}]' if spec.unit else '')
    if spec.choices:
        text += f'; one of: {", ".join(spec.choices)}'
    kind = _ARRAY_TYPES[spec.element] if spec.kind is list else _TYPES[spec.kind]
    descriptor = ParameterDescriptor(name=spec.name, type=kind, description=text, read_only=not spec.runtime)
    if spec.kind is float and spec.low is not None and spec.high is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                              to_value=float(spec.high), step=0.0)]
    elif spec.kind is int and spec.low is not None and spec.high is not None:
        descriptor.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=0)]
    return descriptor


def _from_ros(spec, value):
    """ROS cannot type an empty list: `-p topics:=[]` or `topics: []` arrives as 'not set' (None)."""
    if spec.kind is list:
        return [] if value is None else list(value)       # numeric arrays arrive as array.array
    return value


def declare(node, specs, defaults: dict) -> dict:
    """Declare every spec with its default; return the checked values (raise ParameterError)."""
    values = {}
    for spec in specs:
        try:
            parameter = node.declare_parameter(spec.name, defaults[spec.name], descriptor_for(spec))
        except Exception as exc:       # rclpy's InvalidParameterValue/TypeException: keep its reason
            raise ParameterError(spec.name, str(exc)) from None
        values[spec.name] = spec.check(_from_ros(spec, parameter.value))
    return values


def refuse_or_accept(specs_by_name: dict, check_all=None):
    """An on-set-parameters callback: each value checked by its spec, then ``check_all(changes)``."""
    def callback(parameters):
        changes = {}
        for parameter in parameters:
            spec = specs_by_name.get(parameter.name)
            if spec is None:
                continue
            try:
                changes[parameter.name] = spec.check(_from_ros(spec, parameter.value))
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        if check_all is not None and changes:
            try:
                check_all(changes)
            except (ParameterError, ValueError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)
    return callback


def say_on_exit(node, text: str, name: str | None = None) -> None:
    """A last line on stderr, shaped like a log line, written straight to the stream: the node may
    be stopping because its supervisor died, and then nobody reads the pipe (the node must still
    be destroyed, so a write error is ignored)."""
    try:
        name = name or node.get_fully_qualified_name().lstrip('/')     # left/cpg_node: which of a head's
        print(f'[INFO] [{name}]: {text}', file=sys.stderr, flush=True)
    except OSError:
        pass     # nobody reads the pipe (a supervisor killed): the node must still be destroyed
    node._said_goodbye_at = time.monotonic()       # its own cleanup is done: run() may bound rclpy's


# How long a node that is stopping waits for its readers to have every message it sent.
FLUSH_S = 2.0


def flush_publishers(node, timeout_s: float = FLUSH_S) -> list:
    """Wait (bounded) until every matched reader acknowledged each of the node's reliable
    publishers: a DDS writer destroyed with samples in its history loses them, so a recorder
    stopped with the system would miss the last frames. Returns the topics not acknowledged."""
    from rclpy.duration import Duration
    deadline = time.monotonic() + timeout_s
    late = []
    for publisher in node.publishers:
        if publisher.qos_profile.reliability != ReliabilityPolicy.RELIABLE or publisher.get_subscription_count() == 0:
            continue
        left = max(0.0, deadline - time.monotonic())
        if not publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
            late.append(publisher.topic_name)
    return late


def joint_values(msg, joint_names, *fields):
    """The named fields of a JointState (e.g. 'position', 'effort') as arrays in ``joint_names``
    order, whatever the message's own order; None when a joint or a value is missing or not finite."""
    names = list(msg.name)
    try:
        index = [names.index(name) for name in joint_names]
        values = [np.array([getattr(msg, field)[i] for i in index], float) for field in fields]
    except (ValueError, IndexError):
        return None
    return values if all(np.all(np.isfinite(v)) for v in values) else None


def stamp_to_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> TimeMsg:
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def cdr_stamp_ns(raw: bytes) -> int | None:
    """The header stamp of a serialised message that starts with a std_msgs/Header, read from its
    CDR bytes (encapsulation, then int32 sec and uint32 nanosec): a stamp for 2 µs where a full
    deserialisation of a JointState costs 11 µs. None for bytes too short to hold one."""
    if len(raw) < 12:
        return None
    order = 'little' if raw[1] & 1 else 'big'
    return (int.from_bytes(raw[4:8], order, signed=True) * 1_000_000_000 + int.from_bytes(raw[8:12], order))


def cdr_frame_id(raw: bytes) -> str:
    """The header's frame_id of such a message, from its CDR bytes (after the stamp, a uint32
    length counting the string's closing NUL, then the string): '' where the bytes cannot hold it."""
    if len(raw) < 16:
        return ''
    length = int.from_bytes(raw[12:16], 'little' if raw[1] & 1 else 'big')
    if length < 1 or 16 + length > len(raw):
        return ''
    return raw[16:16 + length - 1].decode('utf-8', 'replace')


# -- the contact signal ----------------------------------------------------------------------------
# antenna/contact is a sensor_msgs/Range read as a fixed-distance ranger, the convention Range.msg
# gives a binary detector: -inf "detected within the fixed distance" (touching), +inf "nothing
# detected". Unlike std_msgs/Bool it has a header: the frame's stamp and the sender's instance tag.

def contact_message(touching: bool, stamp: TimeMsg | None = None, tag: str = '') -> Range:
    msg = Range(radiation_type=Range.INFRARED, field_of_view=0.0, min_range=0.0, max_range=0.0,
                range=-math.inf if touching else math.inf)
    msg.header.stamp, msg.header.frame_id = stamp if stamp is not None else TimeMsg(), tag
    return msg


def is_touching(msg: Range) -> bool:
    """Touching unless the ranger says nothing is detected (+inf); NaN, which says nothing, is not."""
    return bool(msg.range < math.inf)


# -- who a message is from -------------------------------------------------------------------------
# rclpy hands a subscriber no publisher identity (its message info has none, and the EventsExecutor
# takes no message info at all), so the nodes whose messages must come from one source put their
# instance tag in the header's frame_id: msg_docs/README.md, "Lock-step".

def instance_tag(node) -> str:
    """This node instance's tag: its full name, then '#' and what tells this process's instance
    apart from a respawned or stray one of the same name, then '@' and its system's token when a
    supervisor started it (contour_net.nodes.identity)."""
    system = own_system()
    return f'{node.get_fully_qualified_name()}#{os.getpid()}.{secrets.token_hex(2)}' + (f'@{system}' if system else '')


def tag_node(tag: str) -> str:
    """The node name part of an instance tag ('' for an untagged message)."""
    return tag.partition('#')[0]


def is_named(tag: str, name: str) -> bool:
    """Whether the tag's node is ``name`` (a full name, or a plain one in any namespace; '' is any)."""
    if not name:
        return True
    node = tag_node(tag)
    return node == name if name.startswith('/') else node.rsplit('/', 1)[-1] == name


class OneSource:
    """Takes a stream from one publisher instance: the first whose message is taken binds it (only
    a node called ``name`` may, when one is given; in a supervised system only a node of that
    system, whoever was on the topic first); a message from any other is refused and counted. A
    new instance of the *same node name* (a respawned node) takes over once the bound one has
    been silent for ``takeover_s`` while it speaks; a stray of the same name beside a live
    source never does, since the live one speaks."""

    def __init__(self, what: str, name: str = '', takeover_s: float = 2.0, system: str | None = None):
        self.what, self.name, self.takeover_s = what, name, takeover_s
        self.system = own_system() if system is None else system
        self.bound = None
        self.bound_heard_s = 0.0
        self.refused = {}                  # tag -> messages refused from it

    def accepts(self, tag: str, now_s: float | None = None) -> tuple[bool, str | None]:
        """(take it?, a line to log or None)."""
        now_s = time.monotonic() if now_s is None else now_s
        if tag == self.bound:
            self.bound_heard_s = now_s
            return True, None
        if self.system and tag_system(tag) != self.system:
            return False, self._refuse(tag, f'not of this system ({self.system})')
        if self.bound is None and is_named(tag, self.name):
            self.bound, self.bound_heard_s = tag, now_s
            return True, None
        line = self.take_over(tag, now_s)
        if line:
            return True, line
        return False, self._refuse(tag, f'a second source beside {self.bound or "an untagged publisher"}'
                                   if self.bound is not None else f'not {self.name}')

    def _refuse(self, tag: str, why: str) -> str | None:
        """Count the refusal; the line to log for a sender's first."""
        first = tag not in self.refused
        self.refused[tag] = self.refused.get(tag, 0) + 1
        return f'{self.what}: refused a message from {tag or "an untagged publisher"}, {why}' if first else None

    def take_over(self, tag: str, now_s: float | None = None) -> str | None:
        """Bind ``tag`` if it is a new instance of the bound node's name and the bound one has been
        silent for ``takeover_s`` (a respawned node); the line to log, or None (nothing counted)."""
        now_s = time.monotonic() if now_s is None else now_s
        if self.bound is None or tag_node(tag) != tag_node(self.bound) or now_s - self.bound_heard_s <= self.takeover_s:
            return None
        old, self.bound, self.bound_heard_s = self.bound, tag, now_s
        return (f'{self.what}: now from {tag or "an untagged publisher"} ({old or "untagged"} silent for more than '
                f'{self.takeover_s:g} s: a respawned node)')

    @property
    def refused_count(self) -> int:
        return sum(self.refused.values())

    def summary(self) -> str:
        if not self.refused:
            return ''
        who = ', '.join(f'{n} from {tag or "untagged"}' for tag, n in self.refused.items())
        return f'refused {self.refused_count} {self.what} from other sources ({who})'


class ReadingSources:
    """The readings a node consumes, each topic from one sender instance (a ``OneSource`` a topic,
    bound by its first message's tag): what keeps a stray publisher of another system, on our
    topics, out of the control loop and the scan. Refusals are logged once per sender and counted."""

    def __init__(self, node):
        self.node = node
        self.sources: dict[str, OneSource] = {}

    def take(self, topic: str, tag: str) -> bool:
        source = self.sources.get(topic)
        if source is None:
            source = self.sources[topic] = OneSource(f'{topic} messages')
        taken, line = source.accepts(tag)
        if line:
            self.node.get_logger().warning(line)
        return taken

    def summary(self) -> str:
        """'' when nothing was refused, else '; refused ...' for each topic that refused some."""
        return ''.join(f'; {source.summary()}' for source in self.sources.values() if source.refused)


# -- readiness -------------------------------------------------------------------------------------

def split_wait_entry(entry: str) -> tuple[str, str]:
    """'topic' or 'topic@node' (a ROS name holds no '@'; a ':' there would break rcl's params-file
    parser): the topic and the node awaited ('' for any)."""
    topic, _, node = entry.partition('@')
    return topic, node


def listeners_ready(node, publisher, wanted_node: str) -> bool:
    """Whether ``publisher``'s messages reach the listener that matters: any subscriber when
    ``wanted_node`` is '', else that node (plain or full name) must subscribe the topic and every
    subscriber the graph lists must be matched, so the count is not met by a recorder alone."""
    matched = publisher.get_subscription_count()
    if not wanted_node:
        return matched > 0
    listeners = node.get_subscriptions_info_by_topic(publisher.topic_name)
    names = {n for info in listeners
             for n in (info.node_name, (info.node_namespace.rstrip('/') + '/' + info.node_name))}
    return (wanted_node in names or '/' + wanted_node.lstrip('/') in names) and matched >= len(listeners)


def waiting_for(node, waits) -> list:
    """The entries of ``waits`` ((entry, publisher, wanted node) triples) not yet ready."""
    return [entry for entry, publisher, wanted in waits if not listeners_ready(node, publisher, wanted)]


EXECUTOR_VARIABLE = 'CONTOUR_NET_EXECUTOR'
# How often a spinning node process looks at its stop flag, at the longest.
STOP_POLL_S = 0.1
# From the end of spinning, the longest a node may take to clean up (destroy_node, which flushes its
# publishers for up to FLUSH_S, and rclpy's shutdown). Past it the process prints every thread's
# stack and exits 1: a DDS teardown that never returns (seen once in a shared-domain test, after
# the node's last line) is reported, not left hanging. A cleanup that ends cancels it.
STOP_DEADLINE_S = 15.0
# After a node's own cleanup (its last line, ``say_on_exit``), the longest rclpy's part of the
# teardown (the node's DDS entities, the context) may take before the process exits without it:
# once, under load, it never returned, and the supervisor killed a driver whose torque was already
# off. Its own cleanup plus this stays inside the supervisor's 5 s SIGINT timeout.
RCLPY_TEARDOWN_S = 2.0


def node_executor_class():
    """The executor a node process spins: rclpy's EventsExecutor where this rclpy has it.

    Across processes it runs the lock-step loop about twice as fast as SingleThreadedExecutor
    (docs/BENCHMARKS.md). ``CONTOUR_NET_EXECUTOR=single_threaded`` in the environment picks
    the SingleThreadedExecutor instead (the baseline of bench/bench_lockstep.py, and a way out
    should the experimental executor misbehave somewhere); an rclpy without it gets that too.
    """
    from rclpy.executors import SingleThreadedExecutor
    choice = os.environ.get(EXECUTOR_VARIABLE, 'events')
    if choice not in ('events', 'single_threaded'):
        raise ValueError(f'{EXECUTOR_VARIABLE} must be events or single_threaded, got {choice!r}')
    if choice == 'single_threaded':
        return SingleThreadedExecutor
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor
    return EventsExecutor


CALLBACK_TIMES_ENV = 'CONTOUR_NET_CALLBACK_TIMES'


class CallbackTimes:
    """Calls and seconds spent in each of a node's subscription and timer callbacks, written as
    JSON to ``<prefix>.<node name>`` when the node ends; on only where ``CONTOUR_NET_CALLBACK_TIMES``
    names the prefix (bench/profile_lockstep.py: how much of a lock-step step is our code)."""

    def __init__(self, node, prefix: str):
        self.path = f'{prefix}.{node.get_name()}'
        self.totals: dict[str, list] = {}
        for entity in [*node.subscriptions, *node.timers]:
            entity.callback = self._timed(entity.callback)

    def _timed(self, callback):
        name = getattr(callback, '__name__', type(callback).__name__)
        total = self.totals.setdefault(name, [0, 0.0])

        def timed(*args):
            t0 = time.perf_counter()
            try:
                return callback(*args)
            finally:
                total[0] += 1
                total[1] += time.perf_counter() - t0
        return timed

    def write(self) -> None:
        with open(self.path, 'w') as f:
            json.dump(self.totals, f)


def run(node_class, args=None, executor_class=None) -> int:
    """The node process's main: init, build the node (a refused parameter or unusable file
    exits 2 with its reason), spin until SIGINT/SIGTERM, clean up, exit 0.

    Signals only set a flag (``StopSignals``); everything else happens in this thread, in
    order. rclpy's own handlers stay out (``SignalHandlerOptions.NO``): they shut the context
    down from rclpy's signal thread while this thread may be inside the executor, and the
    EventsExecutor then failed inside a callback ("Unable to convert call argument",
    issue 11). ``spin_once`` returns at least every ``STOP_POLL_S``, so a stop is acted on
    within that, whatever the executor is waiting for. A stop that lands during construction
    is acted on when the node is built.

    A node ends itself by setting ``exit_code`` (a driver that lost its hardware: 1); a node
    class lists the errors that mean "cannot start here" in ``START_REFUSALS`` (exit 2 too).
    """
    return run_nodes([NodeBuilder(node_class.NODE_NAME, node_class, getattr(node_class, 'START_REFUSALS', ()))],
                     args, executor_class)


class NodeBuilder:
    """How to build one node of a process: ``name`` (for messages), ``build()`` -> Node, the errors
    that mean "cannot start here" (besides bad parameters and unusable files), and whether it runs
    beside the executor (``runs_beside``: the node's ``run_beside(done)`` in a thread of its own, as
    the recorder takes what arrived in batches rather than a callback a message)."""

    def __init__(self, name: str, build, refusals=(), runs_beside: bool = False):
        self.name, self.build, self.refusals = name, build, tuple(refusals)
        self.runs_beside = runs_beside


class NodeFault(RuntimeError):
    """A callback of one of a process's nodes raised: ``node`` names it (composition: the
    supervisor says which node of a group took the group down)."""

    def __init__(self, node: str, error: BaseException):
        super().__init__(f'{node} raised {type(error).__name__}: {error}')
        self.node, self.error = node, error


def faulting_node(error: BaseException, nodes) -> str | None:
    """The name of the node whose method (or closure in one) raised ``error``: the deepest frame
    of its traceback whose ``self`` is one of ``nodes``."""
    import traceback
    found = None
    for frame, _ in traceback.walk_tb(error.__traceback__):
        owner = frame.f_locals.get('self')
        if any(owner is node for node in nodes):
            found = owner.get_fully_qualified_name()
    return found


def run_nodes(builders, args=None, executor_class=None, on_fault=None) -> int:
    """Build the nodes in order and spin them on one executor (``run``'s rules, for one node or
    a composed group): a refusal of any exits 2 naming it, a node that sets ``exit_code`` ends
    the process with it, and a callback that raises is reported with its node's name
    (``on_fault(name, error)``, then raised again as ``NodeFault``); the nodes are destroyed in
    the reverse order of their building, so the first built (a recorder) hears the others' last
    messages."""
    nodes = []
    with StopSignals() as stop:
        if stop.requested:                  # held during start-up and imports: never started
            return 0
        rclpy.init(args=args, signal_handler_options=rclpy.SignalHandlerOptions.NO)
        try:
            try:
                executor_class = executor_class or node_executor_class()
            except ValueError as exc:
                print(f'[{builders[0].name}] refused to start: {exc}', file=sys.stderr, flush=True)
                return 2
            for builder in builders:
                try:
                    nodes.append(builder.build())
                except (ParameterError, ParamsFileError, ValueError, OSError, *builder.refusals) as exc:
                    print(f'[{builder.name}] refused to start: {exc}', file=sys.stderr, flush=True)
                    _tear_down(nodes[::-1], [])
                    return 2
                if stop.requested:
                    break
            timings = ([CallbackTimes(node, os.environ[CALLBACK_TIMES_ENV]) for node in nodes]
                       if os.environ.get(CALLBACK_TIMES_ENV) else [])
            executor = executor_class(context=nodes[0].context)
            apart = [node for node, builder in zip(nodes, builders) if builder.runs_beside]
            for node in nodes:
                if node not in apart:
                    executor.add_node(node)
            faults = []

            def caught(exc) -> bool:
                name = faulting_node(exc, nodes)
                if name is None:
                    return False
                faults.append(NodeFault(name, exc))
                if on_fault is not None:
                    on_fault(name, exc)
                return True

            side = _Beside(apart, stop, caught)
            try:
                while not stop.requested and not faults and nodes[0].context.ok() and _exit_code(nodes) is None:
                    executor.spin_once(timeout_sec=STOP_POLL_S)
            except ExternalShutdownException:
                pass                        # the context was shut down from inside (a node's own stop)
            except Exception as exc:
                if not caught(exc):
                    raise
            finally:
                faulthandler.dump_traceback_later(STOP_DEADLINE_S, exit=True)   # C-level: fires in a hung teardown
                side.stop()
                executor.shutdown()
                _tear_down(nodes[::-1], timings)
            if faults:
                raise faults[0] from faults[0].error
        finally:
            rclpy.try_shutdown()
            faulthandler.cancel_dump_traceback_later()     # cleaned up: a caller in-process goes on
    return _exit_code(nodes) or 0


class _Beside:
    """The nodes that run beside the executor (NodeBuilder's ``runs_beside``), each its
    ``run_beside(done)`` in a thread of its own until the process stops; what raises there is ``caught``."""

    def __init__(self, nodes, stop, caught):
        self._done = threading.Event()
        self._threads = []
        for node in nodes:
            thread = threading.Thread(target=self._run, args=(node, caught), name=f'beside {node.get_name()}',
                                      daemon=True)
            thread.start()
            self._threads.append(thread)

    def _run(self, node, caught) -> None:
        try:
            node.run_beside(self._done)
        except Exception as exc:
            if not caught(exc):
                raise

    def stop(self) -> None:
        self._done.set()
        for thread in self._threads:
            thread.join(timeout=5.0)


def _exit_code(nodes):
    """The first exit code a node set for itself, or None."""
    return next((node.exit_code for node in nodes if getattr(node, 'exit_code', None) is not None), None)


def _tear_down(nodes, timings) -> None:
    """``destroy_node`` of each node in order (its own cleanup, then rclpy's) and rclpy's shutdown,
    in a thread this one waits on. Once every node with a cleanup of its own has said its last line,
    rclpy's part gets RCLPY_TEARDOWN_S; past that the process exits with the nodes' code and says
    so, for everything they own is finished (a DDS teardown that never returns is no reason to be
    killed). Before the last line nothing is cut short: a hang there is STOP_DEADLINE_S's."""
    failed = []

    def tear_down():
        try:
            for node in nodes:
                node.destroy_node()
            for timing in timings:
                timing.write()
            rclpy.try_shutdown()
        except BaseException as exc:           # raised again in the main thread, as it was raised there
            failed.append(exc)

    if not nodes:
        return
    names = ', '.join(node.get_name() for node in nodes)
    worker = threading.Thread(target=tear_down, name='teardown', daemon=True)
    worker.start()
    own_cleanup = [node for node in nodes if type(node).destroy_node is not Node.destroy_node]
    started = time.monotonic()
    while worker.is_alive():
        worker.join(STOP_POLL_S)
        said = [getattr(node, '_said_goodbye_at', None) for node in own_cleanup]
        last = started if not said else (None if None in said else max(said))
        if worker.is_alive() and last is not None and time.monotonic() - last > RCLPY_TEARDOWN_S:
            print(f'[WARN] [{names}]: rclpy\'s teardown has not returned {RCLPY_TEARDOWN_S:g} s after the '
                  f'nodes\' own cleanup; exiting without it', file=sys.stderr, flush=True)
            sys.stdout.flush()
            os._exit(_exit_code(nodes) or 0)
    if failed:
        raise failed[0]


# -- composition -----------------------------------------------------------------------------------
# A module that can run in a composed process (docs/SUPERVISOR.md, "Composition") names its node
# in ``COMPONENT``: a callable ``(arguments, **node_options) -> Node``, where ``arguments`` are the
# program's own command-line arguments and ``node_options`` what rclpy's Node takes (the context,
# the node's own ``--ros-args`` as ``cli_args``). contour_net.system.container builds them.

def component_of(node_class):
    """A node class as a component: it takes no program arguments, only its node options."""
    def build(arguments, **node_options):
        if arguments:
            raise ValueError(f'{node_class.NODE_NAME} takes no arguments before --ros-args, got {arguments}')
        return node_class(**node_options)
    build.refusals = tuple(getattr(node_class, 'START_REFUSALS', ()))
    return build
