"""The imports between the project's modules, read from the source (ast), and the layering rules.

Every import counts, also those inside functions: a lazy import still loads its module when
the function runs. ``test_layers.py`` checks the rules; run as a script it prints the graph and
draws docs/figures/import_graph.png (docs/ARCHITECTURE.md):

    .venv/bin/python test/import_graph.py [--png docs/figures/import_graph.png]
"""
from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ('contour_net', 'sim_bridge')

# The layers, bottom first, each the rooms (package prefixes) it holds: a module's layer is where
# it lives, the most specific prefix deciding (sim_bridge's node shells sit above its worlds).
# Imports may only point down or sideways within a layer; a module in no layer is a violation.
LAYERS = (
    ('model', ('contour_net.model', 'contour_net.stop_signals')),
    ('recognition and hardware', ('contour_net.recognition', 'contour_net.hardware')),
    ('worlds', ('sim_bridge',)),
    ('offline engine', ('contour_net.experiments',)),
    ('node shells', ('contour_net.nodes', 'sim_bridge.sim_node', 'sim_bridge.emulator_node')),
    ('tools', ('contour_net.system', 'contour_net.bag', 'contour_net.cli', 'contour_net.__main__')),
)
LAYER_NAMES = tuple(name for name, _ in LAYERS)
ROS_FREE = LAYER_NAMES[:4]                      # the core, the worlds and the engine must not need ROS
# Sideways within a layer, two rooms that must not lean on each other.
APART = (('contour_net.recognition', 'contour_net.hardware'),)
# What runs on the real antenna: it must never load the simulator.
ROBOT_PATH = ('contour_net.model', 'contour_net.recognition', 'contour_net.hardware', 'contour_net.nodes')
# The emulated servo bus is test equipment for the driver: it must share none of the driver's code.
TEST_EQUIPMENT = ('sim_bridge.dynamixel_emulator', 'sim_bridge.emulator_node')
DRIVER = ('contour_net.hardware', 'contour_net.nodes.dynamixel_node', 'dynamixel_sdk', 'serial')
SIMULATOR = ('pybullet', 'sim_bridge')
ROS = ('rclpy', 'std_msgs', 'sensor_msgs', 'geometry_msgs', 'diagnostic_msgs', 'visualization_msgs', 'std_srvs',
       'rosgraph_msgs', 'rcl_interfaces', 'builtin_interfaces', 'rosidl_runtime_py')


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ''
    base = module.split('.') if is_package else module.split('.')[:-1]
    base = base[:len(base) - (node.level - 1)]
    return '.'.join(base + ([node.module] if node.module else []))


def imports_of(path: Path) -> set:
    """Every module ``path`` imports (absolute names; ``from X import y`` gives X and X.y)."""
    module = module_name(path)
    tree = ast.parse(path.read_text(), filename=str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, path.name == '__init__.py', node)
            found.add(target)
            found.update(f'{target}.{alias.name}' for alias in node.names)
    return found


def project_graph() -> dict:
    """{module: set of imported names}, for every module of the project's packages."""
    graph = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob('*.py')):
            graph[module_name(path)] = imports_of(path)
    return graph


def internal_edges(graph: dict) -> dict:
    """{module: set of project modules it imports} (``from pkg import mod`` resolved to pkg.mod)."""
    return {module: {name for name in names if name in graph} for module, names in graph.items()}


def reachable(graph: dict, start: str) -> set:
    """The project modules ``start`` loads, itself and its packages' __init__ included."""
    edges = internal_edges(graph)
    seen, todo = set(), [start]
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        seen.add(module)
        parts = module.split('.')
        todo += ['.'.join(parts[:i]) for i in range(1, len(parts))]      # parent packages run first
        todo += sorted(edges.get(module, ()))
    return seen


def _within(name: str, prefixes) -> bool:
    return any(name == p or name.startswith(p + '.') for p in prefixes)


def layer_of(module: str) -> str | None:
    """The layer whose room holds ``module`` (the longest matching prefix), None if none does."""
    best, best_length = None, -1
    for name, prefixes in LAYERS:
        for prefix in prefixes:
            if _within(module, (prefix,)) and len(prefix) > best_length:
                best, best_length = name, len(prefix)
    return best


def _rank(module: str) -> int:
    """The index of its layer, bottom first; the two top-level packages' own __init__ at the bottom."""
    return 0 if module in PACKAGES else LAYER_NAMES.index(layer_of(module))


