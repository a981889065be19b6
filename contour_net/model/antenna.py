"""Kinematics of the two-joint antenna (paper section 2.4: orthogonal axes, cardan-like).

In the head frame the antenna leaves the head along +x at alpha = beta = 0. Joint 1 (alpha)
turns about the head's z axis (left/right), joint 2 (beta) about the rotated y axis, positive
beta lifting the antenna:

    u(alpha, beta) = (cos beta cos alpha, cos beta sin alpha, sin beta)
    tip = head + L * R_head u

Vectorised over N antennas. The Jacobian of the tip is what the surface-normal phase needs
to turn a Cartesian normal into a joint-space direction.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Objects sit 20-30 units ahead (section 3.3) with circumradius up to 3.5 * 1.5 = 5.25
# (sim_bridge.world3d), so the farthest surface point is at most |(30, 5, 5)| + 5.25 = 36.5
# units away; 38 reaches past every object, so the whole silhouette can be touched.
DEFAULT_LENGTH = 38.0
# Objects reach at most atan((5 + 5.25) / (20 - 5.25)) = 35 degrees off-axis; +-60 degrees
# leaves the searching circle (0.25 rad radius) room around every placement.
DEFAULT_JOINT_LIMIT = np.radians(60.0)


def antenna_direction(alpha, beta) -> np.ndarray:
    """(N, 3) unit vectors along the antenna in the head frame."""
    alpha = np.asarray(alpha, float)
    beta = np.asarray(beta, float)
    cb = np.cos(beta)
    out = np.empty(alpha.shape + (3,))        # filled in place: np.stack costs more than the sums on few rows
    np.multiply(cb, np.cos(alpha), out=out[..., 0])
    np.multiply(cb, np.sin(alpha), out=out[..., 1])
    np.sin(beta, out=out[..., 2])
    return out


def direction_jacobian(alpha, beta) -> np.ndarray:
    """(N, 3, 2) derivative of the unit direction w.r.t. (alpha, beta), head frame."""
    alpha = np.asarray(alpha, float)
    beta = np.asarray(beta, float)
    ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
    d_alpha = np.stack([-cb * sa, cb * ca, np.zeros_like(ca)], axis=-1)
    d_beta = np.stack([-sb * ca, -sb * sa, cb], axis=-1)
    return np.stack([d_alpha, d_beta], axis=-1)


@dataclass
class AntennaModel:
    """Head pose, antenna length and joint limits (shared by all antennas of a batch).

    ``mirror``: joint 1 turns the other way (u(-alpha, beta)): the right antenna of a pair, a
    mirror image of the left, so one controller and one model serve both (contour_net.model.pair).
    """

    length: float = DEFAULT_LENGTH
    head_rotation: np.ndarray = None       # (3, 3) head frame in world; identity by default
    joint_limit: float = DEFAULT_JOINT_LIMIT  # |alpha|, |beta| <= joint_limit
    mirror: bool = False

    def __post_init__(self):
        if not (np.isfinite(self.length) and self.length > 0):
            raise ValueError(f'antenna length must be > 0, got {self.length!r}')
        if not 0 < self.joint_limit <= np.pi / 2:
            raise ValueError(f'joint_limit must be in (0, pi/2], got {self.joint_limit!r}')
        self.head_rotation = np.eye(3) if self.head_rotation is None else np.asarray(self.head_rotation, float)

    @property
    def _alpha_sign(self) -> float:
        return -1.0 if self.mirror else 1.0

    def direction(self, joints: np.ndarray) -> np.ndarray:
        """(N, 3) world-frame unit vectors along the antennas for joints (N, 2)."""
        return antenna_direction(self._alpha_sign * joints[..., 0], joints[..., 1]) @ self.head_rotation.T

    def tip(self, head: np.ndarray, joints: np.ndarray) -> np.ndarray:
        return head + self.length * self.direction(joints)

    def tip_jacobian(self, joints: np.ndarray) -> np.ndarray:
        """(N, 3, 2) d tip / d (alpha, beta) in the world frame."""
        sign = self._alpha_sign
        jacobian = direction_jacobian(sign * joints[..., 0], joints[..., 1])
        if self.mirror:
            jacobian = jacobian * np.array([sign, 1.0])
        return self.length * np.einsum('ij,njk->nik', self.head_rotation, jacobian)

    def pointing_at(self, points: np.ndarray) -> np.ndarray:
        """Joint angles (N, 2) that point the antenna at ``points`` (N, 3), given from its base
        in the world frame (the inverse of ``direction``, within the joint angles' range)."""
        points = np.asarray(points, float)
        if self.mirror or not np.array_equal(self.head_rotation, np.eye(3)):
            points = points @ self.head_rotation                 # into the head frame: R^T p
        x, y, z = points[..., 0], points[..., 1], points[..., 2]
        return np.stack([self._alpha_sign * np.arctan2(y, x), np.arctan2(z, np.hypot(x, y))], axis=-1)

    def normal_in_joint_space(self, joints: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """Joint velocity directions (N, 2) that move the antenna along the world normals
        (N, 3) as closely as two joints can: the least-squares solution J^+ n. Any point
        along the antenna has the tip's Jacobian scaled by its distance, so the direction
        does not depend on where the contact is. J^T J is regular while |beta| < 90 deg,
        which the joint limit guarantees."""
        jac = self.tip_jacobian(joints)
        jt_n = np.einsum('nik,ni->nk', jac, normal)
        jt_j = np.einsum('nik,nil->nkl', jac, jac)
        return np.linalg.solve(jt_j, jt_n[..., None])[..., 0]

    def clamp(self, joints: np.ndarray) -> np.ndarray:
        return np.clip(joints, -self.joint_limit, self.joint_limit)

    def moved(self, joints: np.ndarray, velocity: np.ndarray, dt: float) -> np.ndarray:
        """Where ``velocity`` takes the antenna in one period of ``dt`` if nothing blocks it: the
        simulated world's step (sim_bridge.world3d), and what a coupled cpg_node expects of it."""
        return self.clamp(joints + dt * velocity)
