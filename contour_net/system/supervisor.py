"""The supervisor: starts a system of nodes as processes and keeps it running (``contour-net up``).

What ``ros2 launch`` does for a list of nodes, with what its users miss:

- every child runs in a process group of its own, through ``contour_net.system.supervised_child``,
  so it gets SIGTERM when the supervisor dies, even by SIGKILL: no orphans;
- SIGINT or SIGTERM to the supervisor: SIGINT to every child, SIGTERM after
  ``sigint_timeout``, SIGKILL after ``sigterm_timeout``, and every child is reaped;
- a node counts as up when it appears in the ROS graph (a respawned one: as a new instance,
  by its /rosout publisher's GID, since a killed one lingers under its name); nodes listed in
  ``after`` start only then, and a node that is not up within ``ready_timeout`` stops the
  system with its name; one still starting when the system stops is not counted a failure;
- respawn with ``respawn_delay`` doubling after each exit, up to ``max_respawns``; the exit
  of a ``required`` node shuts the whole system down;
- each output line is printed with a ``[name]`` prefix and written to ``<log_dir>/<run>/<name>.log``;
- a bad system file is refused, naming the file and the line, before anything starts
  (contour_net.system.system_file reads and checks it).

The exit status is 0 when the system was stopped on request and every child ended cleanly,
1 when anything failed (a required node exited, a node did not come up, gave up respawning,
or had to be killed), 2 for a bad system file.
"""
from __future__ import annotations

import enum
import faulthandler
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from contour_net.system.ros_domain import VARIABLE as DOMAIN_VARIABLE
from contour_net.system.ros_domain import DomainLease, DomainTaken, SystemClaim, user_domain
from contour_net.nodes.identity import SYSTEM_VARIABLE, new_system_token
from contour_net.stop_signals import StopSignals, held_stop_signals
from contour_net.system.system_file import OWN_DOMAIN, NodeSpec, SystemFileError, SystemSpec, load_system, node_fqn

CHILD_ENVIRONMENT = {'PYTHONUNBUFFERED': '1', 'RCUTILS_LOGGING_BUFFERED_STREAM': '0',
                     'RCUTILS_COLORIZED_OUTPUT': '0'}


# -- running it -----------------------------------------------------------------------------------

class SystemDomain:
    """The ROS domain a system runs in, and why: the user's ROS_DOMAIN_ID first, then the system
    file's ``domain_id``, then (for the demo, or ``domain_id: own``) a domain of its own, leased for
    as long as the system runs (ros_domain.DomainLease); else the ROS default."""

    def __init__(self, system: SystemSpec, own_by_default: bool = False):
        self.lease = self.claim = None
        chosen = user_domain()
        if chosen is not None:
            self.domain_id, self.why = chosen, f'from {DOMAIN_VARIABLE}'
        elif isinstance(system.domain_id, int):
            self.domain_id, self.why = system.domain_id, f'from {system.path.name}'
        elif system.domain_id == OWN_DOMAIN or own_by_default:
            self.lease = DomainLease()
            self.domain_id, self.why = self.lease.domain_id, 'a domain of its own'
        else:
            self.domain_id, self.why = None, 'the ROS default'
        try:                 # atomic on this machine: of two systems started together, the second is refused
            self.claim = SystemClaim(self.domain_id or 0, system.name)
        except DomainTaken:
            self.close()
            raise

    @property
    def shared(self) -> bool:
        """Whether other systems may be on it (no lease keeps them off)."""
        return self.lease is None

    def describe(self) -> str:
        if self.domain_id is None:
            return f'ROS domain 0 ({self.why}; set {DOMAIN_VARIABLE} or domain_id to run apart)'
        return f'ROS domain {self.domain_id} ({self.why}; join with {DOMAIN_VARIABLE}={self.domain_id})'

    @property
    def looks_elsewhere(self) -> bool:
        """Whether to look for another system's nodes before starting: on a shared domain whose
        discovery reaches other machines (the claim covers this one; ROS_AUTOMATIC_DISCOVERY_RANGE
        LOCALHOST or OFF keeps discovery on it)."""
        return self.shared and os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').upper() not in ('LOCALHOST', 'OFF')

    def close(self) -> None:
        for held in (self.claim, self.lease):
            if held is not None:
                held.close()
        self.claim = self.lease = None


# How long a supervisor on a shared domain looks for another system's nodes before it starts its own:
# a participant already running may be found only when it next announces itself, every 3 s with
# FastDDS's defaults (docs/BENCHMARKS.md, measured facts). 1 s missed a running cpg_node under load.
DISCOVERY_S = 3.5