def violations(graph: dict) -> list:
    """Every module in no layer and every import that breaks a layering rule, as a sentence."""
    found = [f'{module} is in no layer (move it into a room of LAYERS, or name its room there)'
             for module in sorted(graph) if module not in PACKAGES and layer_of(module) is None]
    placed = {module for module in graph if module in PACKAGES or layer_of(module) is not None}
    for start in sorted(m for m in graph if _within(m, ROBOT_PATH)):
        for module in sorted(reachable(graph, start)):
            found += [f'{start} loads {module}, which imports {name} (what runs on the robot must not load '
                      f'the simulator)' for name in sorted(graph.get(module, ())) if _within(name, SIMULATOR)]
    for start in TEST_EQUIPMENT:
        for module in sorted(reachable(graph, start)):
            found += [f'{start} loads {module}, which imports {name} (the emulator must not share the driver\'s '
                      f'code)' for name in sorted(graph.get(module, ())) if _within(name, DRIVER)]
    for start in sorted(placed):
        if start in PACKAGES or layer_of(start) in ROS_FREE:
            for module in sorted(reachable(graph, start)):
                found += [f'{start} loads {module}, which imports {name} (the core, the worlds and the engine '
                          f'must not need ROS)' for name in sorted(graph.get(module, ())) if _within(name, ROS)]
    for module, targets in sorted(internal_edges(graph).items()):
        if module not in placed:
            continue
        found += [f'{module} ({layer_of(module)}) imports {target} ({layer_of(target)}), a layer above it'
                  for target in sorted(targets & placed) if _rank(target) > _rank(module)]
        for a, b in APART:
            for one, other in ((a, b), (b, a)):
                if _within(module, (one,)):
                    found += [f'{module} imports {target}: {one} and {other} stand side by side, neither '
                              f'leans on the other' for target in sorted(targets) if _within(target, (other,))]
    return sorted(set(found))


def draw(graph: dict, path: Path) -> None:
    """The module graph in three bands (core at the bottom), an arrow per import, to a PNG."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    edges = internal_edges(graph)
    modules = sorted(m for m in graph if '.' in m and not m.endswith('__main__')
                     and not (ROOT / m.replace('.', '/')).is_dir())          # rooms' own __init__s: empty
    bands = list(LAYER_NAMES)
    rows = {band: [m for m in modules if layer_of(m) == band] for band in bands}
    position = {}
    for level, band in enumerate(bands):
        members = rows[band]
        per_row = 9
        for i, module in enumerate(members):
            sub_row, column = divmod(i, per_row)
            position[module] = (column + 0.5 * (sub_row % 2), level * 2.2 + sub_row * 0.7)
    fig, ax = plt.subplots(figsize=(16, 12))
    colours = dict(zip(bands, ('#d8ecd8', '#d0ecec', '#dde6f5', '#f3f0c8', '#f5e3d0', '#eadcf2')))
    for module, targets in edges.items():
        if module not in position:
            continue
        for target in targets:
            if target in position and target != module and target not in PACKAGES:
                (x0, y0), (x1, y1) = position[module], position[target]
                upward = _rank(target) > _rank(module)
                bend = 0.35 if abs(y1 - y0) < 0.8 else 0.05       # arcs between neighbours of one band
                ax.annotate('', xy=(x1, y1), xytext=(x0, y0),
                            arrowprops=dict(arrowstyle='->', color='red' if upward else '0.55', lw=1.4 if upward else 0.5,
                                            alpha=0.9 if upward else 0.45, shrinkA=9, shrinkB=9,
                                            connectionstyle=f'arc3,rad={bend}'))
    for module, (x, y) in position.items():
        short = module.replace('contour_net.', '').replace('sim_bridge.', '')
        ax.text(x, y, short, ha='center', va='center', fontsize=7,
                bbox=dict(boxstyle='round,pad=0.25', fc=colours[layer_of(module)], ec='0.5', lw=0.5))
    for level, band in enumerate(bands):
        ax.text(-1.5, level * 2.2 + 0.35, band.replace(' (', '\n('), va='center', ha='center', fontsize=9, weight='bold')
    ax.set_xlim(-2.4, 9.5)
    ax.set_ylim(-0.8, 2.2 * len(bands) + 0.2)
    ax.axis('off')
    ax.set_title('contour_net: module imports, from importer to imported (an arrow up a layer would be red)',
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--png', default=str(ROOT / 'docs' / 'figures' / 'import_graph.png'))
    args = parser.parse_args()
    graph = project_graph()
    for module, targets in sorted(internal_edges(graph).items()):
        print(f'{module} -> {", ".join(sorted(t for t in targets if t != module)) or "-"}')
    problems = violations(graph)
    print('\n'.join(problems) if problems else 'layering: no import points the wrong way')
    draw(graph, Path(args.png))
    print(f'figure: {args.png}')
    return 1 if problems else 0


if __name__ == '__main__':
    sys.exit(main())
