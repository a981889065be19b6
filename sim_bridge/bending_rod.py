"""A flexible antenna shaft: a rod that bends where it touches instead of stopping the motors.

A real feeler is a thin rod. When it touches an object the motors do not stop: they turn on,
the rod bends about the point it is held at, and the base feels a torque that grows with the
angle turned past the touch and falls with the distance of the touch from the base (the active
antennae of Kaneko et al., 1998; Solomon & Hartmann's whiskers, 2006). That torque is what a
servo's current carries, so it is how a robot senses *where* along the shaft it touched.

The model, for a world's shafts (``sim_bridge.world3d.AntennaWorld`` with a ``RodStiffness``):

- at a touch the rod **sticks where it touched**: the contact point P, its distance d along the
  shaft and the surface normal n are held while the motors turn on (no slip along the surface);
- the rod is a **small-deflection cantilever** of bending stiffness EI clamped at the base and
  pinned at d: turned by theta past the touch (joint angles q = q0 + theta), the undeformed rod's
  point at d is displaced by J theta (J = d du/dq, orthogonal columns of lengths d cos(beta) and
  d), the pin pushes back with F = 3 EI J theta / d^3 and the joints feel the torque
  tau = J^T F = (3 EI / d) diag(cos^2 beta0, 1) theta, in N m with d in metres;
- the touch **ends** when the undeformed rod at the motors' angles is back on or outside the
  surface at P: n . (u(q) - u(q0)) >= 0 (n faces the head).

The rod is rigid along its axis, massless (no vibration), and the rest of it is not checked
against the object while it is held: small deflections, a few milliradians past the touch.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# A 4 mm spring-steel rod (E = 200 GPa, I = pi D^4 / 64 = 1.26e-11 m^4): EI = 2.5 N m^2.
DEFAULT_BENDING_STIFFNESS = 2.5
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

    def joint_stiffness(self, distance_frac, beta0) -> np.ndarray:
        """(N, 2) torque per radian past the touch [N m/rad] of each joint, for touches at
        ``distance_frac`` of the shaft (N,) with the shaft's elevation ``beta0`` (N,) at the touch."""
        distance_m = np.asarray(distance_frac, float) * self.length_m
        scale = 3.0 * self.bending_stiffness / distance_m
        return np.stack([scale * np.cos(beta0) ** 2, scale], axis=-1)


class HeldRods:
    """Which of N shafts are held where they touched, and where: a part of a world's state (kept
    with its rows when the batched engine drops finished antennas)."""

    def __init__(self, n: int, stiffness: RodStiffness, length: float):
        self.stiffness = stiffness
        self.length = float(length)                 # the shaft's length in model units
        self.held = np.zeros(n, dtype=bool)
        self.joints0 = np.full((n, 2), np.nan)      # joint angles at the touch
        self.direction0 = np.full((n, 3), np.nan)   # the shaft's unit vector at the touch
        self.distance = np.full(n, np.nan)          # model units along the shaft
        self.point = np.full((n, 3), np.nan)
        self.normal = np.full((n, 3), np.nan)

    def keep(self, rows) -> None:
        for name in ('held', 'joints0', 'direction0', 'distance', 'point', 'normal'):
            setattr(self, name, getattr(self, name)[rows])

    def hold(self, rows, joints0, direction0, distance, point, normal) -> None:
        """Rows ``rows`` touched at ``joints0``: held from now on."""
        self.held[rows] = True
        self.joints0[rows], self.direction0[rows] = joints0, direction0
        self.distance[rows], self.point[rows], self.normal[rows] = distance, point, normal

    def release(self, rows) -> None:
        self.held[rows] = False

    def let_go(self, rows, direction) -> np.ndarray:
        """Which held ``rows`` the motors have brought back out of the surface, their shafts now
        along ``direction`` (len(rows), 3)."""
        return np.einsum('ij,ij->i', self.normal[rows], direction - self.direction0[rows]) >= 0.0

    def torque(self, rows, joints) -> np.ndarray:
        """(len(rows), 2) the joints' torque [N m] bending held rows to ``joints``."""
        theta = joints - self.joints0[rows]
        return self.stiffness.joint_stiffness(self.distance[rows] / self.length, self.joints0[rows, 1]) * theta
