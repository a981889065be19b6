"""A flexible antenna shaft: a rod that bends where it touches instead of stopping the motors.

A real feeler is a thin rod. When it touches an object the motors do not stop: they turn on,
the rod bends about the point it is held at, and the base feels a torque that grows with the
angle turned past the touch and falls with the distance of the touch from the base (the active
antennae of Kaneko et al., 1998; Solomon & Hartmann's whiskers, 2006). That torque is what a
servo's current carries, so it is how a robot senses *where* along the shaft it touched.

The model, for a world's shafts (``sim_bridge.world3d.AntennaWorld`` with a ``RodStiffness``):

- at a touch the rod is **held where it touched**: the contact point P, its distance d along the
  shaft and the surface normal n are kept while the motors turn on;
- the rod is a **small-deflection cantilever** of bending stiffness EI clamped at the base and
  held at d. Turned by theta past the touch (joint angles q = q0 + theta), the undeformed rod's
  point at d would move by J theta (J = d du/dq) into the object; the surface, smooth, pushes it
  back only across the rod, along n's part perpendicular to it (unit n_perp): the rod bends by
  n_perp . J theta there, pushing back with 3 EI / d^3 times that (along its length the rod is
  rigid: that part of the force passes through the base and turns no joint). The joints feel
  tau = (3 EI / d) p (p . theta) with p = (du/dq)^T n_perp, in N m with d in metres; motion along
  the surface bends nothing (the rod slides; P is kept, the slide being small);
- the touch **ends** when the undeformed rod at the motors' angles meets the object no more (it
  slid off the face or came back out: the world casts the undeformed shaft). When it is back on
  or outside the surface at P, n . (u(q) - u(q0)) >= 0 (n faces the head), while the undeformed
  rod is still in the object further on, the rod has slid along a surface that curves or turns
  away from P's: it is held anew where the undeformed rod enters the object, bent as deep as it
  is in it (``AntennaWorld`` finds the angle at which it would just touch), so a sliding touch
  stays one loaded touch instead of a new, unloaded one every physics step.

The rod is massless (no vibration), and the rest of it is not checked against the object while
it is held: small deflections, a few milliradians past the touch.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# A carbon-fibre tube of 10 mm outside and 8 mm inside (E = 120 GPa, I = pi (D^4 - d^4) / 64 =
# 2.90e-10 m^4): EI = 34.8 N m^2. A sampling touch is loaded for two or three periods of 1.4 mrad
# before the CPG turns back, and the current's noise (4 mA) over what that loads sets the
# distance's error: docs/MODEL.md's table (a 4 mm steel rod, EI 2.5: p90 34 % of the shaft; an
# 8/6 mm tube, EI 16.5: 25 %; this one: 8 %).
DEFAULT_BENDING_STIFFNESS = 34.8
# The shaft's 38 model units, as a rod of 38 cm.
DEFAULT_LENGTH_M = 0.38


@dataclass(frozen=True)
class RodStiffness:
    """The rod's bending stiffness EI [N m^2] and its physical length [m] (the model's length
    units scaled to it)."""

    bending_stiffness: float = DEFAULT_BENDING_STIFFNESS
    length_m: float = DEFAULT_LENGTH_M

    def __post_init__(self):
        for name in ('bending_stiffness', 'length_m'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be > 0, got {value!r}')

    def torque_per_radian(self, distance_frac) -> np.ndarray:
        """(N,) 3 EI / d [N m/rad] for touches at ``distance_frac`` of the shaft (N,)."""
        return 3.0 * self.bending_stiffness / (np.asarray(distance_frac, float) * self.length_m)


class HeldRods:
    """Which of N shafts are held where they touched, and where: a part of a world's state (kept
    with its rows when the batched engine drops finished antennas)."""

    FIELDS = ('held', 'joints0', 'direction0', 'distance', 'point', 'normal', 'across')

    def __init__(self, n: int, stiffness: RodStiffness, antenna):
        self.stiffness = stiffness
        self.antenna = antenna                      # the shafts' AntennaModel (length, mounting)
        self.held = np.zeros(n, dtype=bool)
        self.joints0 = np.full((n, 2), np.nan)      # joint angles at the touch
        self.direction0 = np.full((n, 3), np.nan)   # the shaft's unit vector at the touch
        self.distance = np.full(n, np.nan)          # model units along the shaft
        self.point = np.full((n, 3), np.nan)
        self.normal = np.full((n, 3), np.nan)
        self.across = np.full((n, 2), np.nan)       # p = (du/dq)^T n_perp at the touch

    def keep(self, rows) -> None:
        for name in self.FIELDS:
            setattr(self, name, getattr(self, name)[rows])

    def hold(self, rows, joints0, direction0, distance, point, normal) -> None:
        """Rows ``rows`` touched at ``joints0``: held from now on."""
        self.held[rows] = True
        self.joints0[rows], self.direction0[rows] = joints0, direction0
        self.distance[rows], self.point[rows], self.normal[rows] = distance, point, normal
        self.across[rows] = self.across_of(joints0, direction0, normal)

    def across_of(self, joints, direction, normal) -> np.ndarray:
        """(N, 2) p = (du/dq)^T n_perp: how the joints move the shaft across itself along the
        surface normal (zero for a head-on touch, which bends nothing)."""
        perp = normal - np.einsum('ij,ij->i', normal, direction)[:, None] * direction
        size = np.linalg.norm(perp, axis=1, keepdims=True)
        perp = np.divide(perp, size, out=np.zeros_like(perp), where=size > 1e-9)
        du_dq = self.antenna.tip_jacobian(joints) / self.antenna.length
        return np.einsum('nik,ni->nk', du_dq, perp)

    def release(self, rows) -> None:
        self.held[rows] = False

    def let_go(self, rows, direction) -> np.ndarray:
        """Which held ``rows`` the motors have brought back out of the surface, their shafts now
        along ``direction`` (len(rows), 3)."""
        return np.einsum('ij,ij->i', self.normal[rows], direction - self.direction0[rows]) >= 0.0

    def torque(self, rows, joints) -> np.ndarray:
        """(len(rows), 2) the joints' torque [N m] bending held rows to ``joints``."""
        theta = joints - self.joints0[rows]
        across = self.across[rows]
        scale = self.stiffness.torque_per_radian(self.distance[rows] / self.antenna.length)
        return (scale * np.einsum('nk,nk->n', across, theta))[:, None] * across
