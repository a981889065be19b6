"""The supervisor: starts a system of nodes as processes and keeps it running (``contour-net up``).

What ``ros2 launch`` does for a list of nodes, with what its users miss:

- every child runs in a process group of its own, through ``contour_net.supervised_child``,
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
- a bad system file is refused, naming the file and the line, before anything starts.

The exit status is 0 when the system was stopped on request and every child ended cleanly,
1 when anything failed (a required node exited, a node did not come up, gave up respawning,
or had to be killed), 2 for a bad system file.
"""
from __future__ import annotations

import importlib.util
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .params import PACKAGE, ParamsFileError, read_params_file
from .stop_signals import StopSignals, held_stop_signals

SYSTEM_KEYS = {'name', 'log_dir', 'ready_timeout', 'sigint_timeout', 'sigterm_timeout', 'environment'}
NODE_KEYS = {'name', 'executable', 'module', 'arguments', 'namespace', 'params_files', 'parameters', 'remappings',
             'environment', 'respawn', 'respawn_delay', 'max_respawns', 'required', 'after', 'ready_timeout'}
# Top-level packages whose programs enter stop_signals.StopSignals (so may start with signals held).
OWN_PACKAGES = ('contour_net', 'sim_bridge')
CHILD_ENVIRONMENT = {'PYTHONUNBUFFERED': '1', 'RCUTILS_LOGGING_BUFFERED_STREAM': '0',
                     'RCUTILS_COLORIZED_OUTPUT': '0'}


class SystemFileError(ValueError):
    """A system file that cannot be run; the message names the file and the line."""


# -- the system file ------------------------------------------------------------------------------

