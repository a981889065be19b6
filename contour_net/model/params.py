"""Contour-Net parameters: one table of names, ranges and meanings, read from ROS params files.

The YAML files in ``config/`` are in the standard ROS form
(``node_name: {ros__parameters: {...}}``), so the same file serves
``--ros-args --params-file`` and the offline tools. The ranges below are the single
source of validation: the ROS node turns them into ``ParameterDescriptor`` ranges and the
core refuses out-of-range values with the same reason.
"""
from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping

import yaml

from contour_net.model.shapes import check_dims

PACKAGE = 'contour_net'


class ParameterError(ValueError):
    """A parameter value that the model cannot run with; ``name`` says which."""

    def __init__(self, name: str, reason: str):
        super().__init__(f'parameter {name!r}: {reason}')
        self.name = name
        self.reason = reason


class ParamsFileError(ValueError):
    """A params file that cannot be used; the message names the file and the problem."""


@dataclass(frozen=True)
class ParamSpec:
    """Name, type, range and meaning of one parameter.

    The Contour-Net model parameters have no default here: Table 1's values live in the params
    files of config/ only. Node settings (topics, timeouts, modes) carry a ``default``, which
    the params files of config/ repeat (a test keeps the two equal). ``runtime``: whether a
    running node takes a new value (``ros2 param set``); every other parameter is fixed at start,
    and its ROS descriptor says ``read_only`` so a ROS user sees that before trying.
    """

    name: str
    kind: type           # float, bool, int, str or list (of str)
    low: float | None = None
    high: float | None = None
    low_inclusive: bool = False
    unit: str = ''
    description: str = ''
    default: Any = None
    choices: tuple = ()
    element: type = str  # list only: str (names), int or float (one number per joint)
    runtime: bool = False  # may change while the node runs; otherwise fixed at start (ROS: read_only)

    def check(self, value: Any) -> Any:
        """Return the value converted to its type, or raise ParameterError with the reason."""
        if self.kind is bool:
            if not isinstance(value, bool):
                raise ParameterError(self.name, f'must be true or false, got {value!r}')
            return value
        if self.kind is str:
            if not isinstance(value, str):
                raise ParameterError(self.name, f'must be a string, got {value!r}')
            if self.choices and value not in self.choices:
                raise ParameterError(self.name, f'must be one of {", ".join(self.choices)}, got {value!r}')
            return value
        if self.kind is list:
            if self.element is str:
                if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) and v for v in value):
                    raise ParameterError(self.name, f'must be a list of non-empty strings, got {value!r}')
            else:
                value = self._numbers(value)
            if self.low is not None and len(value) < self.low:
                raise ParameterError(self.name, f'needs at least {self.low:g} entries, got {len(value)}')
            if self.high is not None and len(value) > self.high:
                raise ParameterError(self.name, f'takes at most {self.high:g} entries, got {len(value)}')
            return list(value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(self.name, f'must be a number, got {value!r}')
        if self.kind is int:
            if float(value) != int(value):
                raise ParameterError(self.name, f'must be an integer, got {value!r}')
            value = int(value)
        else:
            value = float(value)
            if not math.isfinite(value):
                raise ParameterError(self.name, f'must be finite, got {value!r}')
        if self.low is not None:
            if self.low_inclusive and value < self.low:
                raise ParameterError(self.name, f'must be >= {self.low:g}, got {value:g}')
            if not self.low_inclusive and value <= self.low:
                raise ParameterError(self.name, f'must be > {self.low:g}, got {value:g}')
        if self.high is not None and value > self.high:
            raise ParameterError(self.name, f'must be <= {self.high:g}, got {value:g}')
        return value

    def _numbers(self, value) -> list:
        what = 'integers' if self.element is int else 'finite numbers'
        if not isinstance(value, (list, tuple)) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value):
            raise ParameterError(self.name, f'must be a list of {what}, got {value!r}')
        if self.element is int and any(float(v) != int(v) for v in value):
            raise ParameterError(self.name, f'must be a list of {what}, got {value!r}')
        return [self.element(v) for v in value]

    def range_text(self) -> str:
        if self.choices:
            return '{' + ', '.join(self.choices) + '}'
        if self.low is None and self.high is None:
            return ''
        if self.kind is list:
            return f'{self.low:g} to {self.high:g} entries'
        left = '[' if self.low_inclusive else '('
        return f'{left}{self.low:g}, {self.high:g}]'


