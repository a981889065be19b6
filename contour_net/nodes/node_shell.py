"""What every node shell shares: QoS, parameter declaration from ParamSpecs, and ``main``.

Parameters: each ``ParamSpec`` becomes a declared parameter with a ``ParameterDescriptor``
(description, unit, range), so a params file or ``-p`` override out of range is refused at
start, and an ``on_set_parameters`` callback refuses bad values at run time with the
ParamSpec's reason. Open lower bounds (gamma > 0) are checked by the spec, since ROS ranges
are closed.
"""
from __future__ import annotations

import os
import sys

import numpy as np
import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..params import ParameterError, ParamsFileError
from ..stop_signals import StopSignals

# The control loop: every contact and command matters (lock-step counts them), so reliable.
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE,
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
    descriptor = ParameterDescriptor(name=spec.name, type=kind, description=text)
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


def refuse_fixed_changes(changes: dict, current: dict, runtime_names, what: str = '') -> None:
    """Settings outside ``runtime_names`` are fixed at start: a change to another value raises
    ParameterError naming the first (``what`` says why they are fixed)."""
    fixed = [name for name, value in changes.items() if name not in runtime_names and value != current[name]]
    if fixed:
        others = f'; only {", ".join(runtime_names)} change at run time' if runtime_names else ''
        raise ParameterError(fixed[0], f'{what}is fixed at start{others}')


def say_on_exit(node, text: str) -> None:
    """A last line on stderr, shaped like a log line, written straight to the stream: the node may
    be stopping because its supervisor died, and then nobody reads the pipe (the node must still
    be destroyed, so a write error is ignored)."""
    try:
        print(f'[INFO] [{node.get_name()}]: {text}', file=sys.stderr, flush=True)
    except OSError:
        pass     # nobody reads the pipe (a supervisor killed): the node must still be destroyed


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


EXECUTOR_VARIABLE = 'CONTOUR_NET_EXECUTOR'
# How often a spinning node process looks at its stop flag, at the longest.
STOP_POLL_S = 0.1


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
    with StopSignals() as stop:
        if stop.requested:                  # held during start-up and imports: never started
            return 0
        rclpy.init(args=args, signal_handler_options=rclpy.SignalHandlerOptions.NO)
        try:
            try:
                executor_class = executor_class or node_executor_class()
                node = node_class()
            except (ParameterError, ParamsFileError, ValueError, OSError,
                    *getattr(node_class, 'START_REFUSALS', ())) as exc:
                print(f'[{node_class.NODE_NAME}] refused to start: {exc}', file=sys.stderr, flush=True)
                return 2
            executor = executor_class(context=node.context)
            executor.add_node(node)
            try:
                while not stop.requested and node.context.ok() and getattr(node, 'exit_code', None) is None:
                    executor.spin_once(timeout_sec=STOP_POLL_S)
            except ExternalShutdownException:
                pass                        # the context was shut down from inside (a node's own stop)
            finally:
                executor.shutdown()
                node.destroy_node()
        finally:
            rclpy.try_shutdown()
    return getattr(node, 'exit_code', None) or 0
