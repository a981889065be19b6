"""Where along a flexible shaft it touched, from the servos' own signals (issue 41).

A real feeler is a flexible rod. Held at distance d from the base by a smooth surface and turned
theta past the touch, a small-deflection cantilever pushes back across itself with 3 EI / d^3
times its bending there, so the joints feel

    tau = (3 EI / d) p (p . theta),    p = (du/dq)^T n_perp

where u is the shaft's direction and n_perp the unit part of the surface normal across the
shaft (sim_bridge.bending_rod is the emulator's rod; this module never reads it). p is unknown
on the robot, but its size is: du/dq has orthogonal columns of lengths cos(beta) and 1, so
p = D w with D = diag(cos beta, 1) and w a unit vector. The servo carries tau in its current, on
top of the free-motion current:

    r = (k / d) D w (w . D theta)     (r: current beyond the free-motion model, A)

with k = 3 EI / Kt, the rod's stiffness over the servos' torque constant (both joints' servos of
one model). So x = D^-1 r moves along one direction w as the rod bends, by k / d times the
motion z = D theta along it: the slope says where the rod is held, steep near the base, shallow
near the tip.

The bus resolves the angle coarsely (4096 ticks a turn: 1.5 mrad, about one sampling period's
motion), so theta is the motor's velocity integrated over the samples' times: a servo's Present
Velocity is its velocity loop's, exact in steady state (the goal is itself in the servo's units).

- ``ShaftCalibration``: k, measured on the antenna itself (``calibrate``: touches of a post at a
  known distance), written to and read from a YAML file the system file names.
- ``TouchDistance``: one touch's loaded samples (times, velocities, residual currents, while the
  motor still turns the way it touched) in; the distance and its standard error out. Each joint
  has its own intercept: the angle at the touch is not known (it lies between two samples).
"""
from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass

import numpy as np
import yaml

CALIBRATION_FORMAT = 1
# A touch needs this many loaded samples to carry a distance: their difference is the slope (each
# joint has its own intercept); its scatter is known from the free-motion noise, or from a third sample.
MIN_LOADED_SAMPLES = 2


class CalibrationError(ValueError):
    """A calibration file that cannot be used, naming it and why."""


def elevation_scale(beta) -> np.ndarray:
    """(2,) D's diagonal, (cos beta, 1): how far each joint moves the shaft across itself per radian."""
    return np.array([math.cos(float(beta)), 1.0])


@dataclass(frozen=True)
class ShaftCalibration:
    """k = 3 EI / Kt [A length/rad], in the length units of ``antenna_length``: the current per
    radian past a touch at unit distance."""

    current_per_radian: float
    antenna_length: float
    source: str = ''                   # how it was measured (the routine, the post's distance, the touches)

    def __post_init__(self):
        try:
            k = float(self.current_per_radian)
        except (TypeError, ValueError):
            raise ValueError(f'current_per_radian must be a number, got {self.current_per_radian!r}') from None
        if not (math.isfinite(k) and k > 0):
            raise ValueError(f'current_per_radian must be a finite number > 0, got {self.current_per_radian!r}')
        if not (math.isfinite(self.antenna_length) and self.antenna_length > 0):
            raise ValueError(f'antenna_length must be > 0, got {self.antenna_length!r}')
        object.__setattr__(self, 'current_per_radian', k)

    def write(self, path: str) -> None:
        """Write the calibration as YAML, atomically (a stop mid-write leaves the old file or none)."""
        text = yaml.safe_dump({'format': CALIBRATION_FORMAT, 'current_per_radian': self.current_per_radian,
                               'antenna_length': float(self.antenna_length), 'source': self.source},
                              sort_keys=False)
        folder = os.path.dirname(os.path.abspath(path))
        os.makedirs(folder, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix='.calibration-', suffix='.yaml')
        try:
            with os.fdopen(fd, 'w') as f:
                f.write('# contour-net calibrate-contact: the flexible shaft\'s current per radian past a touch at unit distance\n')
                f.write(text)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    @classmethod
    def read(cls, path: str) -> 'ShaftCalibration':
        """The calibration in ``path`` (a relative one not found here: in the package's config/, as
        config/contact_calibration_emulated.yaml is named); CalibrationError naming the file for one
        missing or unusable."""
        path = calibration_path(path)
        try:
            with open(path) as f:
                data = yaml.safe_load(f)
        except OSError as exc:
            raise CalibrationError(f'contact calibration {path}: cannot read it: {exc.strerror or exc} (measure one on '
                                   f'the antenna with `contour-net calibrate-contact`, README "A flexible shaft")') from None
        except yaml.YAMLError as exc:
            raise CalibrationError(f'contact calibration {path}: not YAML: {exc}') from None
        if not isinstance(data, dict) or data.get('format') != CALIBRATION_FORMAT:
            raise CalibrationError(f'contact calibration {path}: not a calibration of format {CALIBRATION_FORMAT} '
                                   f'(write one with `contour-net calibrate-contact`)')
        try:
            return cls(data['current_per_radian'], float(data['antenna_length']), str(data.get('source', '')))
        except (KeyError, TypeError, ValueError) as exc:
            raise CalibrationError(f'contact calibration {path}: {exc}') from None