def nodes_already_running(graph, system: SystemSpec, within_s: float = DISCOVERY_S) -> list:
    """The system's node names another system already runs on this domain (seen within
    ``within_s``, the time discovery needs to show them); [] once that time has passed."""
    ours = {node.fqn for node in system.nodes}
    deadline = time.monotonic() + within_s
    while True:
        found = sorted(ours & graph.present())
        if found or time.monotonic() >= deadline:
            return found
        time.sleep(0.05)


class GraphWatcher:
    """Which nodes the ROS graph knows: a small rclpy node of the supervisor's own."""

    def __init__(self, domain_id: int | None = None):
        import rclpy
        from rclpy.context import Context
        self._rclpy = rclpy
        self.context = Context()
        # rclpy's own signal handlers stay out, as in every node (node_shell.run): on Ctrl-C its
        # signal thread would shut this context down while the supervisor's loop may be using it
        rclpy.init(context=self.context, args=[], domain_id=domain_id,
                   signal_handler_options=rclpy.SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f'contour_net_supervisor_{os.getpid()}', context=self.context,
                                      start_parameter_services=False)

    def present(self) -> set:
        return {node_fqn(ns, n) for n, ns in self.node.get_node_names_and_namespaces()}

    def instances(self, fqn: str) -> set:
        """The /rosout publisher GIDs of the nodes called ``fqn``: one per running instance.

        A node killed with SIGKILL stays in the graph under its name until its DDS lease runs
        out (seconds), so a respawned node's name proves nothing; its new GID does.
        """
        return {bytes(info.endpoint_gid) for info in self.node.get_publishers_info_by_topic('/rosout')
                if node_fqn(info.node_namespace, info.node_name) == fqn}

    def close(self) -> None:
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


class ChildState(enum.Enum):
    """Where a node is in its life under the supervisor."""
    WAITING = 'waiting'                  # for the nodes in its ``after`` to come up
    STARTING = 'starting'                # spawned, not yet in the ROS graph
    UP = 'up'
    RESPAWN_PENDING = 'respawn pending'  # exited; spawned again at ``respawn_at``
    STOPPED = 'stopped'
    FAILED = 'failed'                    # a required node exited, or respawning gave up


class Child:
    """One supervised process across its respawns: a node of its own, or a composed group of nodes
    (``process:``, contour_net.system.container) that starts, stops and respawns as one."""

    def __init__(self, name: str, specs: list):
        self.name = name
        self.specs = specs                 # in the order the process builds them
        self.composed = len(specs) > 1 or bool(specs[0].process)
        self.proc = None
        self.state = ChildState.WAITING
        self.started_at = None
        self.respawns = 0
        self.respawn_at = None
        self.pids = []                # every pid it ever had, for the tests' process-table check
        self.exit_codes = []
        self.up = set()               # keys of its nodes in the ROS graph since the last spawn
        self.stale = {}               # key -> instances (GIDs) of that name already in the graph at spawn
        self.fault = None             # a composed group: 'node: error' of the node that took it down
        # a group follows its most demanding node: required if any is; else respawns as the first that does
        self.required = any(spec.required for spec in specs)
        self.policy = next((spec for spec in specs if spec.respawn), specs[0])

    @property
    def keys(self) -> list:
        return [spec.key for spec in self.specs]

    def describe(self) -> str:
        return f'process {self.name} ({", ".join(self.keys)})' if self.composed else self.name


