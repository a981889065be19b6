"""A component container: several nodes in one process, on one executor
(``python -m contour_net.system.container GROUP.json``; the supervisor runs it for a ``process:``
group or ``up --compose``).

ROS 2's composition, for rclpy: each node is still its own ``Node``, with its own name, namespace,
parameters and remappings (its ``--ros-args`` given to it alone as ``cli_args``, the global ones
not used), and only the process and the executor are shared. Nodes of one process on one context
share one DDS participant, whose messages to each other never leave it, so a lock-stepped frame
costs callbacks, not round trips between processes (docs/BENCHMARKS.md).

The group file (written by the supervisor) is JSON: ``{"group": NAME, "nodes": [{"key": "ns/name",
"module": MODULE, "arguments": [...], "ros_args": [...]}, ...]}``, nodes in the order to build them
(each after those it starts ``after``). A module composes if it names its node in ``COMPONENT``
(contour_net.nodes.node_shell.component_of). The process follows a node process's rules
(node_shell.run_nodes): a stop at any moment exits 0 with every node destroyed (last built first);
a refused node exits 2 naming it; a callback that raises takes the group down (exit 1) and the
line ``FAULT_MARK node: error`` says which node it was, for the supervisor to repeat.
"""
from __future__ import annotations

import importlib
import json
import sys

# The line a group prints when one of its nodes raised, before its traceback: the supervisor reads it.
FAULT_MARK = 'contour_net.container: node fault:'


def component(module: str):
    """The ``COMPONENT`` a module names (ValueError when it names none: it cannot be composed)."""
    loaded = importlib.import_module(module)
    found = getattr(loaded, 'COMPONENT', None)
    if found is None:
        raise ValueError(f'{module} names no COMPONENT: it runs only as a process of its own')
    return found


def builders(group: dict) -> list:
    """A NodeBuilder per node of the group: its component with its own ``--ros-args`` only."""
    from contour_net.nodes.node_shell import NodeBuilder

    made = []
    for entry in group['nodes']:
        build = component(entry['module'])
        cli_args = ['--ros-args', *entry['ros_args']]

        def make(build=build, arguments=entry['arguments'], cli_args=cli_args):
            return build(arguments, cli_args=cli_args, use_global_arguments=False)
        made.append(NodeBuilder(entry['key'], make, getattr(build, 'refusals', ()),
                                getattr(build, 'runs_beside', False)))
    return made


def _report(name: str, error: BaseException) -> None:
    print(f'{FAULT_MARK} {name.lstrip("/")}: {type(error).__name__}: {error}', file=sys.stderr, flush=True)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print('usage: python -m contour_net.system.container GROUP.json', file=sys.stderr)
        return 2
    try:           # the supervisor holds the stop signals while this imports: they wait for run_nodes
        with open(argv[0]) as f:
            group = json.load(f)
        made = builders(group)
    except (OSError, ValueError, KeyError, ImportError) as exc:
        print(f'[{argv[0]}] cannot compose: {exc}', file=sys.stderr, flush=True)
        return 2
    from contour_net.nodes.node_shell import NodeFault, run_nodes
    try:
        return run_nodes(made, args=[], on_fault=_report)
    except NodeFault:
        import traceback
        traceback.print_exc()
        return 1


if __name__ == '__main__':
    raise SystemExit(main())