class _LineDict(dict):
    """A mapping that remembers the line of each key (for messages that point at the file)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.line = 0
        self.lines = {}


class _LineLoader(yaml.SafeLoader):
    """yaml.SafeLoader whose mappings remember their lines; it constructs nothing but plain data."""


def _construct_line_mapping(loader, node):
    loader.flatten_mapping(node)
    mapping = _LineDict()
    mapping.line = node.start_mark.line + 1
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        mapping[key] = loader.construct_object(value_node, deep=True)
        mapping.lines[key] = key_node.start_mark.line + 1
    return mapping


_LineLoader.add_constructor('tag:yaml.org,2002:map', _construct_line_mapping)


@dataclass
class NodeSpec:
    name: str
    command: list            # the program: [python, -m, module] or [executable]
    ros_args: list           # everything after --ros-args
    environment: dict
    arguments: list = field(default_factory=list)   # the program's own arguments, before --ros-args
    respawn: bool = False
    respawn_delay: float = 1.0
    max_respawns: int = 3
    required: bool = False
    after: list = field(default_factory=list)
    ready_timeout: float = 30.0
    namespace: str = '/'
    line: int = 0
    enters_stop_signals: bool = False   # one of this package's programs: start it with stop signals held


@dataclass
class SystemSpec:
    path: Path
    name: str
    nodes: list
    log_dir: Path
    ready_timeout: float = 30.0
    sigint_timeout: float = 5.0
    sigterm_timeout: float = 5.0


def _fail(path, line, message):
    raise SystemFileError(f'{path}:{line}: {message}')


def _get(mapping, key, kind, default, path, what):
    if key not in mapping:
        return default
    value = mapping[key]
    line = mapping.lines.get(key, mapping.line)
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
            _fail(path, line, f'{what}: {key} must be a number >= 0, got {value!r}')
        return float(value)
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int) or value < -1:
            _fail(path, line, f'{what}: {key} must be an integer >= -1 (-1: no limit), got {value!r}')
        return value
    if kind is bool and not isinstance(value, bool):
        _fail(path, line, f'{what}: {key} must be true or false, got {value!r}')
    if kind is str and not (isinstance(value, str) and value):
        _fail(path, line, f'{what}: {key} must be a non-empty string, got {value!r}')
    if kind is list and not (isinstance(value, list) and all(isinstance(v, str) and v for v in value)):
        _fail(path, line, f'{what}: {key} must be a list of strings, got {value!r}')
    if kind is dict and not isinstance(value, dict):
        _fail(path, line, f'{what}: {key} must be a mapping, got {value!r}')
    return value


def _find_executable(name: str):
    """``ros2 run`` order: <prefix>/lib/contour_net/<name> for each AMENT_PREFIX_PATH prefix, then PATH."""
    for prefix in [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p] + [sys.prefix]:
        candidate = Path(prefix) / 'lib' / PACKAGE / name
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return str(candidate)
    return shutil.which(name)


def _ros_value(value) -> str:
    return yaml.safe_dump(value, default_flow_style=True, width=1 << 20).strip().removesuffix('...').strip()


def load_system(path, overrides: dict | None = None) -> SystemSpec:
    """Parse and check a system file completely; nothing is started.

    overrides: {node name: {parameter: value}} added after the file's own (the demo picks the
    object this way).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SystemFileError(f'{path}: cannot read: {exc.strerror or exc}') from None
    try:
        data = yaml.load(text, Loader=_LineLoader)     # a SafeLoader: plain data only
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        raise SystemFileError(f'{path}:{mark.line + 1 if mark else 1}: not valid YAML: '
                              f'{getattr(exc, "problem", exc)}') from None
    if not isinstance(data, dict):
        raise SystemFileError(f'{path}:1: expected a mapping with "system" and "nodes"')
    for key in data:
        if key not in ('system', 'nodes'):
            _fail(path, data.lines[key], f'unknown key {key!r} (known: system, nodes)')
    system = data.get('system') or _LineDict()
    if not isinstance(system, dict):
        _fail(path, data.lines['system'], 'system must be a mapping')
    for key in system:
        if key not in SYSTEM_KEYS:
            _fail(path, system.lines[key], f'system: unknown key {key!r} (known: {", ".join(sorted(SYSTEM_KEYS))})')
    base_env = {str(k): str(v) for k, v in _get(system, 'environment', dict, {}, path, 'system').items()}
    spec = SystemSpec(
        path=path, name=_get(system, 'name', str, path.stem, path, 'system'), nodes=[],
        log_dir=Path(_get(system, 'log_dir', str, 'out/logs', path, 'system')),
        ready_timeout=_get(system, 'ready_timeout', float, 30.0, path, 'system'),
        sigint_timeout=_get(system, 'sigint_timeout', float, 5.0, path, 'system'),
        sigterm_timeout=_get(system, 'sigterm_timeout', float, 5.0, path, 'system'))
    nodes = data.get('nodes')
    if not isinstance(nodes, list) or not nodes:
        _fail(path, data.lines.get('nodes', 1), 'nodes must be a non-empty list of node entries')
    seen = {}
    for entry in nodes:
        if not isinstance(entry, dict):
            _fail(path, data.lines['nodes'], f'each node must be a mapping, got {entry!r}')
        spec.nodes.append(_node_spec(entry, path, spec, base_env, seen, (overrides or {})))
    unknown_overrides = set(overrides or {}) - set(seen)
    if unknown_overrides:
        raise SystemFileError(f'{path}: overrides for nodes not in the system: {sorted(unknown_overrides)}')
    for node in spec.nodes:
        for name in node.after:
            if name not in seen:
                _fail(path, node.line, f'node {node.name!r}: after names unknown node {name!r}')
    _check_acyclic(spec, path)
    return spec