class Supervisor:
    """Runs a SystemSpec; ``poll`` is one turn of the loop, so callers can interleave their own work."""

    POLL_S = 0.05

    def __init__(self, system: SystemSpec, out=None, graph=None, domain_id: int | None = None):
        self.system = system
        self.system_token = new_system_token(system.name)     # every node's tag carries it: one system's readings
        self.domain_id = domain_id
        self.out = out or sys.stdout
        self.children = {name: Child(name, specs) for name, specs in system.processes()}
        self._child_of = {key: child for child in self.children.values() for key in child.keys}
        self.graph = graph
        self.failed = False
        self.stopping = False
        self.finished = False
        self._lock = threading.Lock()
        self._threads = []
        run = time.strftime('%Y%m%d-%H%M%S') + f'-{os.getpid()}'
        self.log_dir = Path(system.log_dir) / run
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self._supervisor_log = open(self.log_dir / 'supervisor.log', 'a', buffering=1)

    # -- output ---------------------------------------------------------------------------------
    def say(self, text: str) -> None:
        self._emit('supervisor', text, self._supervisor_log)

    def _emit(self, name: str, line: str, log) -> None:
        """To the terminal as ``[name] line``; to the log file with the wall time it was seen
        (seconds since the epoch, as launch's log files have it), for reading a run later."""
        with self._lock:
            print(f'[{name}] {line}', file=self.out, flush=True)
            log.write(f'{time.time():.6f} {line}\n')

    def _pump(self, child: Child, proc) -> None:
        """Each line of the child's output, under its node's name: a composed group's lines go to
        the node whose logger wrote them (``[INFO] [stamp] [left.cpg_node]: ...``), the rest to
        the group's own."""
        from contour_net.system.container import FAULT_MARK
        speakers = _speakers(child) if child.composed else {}
        logs = {}
        try:
            for raw in proc.stdout:
                line = raw.rstrip('\n')
                if line.startswith(FAULT_MARK):
                    child.fault = line[len(FAULT_MARK):].strip()
                match = _LOGGER.match(line)
                key = speakers.get(match.group(1), child.name) if match else child.name
                if key not in logs:
                    logs[key] = open(self.log_dir / f'{key.replace("/", ".")}.log', 'a', buffering=1)
                self._emit(key, line, logs[key])
        finally:
            for log in logs.values():
                log.close()

    # -- starting -------------------------------------------------------------------------------
    def _command(self, child: Child) -> list:
        """The child's program: its node's command, or the container with its group's file."""
        if not child.composed:
            spec = child.specs[0]
            return [*spec.command, *spec.arguments, '--ros-args', *spec.ros_args]
        group = self.log_dir / f'{child.name}.process.json'
        group.write_text(json.dumps({'group': child.name, 'nodes': [
            {'key': spec.key, 'module': spec.module, 'arguments': spec.arguments, 'ros_args': spec.ros_args}
            for spec in child.specs]}, indent=1))
        return [sys.executable, '-m', 'contour_net.system.container', str(group)]

    def _spawn(self, child: Child) -> None:
        spec = child.specs[0]
        # the container is this package's program (it enters StopSignals), whatever modules it composes
        hold = ['--keep-signals-held'] if child.composed or spec.enters_stop_signals else []
        command = [sys.executable, '-m', 'contour_net.system.supervised_child', str(os.getpid()), *hold, '--',
                   *self._command(child)]
        env = {**os.environ, **CHILD_ENVIRONMENT, **spec.environment, SYSTEM_VARIABLE: self.system_token}
        if self.domain_id is not None:
            env[DOMAIN_VARIABLE] = str(self.domain_id)
        with held_stop_signals():      # a stop while the child starts up waits until it can act on it
            proc = subprocess.Popen(command, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True, errors='replace', start_new_session=True)
        child.proc = proc
        child.pids.append(proc.pid)
        child.state = ChildState.STARTING
        child.started_at = time.monotonic()
        child.up, child.fault = set(), None
        child.stale = {s.key: self.graph.instances(s.fqn) if self.graph is not None else set() for s in child.specs}
        thread = threading.Thread(target=self._pump, args=(child, proc), name=f'pump {child.name}', daemon=True)
        thread.start()
        self._threads.append(thread)
        again = f' (respawn {child.respawns})' if child.respawns else ''
        self.say(f'started {child.describe()} (pid {proc.pid}){again}')

    def _came_up(self, child: Child, spec: NodeSpec, present: set) -> bool:
        """In the graph, and (after a SIGKILL its old instance may linger) as a new instance."""
        if spec.fqn not in present:
            return False
        stale = child.stale.get(spec.key)
        return not stale or bool(self.graph.instances(spec.fqn) - stale)

    def is_up(self, key: str) -> bool:
        """Whether the node ``key`` is in the ROS graph (its process may still be building others)."""
        child = self._child_of[key]
        return child.state in (ChildState.STARTING, ChildState.UP) and key in child.up

    def _ready_to_start(self, child: Child) -> bool:
        return all(self.is_up(name) for spec in child.specs for name in spec.after if name not in child.keys)

    # -- the loop -------------------------------------------------------------------------------
    def poll(self) -> None:
        """One turn: start what may start, check readiness, handle exits and respawns."""
        if self.finished:
            return
        now = time.monotonic()
        present = None
        for child in self.children.values():
            if self.stopping:
                break
            if child.state is ChildState.WAITING and self._ready_to_start(child):
                self._spawn(child)
            elif child.state is ChildState.RESPAWN_PENDING and now >= child.respawn_at:
                self._spawn(child)
            if child.state is ChildState.STARTING:
                if present is None:
                    present = self.graph.present() if self.graph is not None else set()
                for spec in child.specs:
                    if spec.key in child.up:
                        continue
                    if self.graph is None or self._came_up(child, spec, present):
                        child.up.add(spec.key)
                        self.say(f'{spec.key} is up ({now - child.started_at:.1f} s)')
                    elif now - child.started_at > spec.ready_timeout:
                        self.say(f'ERROR: {spec.key} did not appear in the ROS graph within '
                                 f'{spec.ready_timeout:g} s; shutting down')
                        self.failed = True
                        self.shutdown()
                        return
                if len(child.up) == len(child.specs):
                    child.state = ChildState.UP
            if child.proc is not None and child.state in (ChildState.STARTING, ChildState.UP):
                code = child.proc.poll()
                if code is not None:
                    self._exited(child, code)

    def _exited(self, child: Child, code: int) -> None:
        child.exit_codes.append(code)
        spec = child.policy
        name = child.describe()
        was_starting = child.state is ChildState.STARTING
        child.proc.wait()
        for thread in self._threads:          # its last lines (a fault names its node) are read
            if thread.name == f'pump {child.name}':
                thread.join(timeout=2.0)
        fault = f': {child.fault}' if child.fault else ''
        self.say(f'{name} (pid {child.proc.pid}) exited with {_describe(code)}{fault}')
        child.proc = None
        if child.required:
            self.say(f'{name} is required: shutting the system down')
            self.failed = True
            child.state = ChildState.FAILED
            self.shutdown()
        elif spec.respawn and (spec.max_respawns < 0 or child.respawns < spec.max_respawns):
            delay = spec.respawn_delay * 2 ** child.respawns
            child.respawns += 1
            child.respawn_at = time.monotonic() + delay
            child.state = ChildState.RESPAWN_PENDING
            self.say(f'respawning {name} in {delay:g} s ({child.respawns} of '
                     f'{"unlimited" if spec.max_respawns < 0 else spec.max_respawns})')
        elif spec.respawn:
            self.say(f'ERROR: {name} exited {child.respawns + 1} times; giving up '
                     f'(max_respawns {spec.max_respawns})')
            self.failed = True
            child.state = ChildState.FAILED
        else:
            child.state = ChildState.STOPPED
            if code != 0:
                self.failed = True
        waiting = [c.name for c in self.children.values() if c.state is ChildState.WAITING
                   and any(key in s.after for s in c.specs for key in child.keys)]
        if was_starting and child.state in (ChildState.STOPPED, ChildState.FAILED) and waiting and not self.stopping:
            self.say(f'ERROR: {name} exited before it came up; {", ".join(waiting)} cannot start: shutting down')
            self.failed = True
            self.shutdown()

    def running(self) -> list:
        return [c for c in self.children.values() if c.proc is not None and c.proc.poll() is None]

    def shutdown(self) -> None:
        """SIGINT to every child, SIGTERM after sigint_timeout, SIGKILL after sigterm_timeout; reap all."""
        if self.finished:
            return
        self.stopping = True
        for sig, timeout in ((signal.SIGINT, self.system.sigint_timeout),
                             (signal.SIGTERM, self.system.sigterm_timeout), (signal.SIGKILL, 5.0)):
            alive = self.running()
            if not alive:
                break
            if sig != signal.SIGINT:
                self.failed = True
                self.say(f'{", ".join(c.describe() for c in alive)} still running: sending {sig.name}')
            for child in alive:
                _signal_group(child.proc, sig)
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline and self.running():
                time.sleep(0.02)
        for child in self.children.values():
            if child.proc is not None:
                code = child.proc.wait()
                child.exit_codes.append(code)
                if child.state is ChildState.STARTING and code != 0:
                    # SIGINT can land in Python's start-up, before the node has a handler: a
                    # traceback and exit 1 then mean "stopped before it came up", not a fault
                    self.say(f'{child.describe()} (pid {child.proc.pid}) stopped before it came up: '
                             f'{_describe(code)}')
                else:
                    if code not in (0, -signal.SIGINT):
                        self.failed = True
                    self.say(f'{child.describe()} (pid {child.proc.pid}) stopped: {_describe(code)}')
                child.proc = None
                child.state = ChildState.STOPPED
        for thread in self._threads:
            thread.join(timeout=2.0)
        self.finished = True
        self.say(f'system {self.system.name} {"FAILED" if self.failed else "stopped cleanly"}; '
                 f'logs in {self.log_dir}')
        self._supervisor_log.close()

    @property
    def exit_code(self) -> int:
        return 1 if self.failed else 0


