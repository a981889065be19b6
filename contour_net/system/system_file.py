"""System files (config/system_*.yaml): what to run, checked completely before anything runs.

The frontend half of ``contour-net up``, kept apart from running processes the way ros2/launch
keeps its frontends apart from execution: ``load_system`` reads a file with a line-aware
SafeLoader and returns a ``SystemSpec`` of ``NodeSpec``s, or raises ``SystemFileError``
with ``FILE:LINE: reason``. The keys are listed in docs/SUPERVISOR.md.
"""
from __future__ import annotations

import ast
import importlib.util
import os
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from contour_net.model.params import PACKAGE, ParamsFileError, read_params_file

SYSTEM_KEYS = {'name', 'log_dir', 'ready_timeout', 'sigint_timeout', 'sigterm_timeout', 'environment', 'domain_id'}
# domain_id: a ROS domain id, or OWN_DOMAIN for one no other system on this machine holds (ros_domain.py)
OWN_DOMAIN = 'own'
NODE_KEYS = {'name', 'executable', 'module', 'arguments', 'namespace', 'params_files', 'parameters', 'remappings',
             'environment', 'respawn', 'respawn_delay', 'max_respawns', 'required', 'after', 'ready_timeout',
             'process'}
# Top-level packages whose programs enter stop_signals.StopSignals (so may start with signals held).
OWN_PACKAGES = ('contour_net', 'sim_bridge')
# Worlds that place their object on the CPG's first searching circle (sim_bridge.simulated_antenna),
# by module and by executable, with the dims they place in (None: their `dims` parameter), and the
# CPG they place for: a system pairing them with a cpg_node of other values is refused.
PLACING_WORLDS = {'sim_bridge.sim_node': None, 'sim_node': None,
                  'sim_bridge.emulator_node': 3, 'dynamixel_emulator': 3}
CPG_PROGRAMS = ('contour_net.nodes.cpg_node', 'cpg_node')


def node_fqn(namespace: str, name: str) -> str:
    """The fully qualified node name, ``/ns/name`` (``/name`` in the root namespace)."""
    return namespace.rstrip('/') + '/' + name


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
        if key in mapping:                  # YAML would keep the last silently: one of them is a mistake
            raise yaml.constructor.ConstructorError(
                None, None, f'duplicate key {key!r} (first at line {mapping.lines[key]})', key_node.start_mark)
        mapping[key] = loader.construct_object(value_node, deep=True)
        mapping.lines[key] = key_node.start_mark.line + 1
    return mapping


_LineLoader.add_constructor('tag:yaml.org,2002:map', _construct_line_mapping)


@dataclass
class NodeSpec:
    name: str
    command: list            # the program: [python, -m, module] or [executable]
    environment: dict
    params_files: list = field(default_factory=list)   # absolute Paths, in the file's order
    parameters: dict = field(default_factory=dict)      # -p overrides, after the params files
    remappings: dict = field(default_factory=dict)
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
    program: str = ''                   # the module, or the executable's file name
    module: str = ''                    # the module it runs (python -m), '' for an executable
    process: str = ''                   # the composed process it runs in ('': a process of its own)

    @property
    def fqn(self) -> str:
        return node_fqn(self.namespace, self.name)

    @property
    def key(self) -> str:
        """What names the node in the system file (``after``, overrides, logs): its name in the root
        namespace, ``ns/name`` in another, so two nodes of one name may run in two namespaces
        (a head's ``left/cpg_node`` and ``right/cpg_node``)."""
        return self.fqn.lstrip('/')

    @property
    def ros_args(self) -> list:
        """Everything after ``--ros-args``: name, namespace, params files, -p, remappings."""
        args = ['-r', f'__node:={self.name}', '-r', f'__ns:={self.namespace}']
        for file in self.params_files:
            args += ['--params-file', str(file)]
        for key, value in self.parameters.items():
            args += ['-p', f'{key}:={_ros_value(value)}']
        for source, target in self.remappings.items():
            args += ['-r', f'{source}:={target}']
        return args

    @property
    def unit(self) -> str:
        """The supervised process it runs in: its ``process`` group, else its own (its key)."""
        return self.process or self.key

    def parameter(self, name: str, default=None):
        """The value the node gets for ``name``: its -p override, else the last params file that
        sets it (in a section for this node or ``/**``), else ``default``."""
        if name in self.parameters:
            return self.parameters[name]
        value = default
        for file in self.params_files:
            sections = read_params_file(file)
            for section in ('**', self.name, self.fqn.lstrip('/')):
                value = sections.get(section, {}).get(name, value)
        return value