# T_sampling default: one sampling period (2*pi/omega_sampling = 3.14 s) plus 60 %.
# A probe that is still at the surface comes back to it within one sampling circle, so a
# full period without contact means the surface is lost; the margin covers the amplitude
# transient after the switch. See docs/MODEL.md.
CONTOUR_NET_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('gamma', float, 0.0, 1000.0, runtime=True, unit='1/s',
              description='Hopf convergence speed gamma (Table 1)'),
    ParamSpec('mu_searching', float, 0.0, 100.0, runtime=True,
              description='limit-cycle amplitude in searching mode'),
    ParamSpec('mu_sampling', float, 0.0, 100.0, runtime=True,
              description='limit-cycle amplitude in sampling mode'),
    ParamSpec('omega_searching', float, 0.0, 1000.0, runtime=True, unit='rad/s',
              description='angular frequency in searching mode'),
    ParamSpec('omega_sampling', float, 0.0, 1000.0, runtime=True, unit='rad/s',
              description='angular frequency in sampling mode'),
    ParamSpec('dt', float, 0.0, 1.0, runtime=True, unit='s',
              description='fixed forward-Euler time step (the control period)'),
    ParamSpec('s1', float, 0.0, 100.0, runtime=True,
              description='velocity scale of joint 1: d(alpha)/dt = s1 * x'),
    ParamSpec('s2', float, 0.0, 100.0, runtime=True,
              description='velocity scale of joint 2: d(beta)/dt = s2 * y'),
    ParamSpec('t_sampling', float, 0.0, 1.0e6, runtime=True, unit='s',
              description='time without contact after which sampling mode returns to searching'),
    ParamSpec('normal_phase', bool, runtime=True,
              description='set the phase after a contact so the probe leaves along the surface '
                          'normal (paper section 3.2) instead of the fixed 180 degree forward'),
    ParamSpec('search_recovery', bool, runtime=True, default=False,
              description='beyond the paper: keep hold of the object. Each step leaves 20 degrees off the '
                          'surface direction the last step measured (its chord) instead of the 180 degree '
                          'forward; a sampling circle that went a whole period without contact is back at its '
                          'last contact, where its phase goes 45 degrees on, once a period for 8 periods, '
                          'before searching'),
)

SPECS_BY_NAME = {spec.name: spec for spec in CONTOUR_NET_PARAMS}