def calibration_path(path: str) -> str:
    """``path``, or for a relative one that is not here, the package's config/ file of that name."""
    if os.path.isabs(path) or os.path.exists(path):
        return path
    from contour_net.model.params import config_dir
    try:
        packaged = config_dir() / path
    except FileNotFoundError:
        return path
    return str(packaged) if packaged.is_file() else path


@dataclass(frozen=True)
class DistanceEstimate:
    distance: float          # along the shaft from its base, in the calibration's length units
    sigma: float             # its standard error (inf when the touch cannot carry one)
    samples: int             # loaded samples used


def touch_slope(times, velocity, residual, beta, noise=None, baseline=False):
    """(slope, its standard error): the k / d of one touch in current per radian (k = 1), from its
    loaded samples: ``times`` (T,) [s], ``velocity`` (T, 2) [rad/s], ``residual`` (T, 2) [A], the
    shaft's elevation ``beta`` at the touch, ``noise`` (2,) the residual's standard deviation per
    joint (None: from the fit's own scatter, which needs T >= 3). ``baseline``: row 0 is the last
    sample before the touch, unloaded (it then needs only two loaded rows after it). (nan, inf) when
    the samples do not bend the rod.

    The line through the loaded samples has its own intercept (the touch came between two
    samples, at an angle not known). With a baseline the touch came after it, so the line cannot
    reach the baseline's current before the baseline's angle; one that would (noise flattening it)
    is fitted instead through the baseline's point, where the touch came at the earliest."""
    times = np.asarray(times, float)
    velocity, residual = np.asarray(velocity, float).reshape(-1, 2), np.asarray(residual, float).reshape(-1, 2)
    first = 1 if baseline else 0
    if len(times) - first < MIN_LOADED_SAMPLES or len(velocity) != len(times) or len(residual) != len(times):
        return math.nan, math.inf
    steps = np.diff(times)[:, None] * (velocity[1:] + velocity[:-1]) / 2          # trapezoids
    theta = np.vstack([np.zeros((1, 2)), np.cumsum(steps, axis=0)])
    scale = elevation_scale(beta)
    z_all, x_all = theta * scale, residual / scale
    z, x = z_all[first:], x_all[first:]
    zc, xc = z - z.mean(axis=0), x - x.mean(axis=0)
    _, vectors = np.linalg.eigh(xc.T @ xc)
    w = vectors[:, -1]                                   # the direction the rod is loaded along
    zw, xw = zc @ w, xc @ w
    szz = float(zw @ zw)
    if szz <= 0:
        return math.nan, math.inf
    slope = float(zw @ xw) / szz
    points = len(z)
    if baseline:
        if float(np.mean((z - z_all[0]) @ w)) < 0:
            w = -w                                       # w the way the motors turned past the baseline
        za, xa = (z - z_all[0]) @ w, (x - x_all[0]) @ w  # from the baseline
        if float(np.mean(za)) > 0 and float(np.mean(xa)) > slope * float(np.mean(za)):
            szz = float(za @ za)                         # the free line reaches zero before the baseline
            slope, zw, xw, points = float(za @ xa) / szz, za, xa, len(za) + 1
    if noise is not None:
        var = float(np.sum((w / scale) ** 2 * np.asarray(noise, float) ** 2))
    elif points > 2:
        var = float(np.sum((xw - slope * zw) ** 2)) / (points - 2)
    else:
        var = math.inf
    return slope, math.sqrt(var / szz)


# Points along the shaft the distance's posterior is evaluated at.
POSTERIOR_POINTS = 400


