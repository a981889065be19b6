"""A pair of feelers: two antennae on one head, coordinated (beyond the paper).

The paper's first sentence models "a pair of insectoid feelers" and its conclusion leaves "two
or more antennae including mutual coordination" for later. Here each head carries a left and a
right antenna (``HEAD_PAIR``): each has its own base on the head and turns outward by its own
yaw, and the right one is the mirror image of the left (``AntennaModel(mirror=True)``: its
joint 1 turns outward for positive alpha), so one Contour-Net controller and one shape model
serve both, and a mirrored scene gives mirrored traces. docs/MODEL.md, "A pair of feelers",
says how the mounts were chosen.

``PairCoordinator`` runs one controller row per antenna (row 2h is head h's left antenna, 2h + 1
its right) and couples them, after ``respond`` and before ``advance``, only through the
velocity commands: a contact event forwards the phase of its own antenna once, as for a single
antenna, whatever the coordination. An antenna knows of its partner only what the partner said
of itself at the step before (``PartnerStates``: joints, command, latest touch), so the same
``AntennaCoupling`` couples two cpg_nodes over a topic as it couples the rows here. The modes
(``COORDINATION_MODES``):

- ``independent``: two Contour-Net CPGs, each on its own contact (the baseline; nothing stops
  the shafts from meeting);
- ``attention``: contact-induced attention, as in the stick insect, where one antenna's touch
  changes the other's movement (Krause & Duerr 2012): an antenna that searches drifts, at
  ``attention_speed``, towards the latest contact point of the other one (through its own
  kinematics), so both sample the object soon; while it samples the coupling is off;
- ``attention_beside``: the same, but towards that point moved by the two bases' offset, so
  the antennae reach the object side by side, each on its own side of the touched region;
- ``territory``: each antenna keeps to its own side of a vertical plane through the head's
  centre, set between the two shafts at the start (``territory_walls``): no guard on the other
  shaft is needed, for two half-spaces TERRITORY_MARGIN deep cannot hold shafts that meet.

The attention modes also keep the shafts apart: within ``shaft_guard`` of the other shaft (where
the partner's last command takes it) an antenna's command loses the part that would bring them
closer (it slides along the other one), and a move that would still end half-way to
``SHAFT_CLEARANCE`` is held back for the period, so no head's shafts come within the clearance.

On a head whose shafts stop each other (``shafts='obstacles'``, a real head's) each antenna, in
any mode, tells a contact with its partner's shaft from one with the object by what the two said
of the step before (``AntennaCoupling.partner_touches``): that contact is none to its CPG, so it
is no event, no forward and never a sample.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields

import numpy as np

from contour_net.model.antenna import DEFAULT_LENGTH, AntennaModel
from contour_net.model.controller import ContourNetController, StepOutput
from contour_net.model.params import (ParameterError, ParamsFileError, ParamSpec,
                                     read_node_settings)

SIDES = ('left', 'right')


# How a head's antennae are named on ROS (msg_docs/README.md, "A head of two antennae"): each
# antenna's topics under its side's namespace and its joints prefixed with its side. The side ''
# is the single antenna, named as ever. One home for the convention every node of a head uses.
def topic_prefix(side: str) -> str:
    """'left/' for the left antenna's topics (left/antenna/contact, ...); '' for a single antenna."""
    return f'{side}/' if side else ''


def side_joint_names(side: str, joint_names) -> list:
    """The antenna's joints as a head names them: left_alpha, left_beta; unchanged for a single antenna."""
    return [f'{side}_{name}' for name in joint_names] if side else list(joint_names)


def side_node(side: str, name: str) -> str:
    """The node ``name`` in the side's namespace (/left/cpg_node), where ``name`` is a plain name;
    a full name, an empty one or a single antenna's: ``name`` itself."""
    return f'/{side}/{name}' if side and name and '/' not in name else name