# an rcl log line, ``[INFO] [1797323237.05] [left.cpg_node]: ...``, a node's last one, ``[INFO] [cpg_node]: ...``,
# or a node's refusal to start, ``[sim_node] refused to start: ...``
_LOGGER = re.compile(r'^(?:\[[A-Z]+\] )?(?:\[[0-9.]+\] )?\[([^\]]+)\]')


def _speakers(child: Child) -> dict:
    """The names a composed group's nodes write their lines under (logger ``ns.name``, the node's
    key, its plain name where no other node of the group has it), each to that node's key."""
    plain = [spec.name for spec in child.specs]
    speakers = {}
    for spec in child.specs:
        speakers[spec.fqn.lstrip('/').replace('/', '.')] = spec.key
        speakers[spec.key] = spec.key
        if plain.count(spec.name) == 1:
            speakers[spec.name] = spec.key
    return speakers


def _signal_group(proc, sig) -> None:
    try:
        os.killpg(proc.pid, sig)          # the child leads its own group (start_new_session)
    except ProcessLookupError:
        pass


def _describe(code: int) -> str:
    return f'signal {signal.Signals(-code).name}' if code < 0 else f'code {code}'


def run_system(path, overrides=None, out=None, compose: bool = False) -> int:
    """``contour-net up``: run until SIGINT/SIGTERM or until the system fails."""
    try:
        system = load_system(path, overrides, compose=compose)
    except SystemFileError as exc:
        print(f'[supervisor] refused: {exc}', file=sys.stderr)
        return 2
    # `kill -USR1 <pid>` prints where every thread of the supervisor is (a stop that hangs, a slow start)
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    try:
        domain = SystemDomain(system)
    except (ValueError, RuntimeError) as exc:
        print(f'[supervisor] refused: {exc}', file=sys.stderr)
        return 2
    try:
        with StopSignals() as stop:
            return _supervise(system, domain, stop, out)
    finally:
        domain.close()


