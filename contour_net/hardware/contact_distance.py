"""Where along a flexible shaft it touched, from the servos' own signals (issue 41).

A real feeler is a flexible rod. Held at distance d from the base and turned theta past the
touch, a small-deflection cantilever pushes back on joint j with a torque (3 EI / d) w_j theta_j,
where w = (cos^2 beta, 1) (the alpha axis is vertical, so it bends the rod through cos beta as
much). The servo carries that torque in its current, over its free-motion current:

    r_j = k_j w_j theta_j / d          (r: current beyond the free-motion model, A)

with one constant per joint, k_j = 3 EI / Kt_j (A times length per radian), the rod's stiffness
over the servo's torque constant. So the slope of the current against the motor's angle during
a touch says where the rod is held: steep near the base, shallow near the tip. Both are on the
Dynamixel bus (present current, present position).

- ``ShaftCalibration``: the constants k_j, measured on the antenna itself (``calibrate``: touches
  of a post at a known distance), written to and read from a YAML file the system file names.
- ``TouchDistance``: one touch's samples (joint angles and residual currents while the rod is
  loaded) in, its distance and its standard error out: the pooled least-squares slope of current
  against angle, each joint with its own intercept (the angle at the touch is not known: it lies
  between two samples and before the detector noticed).

Nothing here knows the rod or the servo it runs on: only the calibration does.
"""
from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass

import numpy as np
import yaml

CALIBRATION_FORMAT = 1
# A touch needs this many loaded samples to carry a distance (two per joint intercept and the slope).
MIN_LOADED_SAMPLES = 3


class CalibrationError(ValueError):
    """A calibration file that cannot be used, naming it and why."""


def joint_weights(beta) -> np.ndarray:
    """(..., 2) how much each joint bends the rod per radian: (cos^2 beta, 1)."""
    beta = np.asarray(beta, float)
    return np.stack([np.cos(beta) ** 2, np.ones_like(beta)], axis=-1)


@dataclass(frozen=True)
class ShaftCalibration:
    """k_j = 3 EI / Kt_j per joint [A length/rad], in the length units of ``antenna_length``."""

    current_per_radian: tuple          # (k_alpha, k_beta)
    antenna_length: float
    source: str = ''                   # how it was measured (the routine, the post's distance, the touches)

    def __post_init__(self):
        k = tuple(float(x) for x in self.current_per_radian)
        if len(k) != 2 or not all(math.isfinite(x) and x > 0 for x in k):
            raise ValueError(f'current_per_radian needs two finite values > 0, got {list(self.current_per_radian)}')
        if not (math.isfinite(self.antenna_length) and self.antenna_length > 0):
            raise ValueError(f'antenna_length must be > 0, got {self.antenna_length!r}')
        object.__setattr__(self, 'current_per_radian', k)

    @property
    def k(self) -> np.ndarray:
        return np.asarray(self.current_per_radian)

    def write(self, path: str) -> None:
        """Write the calibration as YAML, atomically (a stop mid-write leaves the old file or none)."""
        text = yaml.safe_dump({'format': CALIBRATION_FORMAT, 'current_per_radian': list(self.current_per_radian),
                               'antenna_length': float(self.antenna_length), 'source': self.source},
                              sort_keys=False)
        folder = os.path.dirname(os.path.abspath(path))
        os.makedirs(folder, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix='.calibration-', suffix='.yaml')
        try:
            with os.fdopen(fd, 'w') as f:
                f.write('# contour-net calibrate-contact: the flexible shaft\'s current per radian past a touch, per joint\n')
                f.write(text)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    @classmethod
    def read(cls, path: str) -> 'ShaftCalibration':
        """The calibration in ``path``; CalibrationError naming the file for one missing or unusable."""
        try:
            with open(path) as f:
                data = yaml.safe_load(f)
        except OSError as exc:
            raise CalibrationError(f'contact calibration {path}: cannot read it: {exc.strerror or exc}') from None
        except yaml.YAMLError as exc:
            raise CalibrationError(f'contact calibration {path}: not YAML: {exc}') from None
        if not isinstance(data, dict) or data.get('format') != CALIBRATION_FORMAT:
            raise CalibrationError(f'contact calibration {path}: not a calibration of format {CALIBRATION_FORMAT} '
                                   f'(write one with `contour-net calibrate-contact`)')
        try:
            return cls(tuple(data['current_per_radian']), float(data['antenna_length']), str(data.get('source', '')))
        except (KeyError, TypeError, ValueError) as exc:
            raise CalibrationError(f'contact calibration {path}: {exc}') from None