def _node_spec(entry, path, system, base_env, seen, overrides) -> NodeSpec:
    line = entry.line
    for key in entry:
        if key not in NODE_KEYS:
            _fail(path, entry.lines[key], f'node: unknown key {key!r} (known: {", ".join(sorted(NODE_KEYS))})')
    if 'name' not in entry:
        _fail(path, line, 'node without a name')
    name = _get(entry, 'name', str, None, path, 'node')
    what = f'node {name!r}'
    if name in seen:
        _fail(path, entry.lines['name'], f'duplicate node name {name!r} (first at line {seen[name]})')
    seen[name] = entry.lines['name']
    if ('executable' in entry) == ('module' in entry):
        _fail(path, line, f'{what}: give exactly one of executable and module')
    if 'module' in entry:
        module = _get(entry, 'module', str, None, path, what)
        try:
            found = importlib.util.find_spec(module)
        except (ImportError, ValueError):
            found = None
        if found is None:
            _fail(path, entry.lines['module'], f'{what}: no Python module {module!r}')
        command = [sys.executable, '-m', module]
        ours = module.split('.')[0] in OWN_PACKAGES
    else:
        executable = _get(entry, 'executable', str, None, path, what)
        found = _find_executable(executable)
        if found is None:
            _fail(path, entry.lines['executable'], f'{what}: executable {executable!r} not found in '
                  f'<AMENT_PREFIX_PATH>/lib/{PACKAGE} or on PATH')
        command = [found]
        ours = Path(found).parent.name == PACKAGE and Path(found).parent.parent.name == 'lib'
    arguments = list(_get(entry, 'arguments', list, [], path, what))      # before --ros-args
    namespace = _get(entry, 'namespace', str, '/', path, what)
    if not namespace.startswith('/'):
        _fail(path, entry.lines['namespace'], f'{what}: namespace must start with /, got {namespace!r}')
    ros_args = ['-r', f'__node:={name}', '-r', f'__ns:={namespace}']
    for params_file in _get(entry, 'params_files', list, [], path, what):
        file = (path.parent / params_file).resolve()
        try:
            sections = read_params_file(file)
        except ParamsFileError as exc:
            _fail(path, entry.lines['params_files'], f'{what}: bad params file: {exc}')
        full = (namespace.rstrip('/') + '/' + name).lstrip('/')
        if not ({name, full, '**'} & set(sections)):
            _fail(path, entry.lines['params_files'], f'{what}: {file} has no section for this node '
                  f'(sections: {", ".join(sections)})')
        ros_args += ['--params-file', str(file)]
    parameters = dict(_get(entry, 'parameters', dict, {}, path, what))
    parameters.update(overrides.get(name, {}))
    for key, value in parameters.items():
        ros_args += ['-p', f'{key}:={_ros_value(value)}']
    for source, target in _get(entry, 'remappings', dict, {}, path, what).items():
        ros_args += ['-r', f'{source}:={target}']
    environment = {**base_env, **{str(k): str(v) for k, v in _get(entry, 'environment', dict, {}, path, what).items()}}
    return NodeSpec(
        name=name, command=command, ros_args=ros_args, arguments=arguments, environment=environment,
        respawn=_get(entry, 'respawn', bool, False, path, what),
        respawn_delay=_get(entry, 'respawn_delay', float, 1.0, path, what),
        max_respawns=_get(entry, 'max_respawns', int, 3, path, what),
        required=_get(entry, 'required', bool, False, path, what),
        after=list(_get(entry, 'after', list, [], path, what)),
        ready_timeout=_get(entry, 'ready_timeout', float, system.ready_timeout, path, what),
        namespace=namespace, line=line, enters_stop_signals=ours)


def _check_acyclic(spec: SystemSpec, path) -> None:
    after = {n.name: n.after for n in spec.nodes}
    state = {}

    def visit(name, chain):
        if state.get(name) == 'done':
            return
        if state.get(name) == 'visiting':
            line = next(n.line for n in spec.nodes if n.name == name)
            _fail(path, line, f'after forms a cycle: {" -> ".join(chain + [name])}')
        state[name] = 'visiting'
        for other in after[name]:
            visit(other, chain + [name])
        state[name] = 'done'

    for node in spec.nodes:
        visit(node.name, [])


# -- running it -----------------------------------------------------------------------------------

def _fqn(namespace: str, name: str) -> str:
    return (namespace if namespace.endswith('/') else namespace + '/') + name


class GraphWatcher:
    """Which nodes the ROS graph knows: a small rclpy node of the supervisor's own."""

    def __init__(self):
        import rclpy
        from rclpy.context import Context
        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, args=[])
        self.node = rclpy.create_node(f'contour_net_supervisor_{os.getpid()}', context=self.context,
                                      start_parameter_services=False)

    def present(self) -> set:
        return {_fqn(ns, n) for n, ns in self.node.get_node_names_and_namespaces()}

    def instances(self, fqn: str) -> set:
        """The /rosout publisher GIDs of the nodes called ``fqn``: one per running instance.

        A node killed with SIGKILL stays in the graph under its name until its DDS lease runs
        out (seconds), so a respawned node's name proves nothing; its new GID does.
        """
        return {bytes(info.endpoint_gid) for info in self.node.get_publishers_info_by_topic('/rosout')
                if _fqn(info.node_namespace, info.node_name) == fqn}

    def close(self) -> None:
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


