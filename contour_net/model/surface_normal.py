"""The contour's normal from the antenna's own contact history, for the surface-normal phase on hardware.

The simulator knows the face normal n at a contact and hands the CPG J⁺n, the joint-space
direction that moves the antenna straight off the surface. A real antenna knows only where
its joints were when it touched. Successive contacts lie along the object's silhouette in
joint space, so the chord from an earlier contact to the new one is a tangent of the contour
there, and its perpendicular a normal. Of the two perpendiculars, the one pointing back
against the approach (the joint velocity just before the contact) is the outside one.

``ContactNormalEstimator`` does that per antenna (N at once, as the batched engine needs);
``EstimatedNormals`` wraps any world of the engine so its ``control_normals`` come from the
estimator instead of the simulator (the same code contact_node runs on the robot).
"""
from __future__ import annotations

import numpy as np


class ContactNormalEstimator:
    """Normals (N, 2) in command space from the last ``history`` contact onsets of each antenna.

    ``observe`` each step with the antennas' positions in command space (joint angles), their
    contact flags and the velocity of the step that led there; ``normals`` gives, for antennas
    touching, the unit normal at the newest contact, NaN while fewer than two contact onsets
    are known or the chord is shorter than ``min_chord`` (then the CPG forwards by 180°).
    """

    def __init__(self, n: int, history: int = 1, min_chord: float = 1e-3):
        if history < 1:
            raise ValueError(f'history must be >= 1 earlier contact, got {history}')
        if not min_chord > 0:
            raise ValueError(f'min_chord must be > 0, got {min_chord!r}')
        self.n, self.history, self.min_chord = int(n), int(history), float(min_chord)
        self.onsets = np.full((self.n, self.history + 1, 2), np.nan)     # oldest first, newest last
        self.approach = np.full((self.n, 2), np.nan)                      # velocity into the newest contact
        self._free_velocity = np.zeros((self.n, 2))
        self._in_contact = np.zeros(self.n, dtype=bool)

    def observe(self, position, contact, velocity) -> None:
        position, velocity = np.asarray(position, float).reshape(self.n, 2), np.asarray(velocity, float).reshape(self.n, 2)
        contact = np.asarray(contact, bool).reshape(self.n)
        onset = contact & ~self._in_contact
        if onset.any():
            self.onsets[onset] = np.roll(self.onsets[onset], -1, axis=1)
            self.onsets[onset, -1] = position[onset]
            into = velocity[onset]                 # the step that ran into it, or (a blocked servo reads 0)
            still = ~np.any(into != 0, axis=1)     # the last one that moved freely
            self.approach[onset] = np.where(still[:, None], self._free_velocity[onset], into)
        moving = ~contact & np.any(velocity != 0, axis=1)
        self._free_velocity[moving] = velocity[moving]
        self._in_contact = contact

    def keep(self, rows) -> None:
        """Go on with antennas ``rows`` only (the engine drops those that are done)."""
        rows = np.asarray(rows, dtype=np.int64)
        for name in ('onsets', 'approach', '_free_velocity', '_in_contact'):
            setattr(self, name, getattr(self, name)[rows])
        self.n = len(rows)

    def normals(self) -> np.ndarray:
        """(N, 2) unit normals at the newest contact of each antenna in contact, else NaN."""
        chord = self.onsets[:, -1] - self.onsets[:, 0]
        length = np.linalg.norm(chord, axis=1)
        known = self._in_contact & np.isfinite(length) & (length >= self.min_chord)
        normal = np.full((self.n, 2), np.nan)
        if known.any():
            perpendicular = np.stack([-chord[known, 1], chord[known, 0]], axis=1) / length[known, None]
            inward = np.einsum('ij,ij->i', perpendicular, np.nan_to_num(self.approach[known])) > 0
            perpendicular[inward] *= -1.0
            normal[known] = perpendicular
        return normal


class EstimatedNormals:
    """A world of the engine whose surface normals come from the contact history, not the simulator."""

    def __init__(self, world, history: int = 1):
        self.world = world
        self.estimator = ContactNormalEstimator(world.n, history)

    @property
    def n(self) -> int:
        return self.world.n

    def state(self) -> np.ndarray:
        return self.world.state()

    def step(self, velocity):
        result = self.world.step(velocity)
        self.estimator.observe(self.world.state(), result.contact, velocity)
        return result

    def control_normals(self, result) -> np.ndarray:
        return self.estimator.normals()

    def keep(self, rows) -> None:
        self.world.keep(rows)
        self.estimator.keep(rows)

    def close(self) -> None:
        self.world.close()

    def __getattr__(self, name):                  # anything else (tip, scenes, ...) is the world's
        return getattr(self.world, name)
