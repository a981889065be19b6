"""What may reach an actuator: velocity commands checked for shape and finiteness.

One check for every mover (the simulated worlds now, a hardware driver too): a command with
the wrong length, NaN or inf raises before anything moves, and the caller drops it.
"""
from __future__ import annotations

import numpy as np


def checked_velocity(velocity, n: int, what: str = 'velocity') -> np.ndarray:
    """(n, 2) finite velocity commands, or ValueError: a bad command never moves anything."""
    velocity = np.asarray(velocity, dtype=float)
    if velocity.shape != (n, 2):
        raise ValueError(f'{what} must have shape ({n}, 2), got {velocity.shape}')
    if not np.isfinite(velocity).all():
        raise ValueError(f'{what} contains NaN or inf')
    return velocity