class Child:
    """One node's process across its respawns."""

    def __init__(self, spec: NodeSpec):
        self.spec = spec
        self.proc = None
        self.state = 'waiting'        # waiting, starting, up, respawn_pending, stopped, failed
        self.started_at = None
        self.respawns = 0
        self.respawn_at = None
        self.pids = []                # every pid it ever had, for the tests' process-table check
        self.exit_codes = []
        self.stale = set()            # instances (GIDs) of this name already in the graph at spawn

    @property
    def fqn(self) -> str:
        return self.spec.namespace.rstrip('/') + '/' + self.spec.name


class Supervisor:
    """Runs a SystemSpec; ``poll`` is one turn of the loop, so callers can interleave their own work."""

    POLL_S = 0.05

    def __init__(self, system: SystemSpec, out=None, graph=None):
        self.system = system
        self.out = out or sys.stdout
        self.children = {spec.name: Child(spec) for spec in system.nodes}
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
        with open(self.log_dir / f'{child.spec.name}.log', 'a', buffering=1) as log:
            for raw in proc.stdout:
                self._emit(child.spec.name, raw.rstrip('\n'), log)

    # -- starting -------------------------------------------------------------------------------
    def _spawn(self, child: Child) -> None:
        spec = child.spec
        hold = ['--keep-signals-held'] if spec.enters_stop_signals else []
        command = [sys.executable, '-m', 'contour_net.supervised_child', str(os.getpid()), *hold, '--',
                   *spec.command, *spec.arguments, '--ros-args', *spec.ros_args]
        env = {**os.environ, **CHILD_ENVIRONMENT, **spec.environment}
        with held_stop_signals():      # a stop while the child starts up waits until it can act on it
            proc = subprocess.Popen(command, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True, errors='replace', start_new_session=True)
        child.proc = proc
        child.pids.append(proc.pid)
        child.state = 'starting'
        child.started_at = time.monotonic()
        child.stale = self.graph.instances(child.fqn) if self.graph is not None else set()
        thread = threading.Thread(target=self._pump, args=(child, proc), daemon=True)
        thread.start()
        self._threads.append(thread)
        again = f' (respawn {child.respawns})' if child.respawns else ''
        self.say(f'started {spec.name} (pid {proc.pid}){again}')

    def _came_up(self, child: Child, present: set) -> bool:
        """In the graph, and (after a SIGKILL its old instance may linger) as a new instance."""
        if child.fqn not in present:
            return False
        return not child.stale or bool(self.graph.instances(child.fqn) - child.stale)

    def _ready_to_start(self, child: Child) -> bool:
        return all(self.children[name].state == 'up' for name in child.spec.after)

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
            if child.state == 'waiting' and self._ready_to_start(child):
                self._spawn(child)
            elif child.state == 'respawn_pending' and now >= child.respawn_at:
                self._spawn(child)
            if child.state == 'starting':
                if present is None:
                    present = self.graph.present() if self.graph is not None else set()
                if self.graph is None or self._came_up(child, present):
                    child.state = 'up'
                    self.say(f'{child.spec.name} is up ({now - child.started_at:.1f} s)')
                elif now - child.started_at > child.spec.ready_timeout:
                    self.say(f'ERROR: {child.spec.name} did not appear in the ROS graph within '
                             f'{child.spec.ready_timeout:g} s; shutting down')
                    self.failed = True
                    self.shutdown()
                    return
            if child.proc is not None and child.state in ('starting', 'up'):
                code = child.proc.poll()
                if code is not None:
                    self._exited(child, code)

    def _exited(self, child: Child, code: int) -> None:
        child.exit_codes.append(code)
        spec = child.spec
        was_starting = child.state == 'starting'
        self.say(f'{spec.name} (pid {child.proc.pid}) exited with {_describe(code)}')
        child.proc = None
        if spec.required:
            self.say(f'{spec.name} is required: shutting the system down')
            self.failed = True
            child.state = 'failed'
            self.shutdown()
        elif spec.respawn and (spec.max_respawns < 0 or child.respawns < spec.max_respawns):
            delay = spec.respawn_delay * 2 ** child.respawns
            child.respawns += 1
            child.respawn_at = time.monotonic() + delay
            child.state = 'respawn_pending'
            self.say(f'respawning {spec.name} in {delay:g} s ({child.respawns} of '
                     f'{"unlimited" if spec.max_respawns < 0 else spec.max_respawns})')
        elif spec.respawn:
            self.say(f'ERROR: {spec.name} exited {child.respawns + 1} times; giving up '
                     f'(max_respawns {spec.max_respawns})')
            self.failed = True
            child.state = 'failed'
        else:
            child.state = 'stopped'
            if code != 0:
                self.failed = True
        waiting = [c.spec.name for c in self.children.values() if c.state == 'waiting' and spec.name in c.spec.after]
        if was_starting and child.state in ('stopped', 'failed') and waiting and not self.stopping:
            self.say(f'ERROR: {spec.name} exited before it came up; {", ".join(waiting)} cannot start: shutting down')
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
                self.say(f'{", ".join(c.spec.name for c in alive)} still running: sending {sig.name}')
            for child in alive:
                _signal_group(child.proc, sig)
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline and self.running():
                time.sleep(0.02)
        for child in self.children.values():
            if child.proc is not None:
                code = child.proc.wait()
                child.exit_codes.append(code)
                if child.state == 'starting' and code != 0:
                    # SIGINT can land in Python's start-up, before the node has a handler: a
                    # traceback and exit 1 then mean "stopped before it came up", not a fault
                    self.say(f'{child.spec.name} (pid {child.proc.pid}) stopped before it came up: '
                             f'{_describe(code)}')
                else:
                    if code not in (0, -signal.SIGINT):
                        self.failed = True
                    self.say(f'{child.spec.name} (pid {child.proc.pid}) stopped: {_describe(code)}')
                child.proc = None
                child.state = 'stopped'
        for thread in self._threads:
            thread.join(timeout=2.0)
        self.finished = True
        self.say(f'system {self.system.name} {"FAILED" if self.failed else "stopped cleanly"}; '
                 f'logs in {self.log_dir}')
        self._supervisor_log.close()

    @property
    def exit_code(self) -> int:
        return 1 if self.failed else 0