@dataclass
class SystemSpec:
    path: Path
    name: str
    nodes: list
    log_dir: Path
    ready_timeout: float = 30.0
    sigint_timeout: float = 5.0
    sigterm_timeout: float = 5.0
    domain_id: int | str | None = None      # None: ROS_DOMAIN_ID or the ROS default; OWN_DOMAIN: a lease

    def processes(self) -> list:
        """The supervised processes: (name, its nodes in the order to build them), in the order of
        their first node in the file; a node of no ``process`` group is a process of its own."""
        units = {}
        for node in self.nodes:
            units.setdefault(node.unit, []).append(node)
        return [(name, _build_order(nodes)) for name, nodes in units.items()]

    def node(self, name: str) -> NodeSpec | None:
        """The node whose key (``ns/name``, or its name in the root namespace) is ``name``, else the
        first called ``name``, or None."""
        return next((node for node in self.nodes if node.key == name), None) or \
            next((node for node in self.nodes if node.name == name), None)


def _build_order(nodes: list) -> list:
    """The nodes of one process, each after the nodes of the same process it starts ``after``
    (file order otherwise); the file is acyclic, checked before."""
    keys = {node.key for node in nodes}
    done, order = set(), []
    while len(order) < len(nodes):
        for node in nodes:
            if node.key not in done and all(a in done or a not in keys for a in node.after):
                done.add(node.key)
                order.append(node)
                break
    return order


def composable(module: str) -> bool:
    """Whether a module names a ``COMPONENT`` at its top level (node_shell.component_of), read from
    its source without importing it (a node's imports are heavy: pybullet, scikit-learn)."""
    try:
        found = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        return False
    if found is None or not found.origin or not found.origin.endswith('.py'):
        return False
    try:
        tree = ast.parse(Path(found.origin).read_text())
    except (OSError, SyntaxError):
        return False
    for statement in tree.body:
        if isinstance(statement, (ast.FunctionDef, ast.ClassDef)) and statement.name == 'COMPONENT':
            return True
        if isinstance(statement, ast.Assign) and any(isinstance(t, ast.Name) and t.id == 'COMPONENT'
                                                     for t in statement.targets):
            return True
    return False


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


def _domain_id(system, path):
    if 'domain_id' not in system:
        return None
    value = system['domain_id']
    if value == OWN_DOMAIN or (isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= 232):
        return value
    _fail(path, system.lines['domain_id'], f'system: domain_id must be a ROS domain id 0-232 or {OWN_DOMAIN!r} '
          f'(one no other system on this machine holds), got {value!r}')


def _find_executable(name: str):
    """``ros2 run`` order: <prefix>/lib/contour_net/<name> for each AMENT_PREFIX_PATH prefix, then PATH."""
    for prefix in [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p] + [sys.prefix]:
        candidate = Path(prefix) / 'lib' / PACKAGE / name
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return str(candidate)
    return shutil.which(name)


def _ros_value(value) -> str:
    return yaml.safe_dump(value, default_flow_style=True, width=1 << 20).strip().removesuffix('...').strip()


def parameter_overrides(settings) -> dict:
    """``NODE.NAME:=VALUE`` strings (``contour-net up -p``) as {node: {name: value}}; VALUE is
    YAML, as after ``ros2 run ... -p``. ValueError names a malformed one."""
    overrides = {}
    for setting in settings or ():
        target, sep, text = setting.partition(':=')
        node, dot, name = target.partition('.')
        if not sep or not dot or not node or not name:
            raise ValueError(f'expected NODE.PARAMETER:=VALUE, got {setting!r}')
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ValueError(f'{setting!r}: the value is not YAML: {exc}') from None
        overrides.setdefault(node, {})[name] = value
    return overrides


