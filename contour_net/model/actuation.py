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


class SearchAnchor:
    """A searching antenna held on the circle its own commands draw, for actuators that do not
    move exactly by them.

    In the paper's loop, and in the simulator, the joints move by the commands exactly, so the
    searching circle lies where the CPG draws it. Servos do not: they keep the last goal through a
    stall of the host, round the velocity to their unit, and lag. The CPG has no position feedback
    while it searches, so a circle moved once stays moved (an emulated antenna under load once
    searched beside its object for good, likely so). The anchor follows where the commands sent while
    searching lead, from the pose the search began at (``sent``, the world's own ``moved``), and
    adds ``gain`` times the gap between that and the joints (``command``). Where the joints move
    by the commands exactly the gap is 0.0 and every command is unchanged, bit for bit. Outside
    the search (sampling, or touching) it follows the joints."""

    def __init__(self, gain: float, dt: float, model=None):
        from contour_net.model.antenna import AntennaModel
        if not (np.isfinite(gain) and gain >= 0 and np.isfinite(dt) and dt > 0):
            raise ValueError(f'need gain >= 0 and dt > 0, got {gain!r}, {dt!r}')
        self.gain, self.dt = float(gain), float(dt)
        self.model = model or AntennaModel()
        self.intended = None             # (2,) where the search's commands lead, None: not searching
        self.corrected = 0               # steps whose command the anchor changed

    def command(self, velocity: np.ndarray, joints: np.ndarray, searching: bool) -> np.ndarray:
        """The velocity to send at a frame with ``joints``: ``velocity`` pulled towards the search's
        circle while ``searching``; else ``velocity``, the anchor starting again from ``joints``."""
        joints = np.asarray(joints, float)
        finite = bool(np.isfinite(joints).all())
        if not (searching and finite and self.intended is not None):
            self.intended = joints.copy() if finite else None
            return velocity
        gap = self.intended - joints
        if not np.count_nonzero(gap):
            return velocity
        self.corrected += 1
        return velocity + self.gain * gap

    def sent(self, velocity) -> None:
        """The command that went out for the frame ``command`` was asked about."""
        if self.intended is not None:
            self.intended = self.model.moved(self.intended, np.asarray(velocity, float), self.dt)