def refuse_if_taken(graph, system: SystemSpec, domain: SystemDomain, out) -> bool:
    """On a shared domain, whether another system already runs nodes of this one's names (said to
    ``out``): its nodes and ours would hear each other's topics."""
    taken = nodes_already_running(graph, system) if domain.looks_elsewhere else []
    if taken:
        print(f'[supervisor] refused: {domain.describe()} already runs {", ".join(taken)}, nodes of another '
              f'system; its nodes and these would hear each other. Unset {DOMAIN_VARIABLE} (a domain of its '
              'own), pick another, or give the nodes other namespaces', file=out or sys.stderr, flush=True)
    return bool(taken)


def _supervise(system: SystemSpec, domain: SystemDomain, stop: StopSignals, out) -> int:
    graph = GraphWatcher(domain.domain_id)
    if refuse_if_taken(graph, system, domain, out):
        graph.close()
        return 2
    supervisor = Supervisor(system, out=out, graph=graph, domain_id=domain.domain_id)
    supervisor.say(f'system {system.name} from {system.path} on {domain.describe()}: '
                   f'{", ".join(c.describe() for c in supervisor.children.values())}')
    try:
        while not supervisor.finished:
            if stop.requested:
                supervisor.say(f'stop requested ({stop.received.name}): shutting down')
                supervisor.shutdown()
                break
            supervisor.poll()
            if not supervisor.finished and not supervisor.running() and not any(
                    c.state in (ChildState.WAITING, ChildState.RESPAWN_PENDING) for c in supervisor.children.values()):
                supervisor.say('every node has exited')
                supervisor.shutdown()
            stop.wait(Supervisor.POLL_S)
    finally:
        if not supervisor.finished:
            supervisor.shutdown()
        graph.close()
    return supervisor.exit_code


def main(argv=None) -> int:
    import argparse
    parser = argparse.ArgumentParser(prog='python -m contour_net.system.supervisor',
                                     description='run a system of nodes (config/system_*.yaml)')
    parser.add_argument('system', help='system file, e.g. config/system_3d.yaml')
    args = parser.parse_args(argv)
    return run_system(args.system)


if __name__ == '__main__':
    raise SystemExit(main())