def load_system(path, overrides: dict | None = None, compose: bool = False) -> SystemSpec:
    """Parse and check a system file completely; nothing is started.

    overrides: {node name: {parameter: value}} added after the file's own (the demo picks the
    object this way). compose: every node that can be composed runs in one process named after
    the system, whatever its ``process`` (``up --compose``); the others stay processes of their own.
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
        sigterm_timeout=_get(system, 'sigterm_timeout', float, 5.0, path, 'system'),
        domain_id=_domain_id(system, path))
    nodes = data.get('nodes')
    if not isinstance(nodes, list) or not nodes:
        _fail(path, data.lines.get('nodes', 1), 'nodes must be a non-empty list of node entries')
    seen = {}
    for entry in nodes:
        if not isinstance(entry, dict):
            _fail(path, data.lines['nodes'], f'each node must be a mapping, got {entry!r}')
        spec.nodes.append(_node_spec(entry, path, spec, base_env, seen, (overrides or {})))
    unknown_overrides = set(overrides or {}) - set(seen) - {node.name for node in spec.nodes}
    if unknown_overrides:
        raise SystemFileError(f'{path}: overrides for nodes not in the system: {sorted(unknown_overrides)}')
    for node in spec.nodes:
        for name in node.after:
            if name not in seen:
                _fail(path, node.line, f'node {node.name!r}: after names unknown node {name!r}')
    _check_acyclic(spec, path)
    if compose:
        for node in spec.nodes:
            node.process = spec.name if node.module and composable(node.module) else ''
    _check_processes(spec, path)
    _check_placement(spec, path)
    return spec


def _check_processes(spec: SystemSpec, path) -> None:
    """A ``process`` group holds composable modules of one environment, is named unlike any node
    outside it, and its ``after`` with the rest of the system has no cycle."""
    keys = {node.key for node in spec.nodes}
    for name, nodes in spec.processes():
        if len(nodes) == 1 and not nodes[0].process:
            continue
        if name in keys and any(node.key == name and node.process != name for node in spec.nodes):
            _fail(path, nodes[0].line, f'process {name!r} has the name of a node outside it: name it otherwise')
        for node in nodes:
            if not node.module or not composable(node.module):
                _fail(path, node.line, f'node {node.name!r}: process {name!r} needs a module that names a COMPONENT '
                      f'(contour_net.nodes.node_shell.component_of); {node.program!r} runs only as a process of '
                      'its own: leave out its process key')
            if node.environment != nodes[0].environment:
                _fail(path, node.line, f'node {node.name!r}: its environment differs from {nodes[0].name!r}\'s, but '
                      f'process {name!r} has one environment: give them the same or other processes')
    unit_of = {node.key: node.unit for node in spec.nodes}
    needs = {}
    for node in spec.nodes:
        needs.setdefault(node.unit, set()).update(unit_of[a] for a in node.after if unit_of[a] != node.unit)
    state = {}

    def visit(unit, chain):
        if state.get(unit) == 'done':
            return
        if state.get(unit) == 'visiting':
            _fail(path, next(n.line for n in spec.nodes if n.unit == unit),
                  f'after between processes forms a cycle: {" -> ".join(chain + [unit])} (a process starts once '
                  'everything its nodes start after is up)')
        state[unit] = 'visiting'
        for other in sorted(needs.get(unit, ())):
            visit(other, chain + [unit])
        state[unit] = 'done'

    for unit in needs:
        visit(unit, [])


def _check_placement(spec: SystemSpec, path) -> None:
    """Refuse a world that places its object for a CPG other than the system's cpg_node."""
    worlds = [node for node in spec.nodes if node.program in PLACING_WORLDS]
    cpgs = [node for node in spec.nodes if node.program in CPG_PROGRAMS]
    if not worlds or not cpgs:
        return
    from contour_net.model.params import default_params
    from contour_net.nodes.settings import CPG_NODE_SETTINGS, EMULATOR_NODE_SETTINGS, SIM_NODE_SETTINGS, defaults

    from sim_bridge.placement import head_placed_for, placed_for
    cpg_defaults = {**default_params(3).as_dict(), **defaults(CPG_NODE_SETTINGS)}   # as cpg_node declares them
    for world in worlds:
        emulator = PLACING_WORLDS[world.program] is not None
        settings = defaults(EMULATOR_NODE_SETTINGS if emulator else SIM_NODE_SETTINGS)
        dims = PLACING_WORLDS[world.program] or int(world.parameter('dims', settings['dims']))
        head = world.parameter('head', settings['head']) == 'pair'
        free_start = emulator and float(world.parameter('free_start', settings['free_start'])) > 0
        wanted = head_placed_for(free_start) if head else placed_for(dims)
        for cpg in cpgs:
            runs = {name: cpg.parameter(name, cpg_defaults[name]) for name in wanted}
            differ = [name for name in wanted if abs(float(runs[name]) - wanted[name]) > 1e-12]
            if differ:
                _fail(path, cpg.line, f'node {cpg.name!r} runs with '
                      f'{", ".join(f"{name}={runs[name]!r}" for name in differ)}, but {world.name!r} places its '
                      f'object on the first searching circle of a CPG with '
                      f'{", ".join(f"{name}={wanted[name]!r}" for name in differ)} ({dims}D, Table 1): its '
                      f'first circle would miss the object or meet it elsewhere; give {cpg.name!r} those values')


