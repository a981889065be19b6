"""Full ``ros2msg`` definitions of message types, as rosbag2 stores them in MCAP schemas.

The definition of ``pkg/msg/Type`` is its .msg file followed, for every message type it uses
(recursively, each once), by a line of 80 '=', a line ``MSG: pkg/Type`` and that type's .msg
file. The .msg files come from ``<prefix>/share/<pkg>/msg/`` of the ament index
(AMENT_PREFIX_PATH, then this interpreter's prefix).
"""
from __future__ import annotations

import os
import re
import sys
from pathlib import Path

PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
              'uint32', 'int64', 'uint64', 'string', 'wstring'}
SEPARATOR = '=' * 80


class UnknownMessageType(LookupError):
    """A message type whose .msg file is in no prefix of the ament index."""


def _prefixes() -> list[Path]:
    prefixes = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    return prefixes + [Path(sys.prefix)]


def normalise(type_name: str) -> str:
    """'std_msgs/Bool' or 'std_msgs/msg/Bool' -> 'std_msgs/msg/Bool'."""
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts):
        raise UnknownMessageType(f'not a message type name: {type_name!r}')
    return '/'.join(parts)


def msg_file(type_name: str) -> Path:
    package, kind, name = normalise(type_name).split('/')
    for prefix in _prefixes():
        candidate = prefix / 'share' / package / kind / f'{name}.msg'
        if candidate.is_file():
            return candidate
    raise UnknownMessageType(f'no definition of {type_name} in {", ".join(str(p) for p in _prefixes())} '
                             '(set AMENT_PREFIX_PATH to the prefix that holds share/<package>/msg/)')


def _field_types(text: str, package: str) -> list[str]:
    """The message types the fields of a .msg text use, as 'pkg/msg/Type'."""
    used = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        tokens = line.split()
        if len(tokens) > 1 and '=' in tokens[1]:
            continue                                              # a constant
        base = re.sub(r'\[[^\]]*\]$', '', tokens[0])                # arrays
        base = re.sub(r'<=\d+$', '', base)                        # bounded strings
        if base in PRIMITIVES:
            continue
        if base == 'Header':
            base = 'std_msgs/Header'
        if '/' not in base:
            base = f'{package}/{base}'
        used.append(normalise(base))
    return used


def message_class(type_name: str):
    """The Python class of a message type ('pkg/msg/Type'), from the package's generated module."""
    import importlib

    package, kind, name = normalise(type_name).split('/')
    try:
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError) as exc:
        raise UnknownMessageType(f'{type_name}: no Python message class ({exc})') from None


def message_definition(type_name: str) -> str:
    """The full definition rosbag2 writes for ``type_name`` (see the module docstring)."""
    root = normalise(type_name)
    text = msg_file(root).read_text()
    parts, seen, queue = [text.rstrip('\n')], {root}, _field_types(text, root.split('/')[0])
    while queue:
        dependency = queue.pop(0)
        if dependency in seen:
            continue
        seen.add(dependency)
        dep_text = msg_file(dependency).read_text()
        package, _, name = dependency.split('/')
        parts.append(f'{SEPARATOR}\nMSG: {package}/{name}\n{dep_text.rstrip(chr(10))}')
        queue.extend(_field_types(dep_text, package))
    return '\n'.join(parts) + '\n'