def _signal_group(proc, sig) -> None:
    try:
        os.killpg(proc.pid, sig)          # the child leads its own group (start_new_session)
    except ProcessLookupError:
        pass


def _describe(code: int) -> str:
    return f'signal {signal.Signals(-code).name}' if code < 0 else f'code {code}'


def run_system(path, overrides=None, out=None) -> int:
    """``contour-net up``: run until SIGINT/SIGTERM or until the system fails."""
    try:
        system = load_system(path, overrides)
    except SystemFileError as exc:
        print(f'[supervisor] refused: {exc}', file=sys.stderr)
        return 2
    with StopSignals() as stop:
        return _supervise(system, stop, out)


def _supervise(system: SystemSpec, stop: StopSignals, out) -> int:
    graph = GraphWatcher()
    supervisor = Supervisor(system, out=out, graph=graph)
    supervisor.say(f'system {system.name} from {system.path}: {", ".join(n.name for n in system.nodes)}')
    try:
        while not supervisor.finished:
            if stop.requested:
                supervisor.say('stop requested: shutting down')
                supervisor.shutdown()
                break
            supervisor.poll()
            if not supervisor.finished and not supervisor.running() and not any(
                    c.state in ('waiting', 'respawn_pending') for c in supervisor.children.values()):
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
    parser = argparse.ArgumentParser(prog='python -m contour_net.supervisor',
                                     description='run a system of nodes (config/system_*.yaml)')
    parser.add_argument('system', help='system file, e.g. config/system_3d.yaml')
    args = parser.parse_args(argv)
    return run_system(args.system)


if __name__ == '__main__':
    raise SystemExit(main())