def _node_spec(entry, path, system, base_env, seen, overrides) -> NodeSpec:
    line = entry.line
    for key in entry:
        if key not in NODE_KEYS:
            _fail(path, entry.lines[key], f'node: unknown key {key!r} (known: {", ".join(sorted(NODE_KEYS))})')
    if 'name' not in entry:
        _fail(path, line, 'node without a name')
    name = _get(entry, 'name', str, None, path, 'node')
    what = f'node {name!r}'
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
        program = module
    else:
        module = ''
        executable = _get(entry, 'executable', str, None, path, what)
        found = _find_executable(executable)
        if found is None:
            _fail(path, entry.lines['executable'], f'{what}: executable {executable!r} not found in '
                  f'<AMENT_PREFIX_PATH>/lib/{PACKAGE} or on PATH')
        command = [found]
        ours = Path(found).parent.name == PACKAGE and Path(found).parent.parent.name == 'lib'
        program = Path(found).name
    arguments = list(_get(entry, 'arguments', list, [], path, what))      # before --ros-args
    namespace = _get(entry, 'namespace', str, '/', path, what)
    if not namespace.startswith('/'):
        _fail(path, entry.lines['namespace'], f'{what}: namespace must start with /, got {namespace!r}')
    key = node_fqn(namespace, name).lstrip('/')
    if key in seen:
        _fail(path, entry.lines['name'], f'duplicate node name {key!r} (first at line {seen[key]})')
    seen[key] = entry.lines['name']
    params_files = []
    for params_file in _get(entry, 'params_files', list, [], path, what):
        file = (path.parent / params_file).resolve()
        try:
            sections = read_params_file(file)
        except ParamsFileError as exc:
            _fail(path, entry.lines['params_files'], f'{what}: bad params file: {exc}')
        full = node_fqn(namespace, name).lstrip('/')
        if not ({name, full, '**'} & set(sections)):
            _fail(path, entry.lines['params_files'], f'{what}: {file} has no section for this node '
                  f'(sections: {", ".join(sections)})')
        params_files.append(file)
    parameters = dict(_get(entry, 'parameters', dict, {}, path, what))
    parameters.update(overrides.get(name, {}))
    if key != name:
        parameters.update(overrides.get(key, {}))        # ns/name: this node only
    remappings = {str(k): str(v) for k, v in _get(entry, 'remappings', dict, {}, path, what).items()}
    environment = {**base_env, **{str(k): str(v) for k, v in _get(entry, 'environment', dict, {}, path, what).items()}}
    return NodeSpec(
        name=name, command=command, params_files=params_files, parameters=parameters, remappings=remappings,
        arguments=arguments, environment=environment,
        respawn=_get(entry, 'respawn', bool, False, path, what),
        respawn_delay=_get(entry, 'respawn_delay', float, 1.0, path, what),
        max_respawns=_get(entry, 'max_respawns', int, 3, path, what),
        required=_get(entry, 'required', bool, False, path, what),
        after=list(_get(entry, 'after', list, [], path, what)),
        ready_timeout=_get(entry, 'ready_timeout', float, system.ready_timeout, path, what),
        namespace=namespace, line=line, enters_stop_signals=ours, program=program, module=module,
        process=_get(entry, 'process', str, '', path, what))


def _check_acyclic(spec: SystemSpec, path) -> None:
    after = {n.key: n.after for n in spec.nodes}
    state = {}

    def visit(name, chain):
        if state.get(name) == 'done':
            return
        if state.get(name) == 'visiting':
            line = next(n.line for n in spec.nodes if n.key == name)
            _fail(path, line, f'after forms a cycle: {" -> ".join(chain + [name])}')
        state[name] = 'visiting'
        for other in after[name]:
            visit(other, chain + [name])
        state[name] = 'done'

    for node in spec.nodes:
        visit(node.key, [])