class TouchDistance:
    """One touch's distance from its loaded samples (``touch_slope``) and the calibration.

    The slope is k / d with a Gaussian error, so k / slope is long-tailed towards the tip: a
    slope flattened by noise puts the touch far out, or past the shaft's end. The distance given
    is instead the median of its posterior, the touch anywhere on the shaft alike (a uniform prior
    on (0, L]), and its sigma the posterior's half 68 % interval: what makes the error's spread
    (its 90th percentile, not only its median) small."""

    def __init__(self, calibration: ShaftCalibration):
        self.calibration = calibration
        length = calibration.antenna_length
        self.grid = length * (np.arange(POSTERIOR_POINTS) + 0.5) / POSTERIOR_POINTS

    def estimate(self, times, velocity, residual, beta, noise=None, baseline=False) -> DistanceEstimate:
        slope, slope_sigma = touch_slope(times, velocity, residual, beta, noise, baseline)
        samples = len(np.atleast_1d(times)) - int(baseline)
        return self.from_slope(slope, slope_sigma, samples)

    def from_slope(self, slope: float, slope_sigma: float, samples: int = 0) -> DistanceEstimate:
        """The distance of a touch of ``slope`` (k = 1) with standard error ``slope_sigma``."""
        length, k = self.calibration.antenna_length, self.calibration.current_per_radian
        if not (math.isfinite(slope) and math.isfinite(slope_sigma) and slope_sigma >= 0) or \
                (slope <= 0 and slope_sigma == 0):
            return DistanceEstimate(math.nan, math.inf, samples)
        if slope_sigma <= 1e-6 * abs(slope):                        # noise-free: the closed form
            return DistanceEstimate(min(k / slope, length), 0.0, samples)
        weight = np.exp(-0.5 * ((k / self.grid - slope) / slope_sigma) ** 2)
        total = float(weight.sum())
        if not total > 0:                                           # nowhere on the shaft: no distance
            return DistanceEstimate(math.nan, math.inf, samples)
        cdf = np.cumsum(weight) / total
        low, median, high = np.interp([0.16, 0.5, 0.84], cdf, self.grid)
        return DistanceEstimate(float(median), float(max(high - low, 0.0) / 2), samples)


def calibrate(touches, post_distance: float, antenna_length: float, source: str = '') -> ShaftCalibration:
    """k from touches of a post at a known ``post_distance`` along the shaft: each touch's
    (times, velocity, residual, beta[, baseline]) loaded samples, as ``TouchDistance`` takes them. k is the
    post's distance times the touches' slope, weighted by how far each bent the rod."""
    if not (math.isfinite(post_distance) and 0 < post_distance <= antenna_length):
        raise ValueError(f'the post must be on the shaft: 0 < distance <= {antenna_length}, got {post_distance!r}')
    slopes, weights = [], []
    for times, velocity, residual, beta, *baseline in touches:
        slope, sigma = touch_slope(times, velocity, residual, beta, baseline=bool(baseline and baseline[0]))
        if math.isfinite(slope) and slope > 0 and math.isfinite(sigma) and sigma > 0:
            slopes.append(slope)
            weights.append(1.0 / sigma ** 2)
    if len(slopes) < 3:
        raise ValueError(f'{len(slopes)} of {len(touches)} touches bent the rod measurably: need 3 or more '
                         f'(push the post further, or more often)')
    slope = float(np.average(slopes, weights=weights))
    return ShaftCalibration(post_distance * slope, float(antenna_length), source)


@dataclass(frozen=True)
class SensedTouch:
    """A touch's distance, once its loaded samples are in: stamped at the period the detector
    first reported it (the stamp of the CPG's event for it)."""

    onset_ns: int               # the stamp of that period [ns]
    joints: np.ndarray          # (2,) the joint angles at that period
    estimate: DistanceEstimate
    loaded: tuple = ()          # its samples, as ``calibrate`` takes them: (times, velocity, residual, beta, baseline)


# The motor still turns the way it touched while each joint's velocity stays within this of its
# velocity before the touch [rad/s]: a Dynamixel X reports velocity in 0.024 rad/s steps.
SAME_MOTION = 0.03
# Periods before the detector's onset that may hold the touch's first loaded samples (it needs
# min_on periods over its threshold to report one).
LOOK_BACK = 3
# A sample is loaded at this many noise deviations of some joint's residual. An unloaded sample
# before the touch, over the threshold by noise, lies off the touch's line and flattens its slope
# (the distance comes out long): on six scenes the p90 error was 17 % of the shaft at 2.5
# deviations, 8 % at 4 (docs/MODEL.md).
LOADED_DEVIATIONS = 4.0