@dataclass(frozen=True)
class ContourNetParams:
    """Validated parameters of the Hopf CPG and the Contour-Net state machine.

    No defaults for the paper's parameters: Table 1's values come from
    config/contour_net_{2d,3d}.yaml (``default_params``), the one place they are written.
    Options beyond the paper default to off, so params files written without them still load.
    """

    gamma: float
    mu_searching: float
    mu_sampling: float
    omega_searching: float
    omega_sampling: float
    dt: float
    s1: float
    s2: float
    t_sampling: float
    normal_phase: bool
    search_recovery: bool = False

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, SPECS_BY_NAME[f.name].check(getattr(self, f.name)))
        # The forward-Euler map rotates by asin(omega*dt) per step; beyond omega*dt = 1 it has
        # no limit cycle at all, so the oscillator would not oscillate as Table 1 intends.
        for name in ('omega_searching', 'omega_sampling'):
            if getattr(self, name) * self.dt >= 1.0:
                raise ParameterError(
                    name, f'{name} * dt = {getattr(self, name) * self.dt:g} must be < 1 '
                          'for the Euler-integrated oscillator to have a limit cycle')
        for name in ('mu_searching', 'mu_sampling'):
            if self.gamma * getattr(self, name) ** 2 * self.dt >= 1.0:
                raise ParameterError(
                    name, f'gamma * {name}^2 * dt = {self.gamma * getattr(self, name) ** 2 * self.dt:g}'
                          ' must be < 1, or forward Euler overshoots the amplitude')

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], source: str = 'parameters') -> 'ContourNetParams':
        unknown = sorted(set(values) - set(SPECS_BY_NAME))
        if unknown:
            raise ParamsFileError(f'{source}: unknown parameter(s) {", ".join(unknown)}; '
                                  f'known: {", ".join(SPECS_BY_NAME)}')
        missing = [name for name, spec in SPECS_BY_NAME.items() if name not in values and spec.default is None]
        if missing:
            raise ParamsFileError(f'{source}: missing parameter(s) {", ".join(missing)}')
        return cls(**dict(values))

    @classmethod
    def from_file(cls, path: str | os.PathLike, node: str = 'cpg_node') -> 'ContourNetParams':
        values = read_node_settings(path, node)
        try:
            return cls.from_mapping(values, source=str(path))
        except ParameterError as exc:
            raise ParamsFileError(f'{path}: {exc}') from exc

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def forward_rule(self) -> str:
        """How a contact event forwards the phase, in words (node logs, figure titles)."""
        if self.normal_phase:
            return 'surface-normal phase' + (' + search_recovery' if self.search_recovery else '')
        return 'search_recovery strides' if self.search_recovery else '180 degree phase'

    @property
    def sampling_period(self) -> float:
        """One turn of the sampling circle, 2 pi / omega_sampling [s]: a probe still at the surface
        meets it again within this long."""
        return 2 * math.pi / self.omega_sampling

    @property
    def sampling_radius(self) -> float:
        """Radius of the probe's circle in sampling mode, in command units (s * mu / omega)."""
        return max(self.s1, self.s2) * self.mu_sampling / self.omega_sampling


def read_params_file(path: str | os.PathLike) -> dict[str, dict[str, Any]]:
    """Read a ROS params file into ``{node_name: {param: value}}`` (safe YAML only)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParamsFileError(f'{path}: cannot read: {exc.strerror or exc}') from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ParamsFileError(f'{path}: not valid YAML: {exc}') from exc
    if not isinstance(data, dict):
        raise ParamsFileError(f'{path}: expected a mapping of node names, got {type(data).__name__}')
    nodes: dict[str, dict[str, Any]] = {}
    for node, body in data.items():
        if not isinstance(body, dict) or set(body) != {'ros__parameters'} \
                or not isinstance(body['ros__parameters'], dict):
            raise ParamsFileError(f'{path}: node {node!r} must hold exactly one key '
                                  "'ros__parameters' with a mapping of parameters")
        nodes[str(node).lstrip('/')] = dict(body['ros__parameters'])
    return nodes


def read_node_settings(path: str | os.PathLike, node: str) -> dict[str, Any]:
    nodes = read_params_file(path)
    if node not in nodes:
        raise ParamsFileError(f'{path}: no section for node {node!r} (found: {", ".join(nodes) or "none"})')
    return nodes[node]


def config_dir() -> Path:
    """The package's config/ folder: installed share/ (ament index or prefix) or the source tree."""
    candidates = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / 'share' / PACKAGE / 'config')
    candidates.append(Path(__file__).resolve().parents[2] / 'config')     # the source tree
    candidates.append(Path(sys.prefix) / 'share' / PACKAGE / 'config')
    for candidate in candidates:
        if (candidate / 'contour_net_2d.yaml').is_file():
            return candidate
    raise FileNotFoundError('contour_net config/ not found; looked in: '
                            + ', '.join(str(c) for c in candidates))


def default_params(dims: int) -> ContourNetParams:
    """Table 1 of the paper, 2D or 3D column, from config/contour_net_<dims>d.yaml."""
    check_dims(dims)
    return ContourNetParams.from_file(config_dir() / f'contour_net_{dims}d.yaml')