# The bases sit this far either side of the head's centre, each antenna turned this far outward:
# the smallest of the suggested +-2-4 units and 15-30 degrees with which both antennae reach every
# point of section 3.3's object space within their joint limits and length (docs/MODEL.md).
MOUNT_OFFSET = 2.0
MOUNT_YAW = math.radians(15.0)
# Two shafts whose closest distance is below this touch (each antenna ~0.5 units thick): a crossing.
SHAFT_CLEARANCE = 1.0
# What a pair world does with two shafts within the clearance: let them pass through each other
# (counted: studies) or stop both, as a real head's rods stop each other (sim_bridge.pair_world).
SHAFT_RULES = ('pass_through', 'obstacles')


def _yaw(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Mount:
    """Where an antenna sits on the head: its base (head frame), outward yaw, and mirroring."""

    base: tuple
    yaw: float
    mirror: bool = False

    def antenna(self, length: float = DEFAULT_LENGTH) -> AntennaModel:
        """The antenna's kinematics from its base, in the head frame (one object per mount and length)."""
        return _mounted_antenna(self, float(length))

    def own_frame(self, points: np.ndarray) -> np.ndarray:
        """Head-frame points (N, 3) as this antenna sees them: from its base, turned back by its
        yaw, and mirrored for a mirrored antenna, so its scans look like a single antenna's."""
        own = (np.asarray(points, float) - np.asarray(self.base, float)) @ _yaw(self.yaw)
        if self.mirror:
            own = own * np.array([1.0, -1.0, 1.0])
        return own

    def shaft(self, joints: np.ndarray, length: float = DEFAULT_LENGTH):
        """(base (N, 3), tip (N, 3)) of the shafts at ``joints`` (N, 2), head frame."""
        base = np.asarray(self.base, float)
        return np.broadcast_to(base, (len(joints), 3)), self.antenna(length).tip(base, np.asarray(joints, float))


@functools.lru_cache(maxsize=64)
def _mounted_antenna(mount: Mount, length: float) -> AntennaModel:
    return AntennaModel(length=length, head_rotation=_yaw(mount.yaw), mirror=mount.mirror)


HEAD_PAIR = (Mount((0.0, MOUNT_OFFSET, 0.0), MOUNT_YAW),
             Mount((0.0, -MOUNT_OFFSET, 0.0), -MOUNT_YAW, mirror=True))


def segment_distance(p0, p1, q0, q1) -> np.ndarray:
    """(N,) closest distance between segments p0-p1 and q0-q1 (each (N, 3)).

    Minimises |p0 + s (p1 - p0) - q0 - t (q1 - q0)| over s, t in [0, 1]: the unconstrained
    minimum in s is clamped, t follows from it and is clamped, and s is found again for a
    clamped t. Shafts have length > 0, so neither segment is a point."""
    p0, p1, q0, q1 = (np.asarray(v, float) for v in (p0, p1, q0, q1))
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.einsum('ij,ij->i', d1, d1)
    e = np.einsum('ij,ij->i', d2, d2)
    b = np.einsum('ij,ij->i', d1, d2)
    c = np.einsum('ij,ij->i', d1, r)
    f = np.einsum('ij,ij->i', d2, r)
    denom = a * e - b * b
    parallel = denom <= 1e-12 * a * e
    with np.errstate(divide='ignore', invalid='ignore'):
        s = np.where(parallel, 0.0, np.clip((b * f - c * e) / np.where(parallel, 1.0, denom), 0.0, 1.0))
    t = (b * s + f) / e
    below, above = t < 0.0, t > 1.0
    s = np.where(below, np.clip(-c / a, 0.0, 1.0), np.where(above, np.clip((b - c) / a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    gap = (p0 + s[:, None] * d1) - (q0 + t[:, None] * d2)
    return np.linalg.norm(gap, axis=1)


def shaft_distance(joints: np.ndarray, mounts=HEAD_PAIR, length: float = DEFAULT_LENGTH) -> np.ndarray:
    """(H,) closest distance between the two shafts of each head, joints (2H, 2) in row order.

    ``segment_distance`` for two shafts of one length from fixed bases: with unit directions u, v
    and r = base_left - base_right, |d1|^2 = |d2|^2 = L^2 and only u.v, u.r and v.r vary (the
    world asks this every step of every head)."""
    joints = np.asarray(joints, float)
    return shaft_distance_along(mounts[0].antenna(length).direction(joints[0::2]),
                                mounts[1].antenna(length).direction(joints[1::2]), mounts, length)


def shaft_distance_along(u: np.ndarray, v: np.ndarray, mounts=HEAD_PAIR, length: float = DEFAULT_LENGTH) -> np.ndarray:
    """``shaft_distance`` for shafts along unit vectors u (left, (H, 3)) and v (right): a world
    that keeps its shafts' directions (AntennaWorld.directions) does not compute them again.

    With r = base_left - base_right and points base + s L u, base + t L v, everything is in
    u.v, u.r and v.r: the clamped minimiser of ``segment_distance`` in those, and the squared
    gap |r|^2 + L^2 (s^2 + t^2 - 2 s t u.v) + 2 L (s u.r - t v.r) without a 3-vector per head."""
    r = _base_offset(mounts)
    L = float(length)
    uv = np.einsum('ij,ij->i', u, v)
    ur, vr = u @ r, v @ r
    sine2 = 1.0 - uv * uv
    parallel = sine2 <= 1e-12
    if np.count_nonzero(parallel):      # (every numpy call counts here: the world asks each step)
        sine2[parallel] = np.inf        # s = 0
    s = (uv * vr - ur) / (L * sine2)
    _unit_interval(s)
    t = uv * s + vr / L
    below, above = t < 0.0, t > 1.0
    if np.count_nonzero(below):
        s[below] = _unit_interval(-ur[below] / L)
    if np.count_nonzero(above):
        s[above] = _unit_interval(uv[above] - ur[above] / L)
    _unit_interval(t)
    gap2 = r @ r + L * L * (s * s + t * t - 2.0 * s * t * uv) + 2.0 * L * (s * ur - t * vr)
    return np.sqrt(np.maximum(gap2, 0.0, out=gap2), out=gap2)


def _unit_interval(x: np.ndarray) -> np.ndarray:
    """x clipped to [0, 1] in place (np.clip costs several times two ufuncs on small arrays)."""
    np.maximum(x, 0.0, out=x)
    return np.minimum(x, 1.0, out=x)


@functools.lru_cache(maxsize=16)
def _base_offset(mounts) -> np.ndarray:
    return np.subtract(mounts[0].base, mounts[1].base)


COORDINATION_MODES = ('independent', 'territory', 'attention', 'attention_beside')
# territory: each shaft keeps this far on its own side of the head's dividing plane, so two shafts
# are never closer than twice it (SHAFT_CLEARANCE, with a hair for rounding).
TERRITORY_MARGIN = 0.5 * SHAFT_CLEARANCE * 1.01
# The dividing plane's azimuths tried at the start (radians either side of straight ahead).
_WALL_AZIMUTHS = np.linspace(-math.pi / 3, math.pi / 3, 1201)


def territory_walls(joints: np.ndarray, mounts=HEAD_PAIR, length: float = DEFAULT_LENGTH):
    """(H, 3) unit normals (pointing to the left antenna's side) of each head's dividing plane: the
    vertical plane through the head's centre that leaves the most room to both shafts at ``joints``
    (2H, 2); and (H,) that room (the smaller of the two shafts' distances to it).

    Both bases lie on the head's y axis, either side of the centre, so every such plane has one base
    on each side; of the planes, the one whose nearest shaft end is farthest away."""
    joints = np.asarray(joints, float)
    normals = np.stack([-np.sin(_WALL_AZIMUTHS), np.cos(_WALL_AZIMUTHS), np.zeros_like(_WALL_AZIMUTHS)], axis=1)
    room = np.full((len(joints) // 2, len(_WALL_AZIMUTHS)), np.inf)
    for side, sign in ((0, 1.0), (1, -1.0)):
        base, tips = mounts[side].shaft(joints[side::2], length)
        for end in (base, tips):
            room = np.minimum(room, sign * end @ normals.T)
    best = room.argmax(axis=1)
    return normals[best], room[np.arange(len(best)), best]

PAIR_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('coordination', str, default='attention_beside', choices=COORDINATION_MODES,
              description='how the two antennae of a head are coupled: independent (two CPGs), attention (the '
                          'searching one drifts to the other\'s latest contact), attention_beside (to beside it), '
                          'territory (each keeps to its side of a plane through the head\'s centre)'),
    ParamSpec('attention_speed', float, 0.0, 2.0, low_inclusive=True, unit='rad/s', default=0.25,
              description='how fast a searching antenna drifts towards its target (Table 1\'s searching speed)'),
    ParamSpec('shaft_guard', float, SHAFT_CLEARANCE, 20.0, default=2.0,
              description='coupled modes: within this distance of the other shaft an antenna slides along it instead '
                          'of closing in (above SHAFT_CLEARANCE by several periods\' motion of a tip)'),
    ParamSpec('shafts', str, default='pass_through', choices=SHAFT_RULES,
              description='what the head\'s shafts do to each other, as each CPG knows it: pass_through (studies), or '
                          'obstacles (a real head\'s): a contact where the partner\'s shaft stopped this one is no '
                          'contact to the CPG (no event, no forward, never a sample), told by the geometry'),
)
PAIR_SPECS = {spec.name: spec for spec in PAIR_PARAMS}


@dataclass(frozen=True)
class PairParams:
    """Validated coordination of a head's two antennae (``PAIR_PARAMS``; config/pair_3d.yaml)."""

    coordination: str = 'attention_beside'
    attention_speed: float = 0.25
    shaft_guard: float = 2.0
    shafts: str = 'pass_through'

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, PAIR_SPECS[f.name].check(getattr(self, f.name)))

    @classmethod
    def from_file(cls, path) -> 'PairParams':
        """The ``pair`` section of a params file (config/pair_3d.yaml); unknown names refused."""
        values = read_node_settings(path, 'pair')
        unknown = sorted(set(values) - set(PAIR_SPECS))
        if unknown:
            raise ParamsFileError(f'{path}: unknown pair parameter(s) {", ".join(unknown)}; known: '
                                  f'{", ".join(PAIR_SPECS)}')
        try:
            return cls(**values)
        except ParameterError as exc:
            raise ParamsFileError(f'{path}: {exc}') from exc

    @property
    def hears_partner(self) -> bool:
        """Whether each antenna needs its partner's state: to couple with it, or to tell its touches."""
        return self.coordination != 'independent' or self.shafts == 'obstacles'


@dataclass
class PartnerStates:
    """What antennae say of themselves each step, row by row: what a partner hears one step later.

    Over ROS this is each cpg_node's ``antenna/coordination`` message (msg_docs/README.md); the
    offline pair passes it from row to row the same way, so the two runs are one run. NaN where
    nothing has been said yet (before an antenna's first step, or its first touch)."""

    joints: np.ndarray                 # (N, 2) its joints at that step
    velocity: np.ndarray               # (N, 2) the command it sent for that step
    touch: np.ndarray                  # (N, 3) its latest contact event point (head frame)

    @classmethod
    def unheard(cls, n: int) -> 'PartnerStates':
        return cls(np.full((n, 2), np.nan), np.full((n, 2), np.nan), np.full((n, 3), np.nan))

    def swapped(self) -> 'PartnerStates':
        """Row r gets row r ^ 1's state: what each antenna of a head hears of the other."""
        order = np.arange(len(self.joints)) ^ 1
        return PartnerStates(self.joints[order], self.velocity[order], self.touch[order])


class AntennaCoupling:
    """The coupled modes for rows of antennae, each on its own side (``sides``: 0 left, 1 right),
    knowing its own joints and what its partner said at the previous step (``PartnerStates``)
    and nothing else: so two cpg_nodes on two computers coordinate as the offline pair does
    (PairCoordinator). One step's delay is the price of that.

    - attention: a searching antenna drifts towards its partner's latest touch (or beside it);
    - the guard (attention modes): the partner is where its last command takes it; within
      ``shaft_guard`` of that shaft an antenna's command loses the part that closes in, and a
      move that would still end half-way to SHAFT_CLEARANCE is held back;
    - territory: the dividing plane is set from both antennae's first poses, once the partner's
      first one is heard (``territory_walls``); each antenna keeps its tip TERRITORY_MARGIN off it.

    Split as the controller is: ``prepare`` takes the step's joints and what was heard, and does
    all that does not depend on the controller's output (a cpg_node calls it once the frame's
    joint state is in, before the contact); ``command`` bends the controller's velocity, the
    little left on the contact-to-command path.
    """

    def __init__(self, pair: PairParams, sides, dt: float, mounts=HEAD_PAIR, length: float = DEFAULT_LENGTH):
        self.pair, self.dt = pair, float(dt)
        self.sides = np.asarray(sides, dtype=np.int64)
        if not np.isin(self.sides, (0, 1)).all():
            raise ValueError(f'sides are 0 (left) or 1 (right), got {self.sides.tolist()}')
        self.n = len(self.sides)
        self.mounts, self.length = tuple(mounts), float(length)
        self.models = [mount.antenna(length) for mount in self.mounts]
        self.side_rows = [np.flatnonzero(self.sides == side) for side in (0, 1)]
        self.first_joints = np.full((self.n, 2), np.nan)    # territory: each antenna's first pose
        self.walls = np.full((self.n, 3), np.nan)           # territory: each row's dividing plane, once set
        self.prepared = None                                # this step's part of the work done ahead
        self._left = None                                   # _left_rows, for the last row count asked

    def expected_joints(self, joints: np.ndarray, velocity: np.ndarray, partners: bool = False) -> np.ndarray:
        """(N, 2) where each row's ``velocity`` takes it from ``joints`` if nothing blocks it; with
        ``partners``, rows of each row's partner (the other side's kinematics)."""
        expected = np.empty((self.n, 2))
        for side, rows in enumerate(self.side_rows):
            model = self.models[1 - side if partners else side]
            expected[rows] = model.moved(joints[rows], velocity[rows], self.dt)
        return expected

    def prepare(self, joints: np.ndarray, heard: PartnerStates) -> None:
        """This step's joints (N, 2) and what each antenna heard: all the work the controller's
        output does not change."""
        joints = np.asarray(joints, float)
        if self.pair.coordination == 'independent':
            self.prepared = {}
        elif self.pair.coordination == 'territory':
            self.prepared = self._prepare_territory(joints, heard)
        else:
            self.prepared = self._prepare_attention(joints, heard)

    def command(self, velocity: np.ndarray, sampling: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The coupled commands (N, 2) for the controller's ``velocity`` at the prepared step,
        and which rows the coupling held back or bent."""
        if self.prepared is None:
            raise RuntimeError('AntennaCoupling.command before prepare: the step\'s joints are not known')
        prepared, self.prepared = self.prepared, None
        if self.pair.coordination == 'independent':
            return velocity, np.zeros(self.n, dtype=bool)
        if self.pair.coordination == 'territory':
            return self._keep_to_territory(velocity, prepared)
        return self._guard(velocity + np.where(sampling[:, None], 0.0, prepared['drift']), prepared)

    def partner_touches(self, own: PartnerStates, heard: PartnerStates) -> np.ndarray:
        """(N,) whether each row's contact of this step is its partner's shaft, not the object:
        the pair world's rule (sim_bridge.pair_world, 'obstacles'), worked out from what the two
        said of the step before (``own``, and ``heard`` from the partner: joints and command).
        The world stops both antennae where their shafts would end the step within
        SHAFT_CLEARANCE and closer than they began; either may also have been stopped by the
        object, so each end the step could have had is tried: each antenna moved by its command or
        not moved, but not both unmoved (where they began). False where the partner is unheard."""
        moved_own = self.expected_joints(own.joints, own.velocity)
        moved_partner = self.expected_joints(heard.joints, heard.velocity, partners=True)
        ends = self._distance(np.concatenate([moved_own, moved_own, own.joints, own.joints]),
                              np.concatenate([moved_partner, heard.joints, moved_partner, heard.joints]))
        ends = ends.reshape(4, self.n)
        with np.errstate(invalid='ignore'):
            return ((ends[:3] < SHAFT_CLEARANCE) & (ends[:3] < ends[3])).any(axis=0)

    # -- the two shafts of a row's head, its own and its partner's --------------------------------
    def _head_rows(self, own: np.ndarray, partner: np.ndarray) -> np.ndarray:
        """(2M, 2) joints in head row order (left, right) for each row and its partner: own and
        partner (M, 2) for every row repeated M / N times."""
        left = self._left_rows(len(own))
        both = np.empty((2 * len(own), 2))
        both[0::2] = np.where(left, own, partner)
        both[1::2] = np.where(left, partner, own)
        return both

    def _left_rows(self, m: int) -> np.ndarray:
        """(M, 1) whether each of M rows (the N rows repeated) is a left antenna's."""
        if self._left is None or len(self._left) != m:
            self._left = np.tile(self.sides, m // max(1, self.n))[:, None] == 0
        return self._left

    def _distance(self, own: np.ndarray, partner: np.ndarray, rows=None) -> np.ndarray:
        """Each row's shaft distance to its partner's (those of ``rows`` where given):
        ``shaft_distance`` with both antennae's kinematics at hand."""
        left = self._left_rows(len(own)) if rows is None else self._left_rows(self.n)[rows]
        u = self.models[0].direction(np.where(left, own, partner))
        v = self.models[1].direction(np.where(left, partner, own))
        return shaft_distance_along(u, v, self.mounts, self.length)

    # -- attention and the guard ------------------------------------------------------------------
    def _prepare_attention(self, joints: np.ndarray, heard: PartnerStates) -> dict:
        """Each row's drift towards its partner's latest touch (applied only while it searches),
        and the shaft distance to where the partner goes now, with its gradient."""
        dt, n, h = self.dt, self.n, 1e-6
        drift = np.zeros((n, 2))
        heard_touch = np.isfinite(heard.touch).all(axis=1)
        for side, rows in enumerate(self.side_rows):
            rows = rows[heard_touch[rows]]
            if not len(rows):
                continue
            target = heard.touch[rows]
            if self.pair.coordination == 'attention_beside':     # beside it: moved by the bases' offset
                target = target + np.subtract(self.mounts[side].base, self.mounts[1 - side].base)
            model = self.models[side]
            gap = model.clamp(model.pointing_at(target - np.asarray(self.mounts[side].base))) - joints[rows]
            norm = np.sqrt(np.einsum('ij,ij->i', gap, gap))
            speed = np.minimum(self.pair.attention_speed, norm / dt)   # stop at the target
            moving = norm > 0
            drift[rows[moving]] = gap[moving] / norm[moving, None] * speed[moving, None]
        partner_now = heard.joints + dt * heard.velocity       # NaN (no guard) until the partner is heard
        # the distance now and its two finite differences in one call
        distances = self._distance(np.concatenate([joints, joints + [h, 0.0], joints + [0.0, h]]),
                                   np.concatenate([partner_now, partner_now, partner_now]))
        now = distances[:n]
        gradient = np.stack([distances[n:2 * n] - now, distances[2 * n:] - now], axis=1) / h
        return {'joints': joints, 'drift': drift, 'now': now, 'gradient': gradient,
                'partner_next': partner_now + dt * heard.velocity,
                'partner_reach': self.length * dt * np.abs(heard.velocity).sum(axis=1)}

    def _guard(self, velocity: np.ndarray, prepared: dict):
        dt, guard = self.dt, self.pair.shaft_guard
        now, gradient = prepared['now'], prepared['gradient']
        close = now < guard
        slide = np.zeros(self.n, dtype=bool)
        if close.any():
            approach = np.einsum('ij,ij->i', gradient, velocity)
            norm2 = np.einsum('ij,ij->i', gradient, gradient)
            slide = close & (approach < 0) & (norm2 > 0)
            if slide.any():
                velocity = velocity.copy()
                velocity[slide] -= (approach[slide] / norm2[slide])[:, None] * gradient[slide]
        # The move is held if it would end within the floor. No point of a shaft moves further than
        # length * (|d alpha| + |d beta|) in a step (|du| <= |d alpha| cos beta + |d beta|), so a head
        # whose shafts are that much beyond the floor cannot reach it, and the distance after the move
        # is worked out only for the others (most steps, none: the contact path is spared the call).
        floor = 0.5 * (guard + SHAFT_CLEARANCE)
        reach = self.length * dt * np.abs(velocity).sum(axis=1) + prepared['partner_reach']
        near = now - reach < floor + 1e-9
        hold = np.zeros(self.n, dtype=bool)
        if near.any():
            rows = np.flatnonzero(near)
            after = self._distance(prepared['joints'][rows] + dt * velocity[rows], prepared['partner_next'][rows], rows)
            hold[rows] = (after < floor) & (after < now[rows])
        if hold.any():
            velocity = velocity.copy()
            velocity[hold] = 0.0
        return velocity, slide | hold

    # -- territory --------------------------------------------------------------------------------
    def _prepare_territory(self, joints: np.ndarray, heard: PartnerStates) -> dict:
        """The dividing plane (set once the partner's first pose is heard), each tip's room to it
        now and the room's gradient in the joints."""
        first = np.isnan(self.first_joints).any(axis=1)
        self.first_joints[first] = joints[first]
        unset = np.isnan(self.walls).any(axis=1) & np.isfinite(heard.joints).all(axis=1)
        if unset.any():        # the partner's first pose is the first it said (both rows get one plane)
            walls, _room = territory_walls(self._head_rows(self.first_joints, heard.joints), self.mounts, self.length)
            self.walls[unset] = walls[unset]
        now = np.full(self.n, np.nan)
        gradient = np.zeros((self.n, 2))
        for side, sign in ((0, 1.0), (1, -1.0)):
            rows = self.side_rows[side]
            rows = rows[np.isfinite(self.walls[rows]).all(axis=1)]
            if not len(rows):
                continue
            inward = sign * self.walls[rows]
            now[rows] = self._room(side, inward, joints[rows])
            gradient[rows] = np.einsum('ij,ijk->ik', inward, self.models[side].tip_jacobian(joints[rows]))
        return {'joints': joints, 'now': now, 'gradient': gradient}

    def _room(self, side: int, inward: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """How far each tip at ``joints`` keeps inside its side, past TERRITORY_MARGIN."""
        base = np.asarray(self.mounts[side].base)
        return np.einsum('ij,ij->i', inward, base + self.models[side].tip(np.zeros(3), joints)) - TERRITORY_MARGIN

    def _keep_to_territory(self, velocity: np.ndarray, prepared: dict):
        """Each antenna's command kept to its side of its head's dividing plane: a step that would
        bring its tip within TERRITORY_MARGIN of the plane loses the part that does (it slides
        along the plane); one still short of it is held. An antenna that started inside the
        margin may not go deeper. Both bases are more than the margin from any such plane and a
        shaft is straight, so every point of each shaft keeps to its side: the shafts stay
        SHAFT_CLEARANCE apart."""
        dt, joints, now, gradient = self.dt, prepared['joints'], prepared['now'], prepared['gradient']
        velocity = velocity.copy()
        guarded = np.zeros(self.n, dtype=bool)
        for side, sign in ((0, 1.0), (1, -1.0)):
            rows = self.side_rows[side]
            rows = rows[np.isfinite(now[rows])]
            if not len(rows):
                continue
            model, inward = self.models[side], sign * self.walls[rows]
            own, v, room_now = joints[rows], velocity[rows], now[rows]
            floor = np.minimum(room_now, 0.0)
            short = self._room(side, inward, model.moved(own, v, dt)) < floor
            if not short.any():
                continue
            g = gradient[rows][short]
            gain = dt * np.einsum('ij,ij->i', g, v[short])
            need = floor[short] - room_now[short] + 1e-6 - gain
            v[short] += (need / (dt * np.einsum('ij,ij->i', g, g)))[:, None] * g
            still = self._room(side, inward, model.moved(own, v, dt)) < floor
            v[still] = 0.0
            velocity[rows] = v
            guarded[rows] = short
        return velocity, guarded


def said_of_itself(joints: np.ndarray, velocity: np.ndarray, event: np.ndarray, points,
                   touch: np.ndarray) -> PartnerStates:
    """What antennae at ``joints`` say after sending ``velocity``: their latest touch is this
    step's contact point where this step was a contact event, else the one before (``touch``)."""
    touch = touch.copy()
    if points is not None:
        points = np.asarray(points, float)
        fresh = event & np.isfinite(points).all(axis=1)
        touch[fresh] = points[fresh]
    return PartnerStates(np.array(joints, float), np.array(velocity, float), touch)


class PairCoordinator:
    """Contour-Net for ``heads`` heads of two antennae, coordinated as ``pair.coordination`` says.

    Quacks like ContourNetController where the closed loop needs it (``n``, ``params``,
    ``step``); ``needs_pose`` asks the loop for each antenna's joints and contact point (head
    frame), which the coupled modes work on. Each antenna hears its partner's state of the step
    before (``AntennaCoupling``), as two cpg_nodes do over ROS."""

    def __init__(self, pair: PairParams, controller: ContourNetController, mounts=HEAD_PAIR,
                 length: float = DEFAULT_LENGTH):
        if controller.n % 2:
            raise ValueError(f'a pair coordinator needs two controller rows per head, got {controller.n}')
        self.params, self.pair, self.controller = controller.params, pair, controller
        self.n = controller.n
        self.heads = self.n // 2
        self.coupling = AntennaCoupling(pair, np.arange(self.n) % 2, controller.params.dt, mounts, length)
        self.said = PartnerStates.unheard(self.n)      # what each antenna said at the step before
        self.guarded_steps = np.zeros(self.heads, dtype=np.int64)   # periods the coupling held or bent a head's antenna
        self.partner_touches = np.zeros(self.n, dtype=np.int64)    # contacts told the partner's shaft, per antenna
        self.needs_pose = pair.hears_partner

    def step(self, contact, normal=None, joints=None, points=None) -> StepOutput:
        if self.pair.shafts == 'obstacles' and np.count_nonzero(contact):   # the partner's shaft is no contact
            contact = np.asarray(contact, bool)
            partner = self.coupling.partner_touches(self.said, self.said.swapped()) & contact
            if partner.any():
                contact = contact & ~partner
                self.partner_touches += partner
        out = self.controller.respond(contact, normal)
        if self.needs_pose:
            if joints is None:
                raise ValueError('coupled modes need each antenna\'s joints (and contact points)')
            self.coupling.prepare(joints, self.said.swapped())
            out.velocity, guarded = self.coupling.command(out.velocity, out.sampling)
            self.guarded_steps += guarded[0::2] | guarded[1::2]
            self.said = said_of_itself(joints, out.velocity, out.event, points, self.said.touch)
        self.controller.advance()
        return out

    @property
    def phase_forwards(self) -> np.ndarray:
        return self.controller.phase_forwards