class TouchSampler:
    """The loaded samples of each touch, period by period, and its distance once they are in.

    ``update`` takes one period: its stamp [ns], joint angles, velocities [rad/s], the residual current
    beyond the free-motion model [A] and the detector's contact decision. A touch's samples are
    the periods from the first loaded one (some joint's residual at ``loaded`` times its noise or
    more, up to LOOK_BACK periods before the reported onset) while the motors still turn the
    way they turned before it (the CPG's answer to the touch, and its inertia current, end them),
    with the unloaded period before the first as their baseline (``touch_slope``). The distance is
    estimated at the first period past them and returned (a ``SensedTouch``); None otherwise."""

    def __init__(self, distance: TouchDistance, noise, loaded: float = LOADED_DEVIATIONS):
        self.distance = distance
        self.noise = np.asarray(noise, float)
        self.loaded = float(loaded)
        self.recent = []                 # the last LOOK_BACK + 2 periods: (stamp ns, q, v, r, level)
        self.samples = None              # the open touch's samples: its baseline (if any), then the loaded ones
        self.baseline = False
        self.onset = None                # (stamp ns, joints) where the detector reported it
        self.before = None               # the velocity before the touch
        self.was_contact = False

    def update(self, stamp_ns: int, joints, velocity, residual, contact: bool, level: float | None = None):
        """``level``: how loaded the period is, in noise standard deviations (the detector's; None:
        the residual's own)."""
        residual = np.asarray(residual, float)
        if level is None:
            level = float(np.max(np.abs(residual) / np.maximum(self.noise, 1e-12)))
        period = (int(stamp_ns), np.asarray(joints, float), np.asarray(velocity, float), residual, level)
        done = None
        if contact and not self.was_contact:
            done = self._close()
            self._open(period)
        elif self.samples is not None:
            if self._same_motion(period[2]) and period[4] >= self.loaded:
                self.samples.append(period)
            elif self._same_motion(period[2]):
                pass                                        # between loaded samples: wait for the next
            else:
                done = self._close()
        self.was_contact = contact
        self.recent = (self.recent + [period])[-(LOOK_BACK + 2):]
        return done

    def _open(self, period) -> None:
        history = self.recent[-(LOOK_BACK + 1):]
        self.before = history[0][2] if history else period[2]
        self.samples = [p for p in history + [period] if p[4] >= self.loaded and self._same_motion(p[2])]
        earlier = [p for p in self.recent + [period] if self.samples and p[0] < self.samples[0][0]]
        self.baseline = bool(earlier) and earlier[-1][4] < self.loaded and self._same_motion(earlier[-1][2])
        if self.baseline:
            self.samples.insert(0, earlier[-1])
        self.onset = (period[0], period[1])

    def _same_motion(self, velocity) -> bool:
        return bool(np.all(np.abs(velocity - self.before) <= SAME_MOTION))

    def _close(self):
        if self.samples is None:
            return None
        samples, (onset_ns, joints), baseline = self.samples, self.onset, self.baseline
        self.samples = self.onset = None
        if len(samples) <= int(baseline):
            return SensedTouch(onset_ns, joints, DistanceEstimate(math.nan, math.inf, 0))
        stamps, _, v, r, _ = (np.array(x) for x in zip(*samples))
        times = (stamps - stamps[0]) * 1e-9
        return SensedTouch(onset_ns, joints, self.distance.estimate(times, v, r, joints[1], self.noise, baseline),
                           (times, v, r, float(joints[1]), baseline))

    def flush(self):
        """The open touch's distance, when the signals stop (None if none is open)."""
        return self._close()


class FlexibleShaftSensing:
    """contact_node's sensing of a flexible shaft, one period at a time, for the node and the offline
    chain alike: the motor-current contact sensor, a push reported as a new touch (PushedAgain),
    and each touch placed along the shaft (TouchSampler) once the free-motion current is known."""

    def __init__(self, sensor, calibration: ShaftCalibration, settle: int | None = None):
        from contour_net.hardware.contact_sensing import PushedAgain
        self.sensor = sensor                      # a CurrentContactSensor
        self.distance = TouchDistance(calibration)
        rule = sensor.rule                        # a touch let go of and touched again: the detector's thresholds
        pushes = {} if settle is None else {'settle': settle}      # None: PushedAgain's own
        self.pushed = PushedAgain(dip=rule.off, again=rule.on, again_periods=rule.min_on, **pushes)
        self.sampler = None

    def update(self, stamp_ns: int, position, velocity, current) -> tuple:
        """(contact to report, a SensedTouch closed this period or None)."""
        contact = self.sensor.update(stamp_ns * 1e-9, velocity, current)
        if self.sensor.residual is None:           # still fitting the free-motion current
            return contact, None
        if self.sampler is None:
            self.sampler = TouchSampler(self.distance, self.sensor.detector.model.noise)
        contact = self.pushed.update(contact, self.sensor.level)
        return contact, self.sampler.update(stamp_ns, position, velocity, self.sensor.plain_residual, contact,
                                            self.sensor.level)

    def flush(self):
        """The open touch, when the signals stop (None if none)."""
        return self.sampler.flush() if self.sampler is not None else None