@dataclass(frozen=True)
class DistanceEstimate:
    distance: float          # along the shaft from its base, in the calibration's length units
    sigma: float             # its standard error (inf when the touch cannot carry one)
    samples: int             # loaded samples used


def _slope(angles, residual, weights_k):
    """(s, standard error of s, samples): pooled slope of residual against a_j * angle, each joint
    with its own intercept, where a_j = k_j w_j (so s = 1 / d)."""
    x = weights_k * angles                       # (T, 2)
    x = x - x.mean(axis=0)
    y = residual - residual.mean(axis=0)
    sxx = float(np.sum(x * x))
    if sxx <= 0:
        return math.nan, math.inf
    s = float(np.sum(x * y)) / sxx
    dof = x.size - 3
    spread = float(np.sum((y - s * x) ** 2)) / dof if dof > 0 else math.inf
    return s, math.sqrt(spread / sxx)


class TouchDistance:
    """One touch's distance from the samples taken while the rod is loaded."""

    def __init__(self, calibration: ShaftCalibration):
        self.calibration = calibration

    def estimate(self, angles, residual) -> DistanceEstimate:
        """``angles`` (T, 2) joint angles [rad] and ``residual`` (T, 2) currents beyond the
        free-motion model [A] of a touch's loaded samples."""
        angles, residual = np.asarray(angles, float).reshape(-1, 2), np.asarray(residual, float).reshape(-1, 2)
        length = self.calibration.antenna_length
        if len(angles) < MIN_LOADED_SAMPLES:
            return DistanceEstimate(math.nan, math.inf, len(angles))
        a = self.calibration.k * joint_weights(angles[0, 1])
        s, s_sigma = _slope(angles, residual, a)
        if not (math.isfinite(s) and s > 0):
            return DistanceEstimate(math.nan, math.inf, len(angles))
        distance = min(1.0 / s, length)
        return DistanceEstimate(distance, min(s_sigma / s ** 2, length), len(angles))


def calibrate(touches, post_distance: float, antenna_length: float, source: str = '') -> ShaftCalibration:
    """The constants k_j from touches of a post at a known ``post_distance`` along the shaft:
    each touch's (angles (T, 2), residual (T, 2)) loaded samples. Per joint, the pooled slope of
    residual against w_j * angle (each touch with its own intercept) is k_j / d."""
    if not (math.isfinite(post_distance) and 0 < post_distance <= antenna_length):
        raise ValueError(f'the post must be on the shaft: 0 < distance <= {antenna_length}, got {post_distance!r}')
    k = []
    for j in range(2):
        sxy = sxx = 0.0
        for angles, residual in touches:
            angles, residual = np.asarray(angles, float).reshape(-1, 2), np.asarray(residual, float).reshape(-1, 2)
            if len(angles) < MIN_LOADED_SAMPLES:
                continue
            x = joint_weights(angles[0, 1])[j] * angles[:, j]
            x, y = x - x.mean(), residual[:, j] - residual[:, j].mean()
            sxy += float(np.sum(x * y))
            sxx += float(np.sum(x * x))
        if sxx <= 0 or sxy <= 0:
            raise ValueError(f'joint {j} did not bend the rod in any touch: push the post with both joints')
        k.append(post_distance * sxy / sxx)
    return ShaftCalibration(tuple(k), float(antenna_length), source)
