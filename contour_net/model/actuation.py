"""What may reach an actuator: velocity commands checked for shape and finiteness.

One check for every mover (the simulated worlds, sim_node, dynamixel_node): a command with
the wrong length, NaN or inf, or naming the wrong joints, raises before anything moves, and
the caller drops it.
"""
from __future__ import annotations

import numpy as np


def checked_velocity(velocity, n: int, what: str = 'velocity') -> np.ndarray:
    """(n, 2) finite velocity commands, or ValueError: a bad command never moves anything."""
    velocity = np.asarray(velocity, dtype=float)
    if velocity.shape != (n, 2):
        raise ValueError(f'{what} must have shape ({n}, 2), got {velocity.shape}')
    if np.count_nonzero(np.isfinite(velocity)) != velocity.size:       # cheaper than .all() per step
        raise ValueError(f'{what} contains NaN or inf')
    return velocity


def command_velocity(names, velocity, joint_names) -> np.ndarray:
    """The (2,) joint velocity of a command, or ValueError saying why it must not be applied.

    names may be empty (velocities in joint order) or must name exactly the antenna's joints,
    in any order; a velocity that is not two finite numbers is refused.
    """
    velocity = np.asarray(list(velocity), dtype=float)
    if velocity.shape != (len(joint_names),):
        raise ValueError(f'expected {len(joint_names)} velocities, got {velocity.size}')
    if not np.all(np.isfinite(velocity)):
        raise ValueError(f'velocity not finite: {velocity.tolist()}')
    names = list(names)
    if names:
        if sorted(names) != sorted(joint_names) or len(set(names)) != len(names):
            raise ValueError(f'joint names {names} do not match {list(joint_names)}')
        velocity = velocity[[names.index(j) for j in joint_names]]
    return velocity


def named_velocities(names, velocity, joint_names) -> tuple[np.ndarray, np.ndarray]:
    """(indices into ``joint_names``, their velocities) of a command that names some of the joints:
    a driver of several antennae (a head's four joints) takes each antenna's command for its own
    joints. No names: every joint, in order. ValueError for an unknown or repeated name, a
    count that does not match, or a velocity that is not finite."""
    velocity = np.asarray(list(velocity), dtype=float)
    names = list(names)
    if not names:
        return np.arange(len(joint_names)), command_velocity((), velocity, joint_names)
    if velocity.shape != (len(names),):
        raise ValueError(f'{len(names)} joint names but {velocity.size} velocities')
    if not np.all(np.isfinite(velocity)):
        raise ValueError(f'velocity not finite: {velocity.tolist()}')
    unknown = [name for name in names if name not in joint_names]
    if unknown or len(set(names)) != len(names):
        raise ValueError(f'joint names {names} are not distinct joints of {list(joint_names)}')
    return np.array([list(joint_names).index(name) for name in names]), velocity
