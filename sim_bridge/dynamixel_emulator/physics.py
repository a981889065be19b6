"""The emulated motors: a velocity loop with a first-order lag and the motor current it draws,
free and against the object."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ServoPhysics:
    """The motor's velocity loop and current, in joint units: a first-order velocity lag and
    i = kv v + kc sign(v) + ka a in free motion; blocked, the loop pushes kc + k_stall * (command)."""

    lag_s: float = 0.02
    kv: float = 0.15           # A per rad/s
    kc: float = 0.025          # A, Coulomb friction
    ka: float = 0.02           # A per rad/s^2
    k_stall: float = 1.5       # A per rad/s of blocked command
    noise: float = 0.004       # A, standard deviation of the current reading
    limit: float = 3.2         # A, the current limit (1193 units)

    def lagged(self, velocity: np.ndarray, goal: np.ndarray, dt: float) -> np.ndarray:
        """The joint velocities the velocity loop reaches from ``velocity`` towards ``goal`` in ``dt``."""
        return velocity + (goal - velocity) * min(1.0, dt / self.lag_s)

    def current(self, goal, moved, acceleration, blocked, torque, rng) -> np.ndarray:
        """Each motor's current [A] for one step: free motion, or pushing against what blocks it
        (``blocked``: for all, or per motor); zero without torque; then the reading's noise and the
        current limit."""
        free = self.kv * moved + self.kc * np.sign(moved) + self.ka * np.clip(acceleration, -5, 5)
        push = self.kc * np.sign(goal) + self.k_stall * (goal - moved)
        current = np.where(blocked & (np.abs(goal) > 0), push, free)
        current = np.where(torque, current, 0.0) + rng.normal(0.0, self.noise, len(current))
        return np.clip(current, -self.limit, self.limit)
