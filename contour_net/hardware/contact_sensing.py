"""Contact from the antenna's own signals: the ROS-free core of a contact node (issue 13, item 3).

A real antenna has no simulator to say "contact". Two signals it does have:

- **motor current** (a Dynamixel's Present Current): in free motion it follows the commanded
  motion (viscous and Coulomb friction, inertia); pushing against an object adds a load the
  free-motion model does not explain. ``FreeMotionModel`` is fitted by least squares on a
  stretch of free motion; ``CurrentResidualDetector`` reports contact while the residual
  stays out of the free-motion band.
- **a tip accelerometer**: touching an object sets the rod vibrating; ``VibrationDetector``
  reports contact while the signal's energy in a frequency band stays high.

Both decide with hysteresis (an ``on`` level to enter contact, a lower ``off`` level to leave)
and minimum durations (``min_on`` periods above to enter, ``min_off`` below to leave), so noise
neither makes nor breaks a contact. Both take one sample per control period (``update``) and
also whole recorded signals (``run``), with the same arithmetic.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Hysteresis:
    """Enter at ``on`` for ``min_on`` periods in a row, leave below ``off`` for ``min_off``."""

    on: float
    off: float
    min_on: int = 2
    min_off: int = 3

    def __post_init__(self):
        if not (math.isfinite(self.on) and math.isfinite(self.off) and 0 <= self.off < self.on):
            raise ValueError(f'need 0 <= off < on, got on={self.on!r}, off={self.off!r}')
        if self.min_on < 1 or self.min_off < 1:
            raise ValueError(f'min_on and min_off must be >= 1, got {self.min_on}, {self.min_off}')


class _Decider:
    """The hysteresis state machine over a level per period."""

    def __init__(self, rule: Hysteresis):
        self.rule = rule
        self.contact = False
        self._count = 0

    def update(self, level: float) -> bool:
        if not math.isfinite(level):
            return self.contact              # a lost sample changes nothing
        crossing = level >= self.rule.on if not self.contact else level < self.rule.off
        self._count = self._count + 1 if crossing else 0
        if self._count >= (self.rule.min_off if self.contact else self.rule.min_on):
            self.contact = not self.contact
            self._count = 0
        return self.contact

    def reset(self) -> None:
        self.contact, self._count = False, 0


MIN_EACH_WAY = 10      # samples moving each way a joint needs before its current offset is fitted
MIN_FIT_SAMPLES = 10   # samples of free motion a joint's fit needs
# A free-motion sample is loaded, and left out of the fit, beyond this many robust standard
# deviations (1.4826 median absolute deviations) of the trimmed fit's residual: Gaussian noise
# loses 1 sample in 1.7 million at 5.
OUTLIER_SPREADS = 5.0
MAX_REFITS = 20        # concentration steps at most
TRIMMED_FRACTION = 0.6  # the share of samples the trimmed fit keeps: a touch may load the rest


def _robust_fit(design: np.ndarray, observed: np.ndarray) -> tuple:
    """(solution, residual, kept) of ``design @ x = observed`` without the samples a touch loaded.

    A touch during the free motion (a flexible shaft held for seconds draws amperes) is not
    friction, and least squares would fold it into the coefficients and the noise. So: the fit of
    the TRIMMED_FRACTION of samples it explains best, refitted on them until they stay the same
    (least trimmed squares' concentration steps), then of every sample within OUTLIER_SPREADS
    robust standard deviations of that fit. On clean free motion that is least squares on all."""
    kept = np.ones(len(observed), dtype=bool)
    size = max(MIN_FIT_SAMPLES, int(np.ceil(TRIMMED_FRACTION * len(observed))))
    for _ in range(MAX_REFITS):
        solution, *_ = np.linalg.lstsq(design[kept], observed[kept], rcond=None)
        residual = observed - design @ solution
        best = np.zeros(len(observed), dtype=bool)
        best[np.argsort(np.abs(residual))[:size]] = True
        if np.array_equal(best, kept):
            break
        kept = best
    spread = OUTLIER_SPREADS * 1.4826 * float(np.median(np.abs(residual[kept] - np.median(residual[kept]))))
    within = np.abs(residual) <= spread
    if spread > 0 and within.sum() >= MIN_FIT_SAMPLES:
        kept = within
        solution, *_ = np.linalg.lstsq(design[kept], observed[kept], rcond=None)
        residual = observed - design @ solution
    return solution, residual, kept


class FreeMotionModel:
    """Current of each joint in free motion: i = kv v + kc sign(v) + ka a + i0, per joint.

    Fitted by least squares (``fit``) on free motion, where v is the joint velocity and a its
    change per second; ``residual`` is what a contact adds.

    ``deadband``: a servo reports its velocity in steps (a Dynamixel X: 0.024 rad/s), so near
    zero the sign of the motion, and with it the Coulomb friction, is unknown; the joint may
    also be sticking. There the friction may be anything in [-|kc|, |kc|] and the residual is
    the distance of the current from that band. Samples inside it are not used for the fit.
    A joint seen moving one way only has its offset i0 taken as 0 (with one sign, kc and i0
    are the same column).
    """

    def __init__(self, coefficients: np.ndarray, noise: np.ndarray, deadband: float = 0.0):
        self.coefficients = np.asarray(coefficients, float)    # (joints, 4): kv, kc, ka, i0
        self.noise = np.asarray(noise, float)                  # (joints,) residual std in free motion
        self.deadband = float(deadband)                        # |v| at or below this: sign unknown [rad/s]

    @staticmethod
    def _design(velocity: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
        return np.stack([velocity, np.sign(velocity), acceleration, np.ones_like(velocity)], axis=-1)

    @classmethod
    def fit(cls, velocity, acceleration, current, deadband: float = 0.0) -> 'FreeMotionModel':
        """velocity, acceleration, current: (T, joints) of free motion (no contact)."""
        velocity, acceleration, current = (np.asarray(x, float) for x in (velocity, acceleration, current))
        if velocity.ndim != 2 or velocity.shape != acceleration.shape or velocity.shape != current.shape:
            raise ValueError('velocity, acceleration and current must all be (T, joints)')
        if not (math.isfinite(deadband) and deadband >= 0):
            raise ValueError(f'deadband must be >= 0, got {deadband!r}')
        coefficients, noise = [], []
        for j in range(velocity.shape[1]):
            moving = np.abs(velocity[:, j]) > deadband
            if moving.sum() < MIN_FIT_SAMPLES:
                raise ValueError(f'need at least {MIN_FIT_SAMPLES} samples of free motion with |velocity| > {deadband:g} for '
                                 f'joint {j}, got {int(moving.sum())}')
            design = cls._design(velocity[moving, j], acceleration[moving, j])
            both_ways = min((velocity[moving, j] > 0).sum(), (velocity[moving, j] < 0).sum()) >= MIN_EACH_WAY
            if not both_ways:          # friction and offset cannot be told apart: take the offset as 0
                design[:, 3] = 0.0
            observed = current[moving, j]
            solution, residual, kept = _robust_fit(design, observed)
            coefficients.append(solution)
            noise.append(float(np.std(residual[kept])))
        return cls(np.array(coefficients), np.array(noise), deadband)

    def residual(self, velocity, acceleration, current, band: bool = True) -> np.ndarray:
        """Measured minus modelled current, per joint (any leading shape). ``band`` False: a joint
        within the deadband keeps its plain residual (no friction, sign(0) = 0) instead of the
        distance from the friction band; what the friction then adds is a constant while the joint
        sticks, which a fit with an intercept per joint takes out."""
        banded, plain = self.residuals(velocity, acceleration, current)
        return banded if band else plain

    def residuals(self, velocity, acceleration, current) -> tuple:
        """(residual, plain residual) of ``residual`` at once: contact_node wants both each period."""
        velocity, acceleration = np.asarray(velocity, float), np.asarray(acceleration, float)
        kv, kc, ka, offset = self.coefficients.T
        sign = np.sign(velocity)
        plain = np.asarray(current, float) - (velocity * kv + sign * kc + acceleration * ka + offset)
        if not self.deadband > 0:
            return plain, plain
        unknown = np.abs(velocity) <= self.deadband
        without = plain + sign * kc                                  # the friction term taken out
        band = np.sign(without) * np.maximum(np.abs(without) - np.abs(kc), 0.0)
        return np.where(unknown, band, plain), plain


class CurrentResidualDetector:
    """Contact while the largest joint residual, in units of its free-motion noise, stays high.

    on/off are in noise standard deviations (e.g. 5 and 2.5): a threshold that means the same
    on any servo once its free motion has been fitted.
    """

    def __init__(self, model: FreeMotionModel, rule: Hysteresis = Hysteresis(on=5.0, off=2.5)):
        self.model = model
        self._decider = _Decider(rule)
        self._noise = np.maximum(model.noise, 1e-12)

    def level(self, velocity, acceleration, current) -> np.ndarray:
        """The decision variable: max over joints of |residual| / noise."""
        return self.level_of(self.model.residual(velocity, acceleration, current))

    def level_of(self, residual) -> np.ndarray:
        return np.max(np.abs(residual) / self._noise, axis=-1)

    def update(self, velocity, acceleration, current) -> bool:
        return self.decide(float(self.level(velocity, acceleration, current)))

    def decide(self, level: float) -> bool:
        """The contact after one period at ``level``."""
        return self._decider.update(level)

    def run(self, velocity, acceleration, current) -> np.ndarray:
        """Contact flags for whole recorded (T, joints) signals, from a fresh state."""
        self._decider.reset()
        return np.array([self._decider.update(float(x)) for x in self.level(velocity, acceleration, current)])


class BandEnergy:
    """Energy of a signal in a frequency band: a second-order band-pass (RBJ's biquad, constant
    0 dB peak gain) followed by an exponential mean of the squared output."""

    def __init__(self, rate_hz: float, low_hz: float, high_hz: float, smoothing_s: float):
        if not 0 < low_hz < high_hz < rate_hz / 2:
            raise ValueError(f'need 0 < low < high < rate/2, got {low_hz}, {high_hz} at {rate_hz} Hz')
        centre = math.sqrt(low_hz * high_hz)
        w0 = 2 * math.pi * centre / rate_hz
        q = centre / (high_hz - low_hz)
        alpha = math.sin(w0) / (2 * q)
        a0 = 1 + alpha
        self.b = (alpha / a0, 0.0, -alpha / a0)
        self.a = (-2 * math.cos(w0) / a0, (1 - alpha) / a0)
        self.smoothing = 1 - math.exp(-1 / (smoothing_s * rate_hz))
        self.reset()

    def reset(self) -> None:
        self._x1 = self._x2 = self._y1 = self._y2 = 0.0
        self.energy = 0.0
        self._started = False

    def update(self, x: float) -> float:
        b0, b1, b2 = self.b
        a1, a2 = self.a
        if not self._started:               # start as if the first value had always been there (gravity
            self._x1 = self._x2 = x         # on an accelerometer is no step into the band)
            self._started = True
        y = b0 * x + b1 * self._x1 + b2 * self._x2 - a1 * self._y1 - a2 * self._y2
        self._x2, self._x1, self._y2, self._y1 = self._x1, x, self._y1, y
        self.energy += self.smoothing * (y * y - self.energy)
        return self.energy


class VibrationDetector:
    """Contact while the tip accelerometer's band energy stays above its quiet level.

    Calibrated on a quiet stretch (``calibrate``: the band energy's mean there), on/off are
    multiples of it (e.g. 8 and 3). Samples are one axis (scalars) or several (an Imu's x, y, z):
    the band energies of the axes add up, so a vibration counts whatever its direction and
    gravity (a constant) does not.
    """

    def __init__(self, rate_hz: float, band=(20.0, 80.0), smoothing_s: float = 0.02,
                 rule: Hysteresis = Hysteresis(on=8.0, off=3.0)):
        self.design = (rate_hz, band[0], band[1], smoothing_s)
        BandEnergy(*self.design)                     # refuse a bad band now, not at the first sample
        self.filters = []
        self._decider = _Decider(rule)
        self.quiet = None

    def _energy(self, sample) -> float:
        sample = np.atleast_1d(np.asarray(sample, float))
        if len(self.filters) != len(sample):
            self.filters = [BandEnergy(*self.design) for _ in sample]
        return sum(f.update(float(x)) for f, x in zip(self.filters, sample))

    def _reset_filters(self) -> None:
        for f in self.filters:
            f.reset()

    def calibrate(self, quiet_signal) -> float:
        """quiet_signal: (T,) or (T, axes) with no contact."""
        self._reset_filters()
        energies = [self._energy(x) for x in np.asarray(quiet_signal, float)]
        self.quiet = max(float(np.mean(energies[len(energies) // 4:])), 1e-18)   # past the filter's start-up
        return self.quiet                   # the filters go on from the quiet stretch's end

    @property
    def contact(self) -> bool:
        return self._decider.contact

    def update(self, sample) -> bool:
        if self.quiet is None:
            raise RuntimeError('calibrate on a quiet stretch first')
        return self._decider.update(self._energy(sample) / self.quiet)

    def run(self, signal) -> np.ndarray:
        self._reset_filters()
        self._decider.reset()
        return np.array([self.update(x) for x in np.asarray(signal, float)])


class AccelerometerContactSensor:
    """The contact node's core for a tip accelerometer: samples in at the sensor's rate, the
    first ``calibration_samples`` taken as quiet, then ``VibrationDetector`` decides."""

    def __init__(self, rate_hz: float, calibration_samples: int, band=(20.0, 80.0), smoothing_s: float = 0.01,
                 rule: Hysteresis = Hysteresis(on=8.0, off=3.0, min_on=3, min_off=40)):
        if calibration_samples < 10:
            raise ValueError(f'calibration_samples must be >= 10, got {calibration_samples}')
        self.detector = VibrationDetector(rate_hz, band, smoothing_s, rule)
        self.calibration_samples = int(calibration_samples)
        self._quiet = []

    @property
    def calibrated(self) -> bool:
        return self.detector.quiet is not None

    @property
    def contact(self) -> bool:
        return self.calibrated and self.detector.contact

    def update(self, sample) -> bool:
        if self.calibrated:
            return self.detector.update(sample)
        self._quiet.append(np.atleast_1d(np.asarray(sample, float)))
        if len(self._quiet) >= self.calibration_samples:
            self.detector.calibrate(np.array(self._quiet))
            self._quiet = []
        return False


def detection_figures(truth: np.ndarray, detected: np.ndarray, rate_hz: float) -> dict:
    """Latency of each true contact's detection (periods and s; None when missed) and false
    positives: detected contacts that start outside every true contact, per minute."""
    truth, detected = np.asarray(truth, bool), np.asarray(detected, bool)
    starts = np.flatnonzero(truth & ~np.r_[False, truth[:-1]])
    ends = np.flatnonzero(truth & ~np.r_[truth[1:], False])
    latencies = []
    for start, end in zip(starts, ends):
        hits = np.flatnonzero(detected[start:end + 1])
        latencies.append(int(hits[0]) if len(hits) else None)
    onsets = np.flatnonzero(detected & ~np.r_[False, detected[:-1]])
    false = [k for k in onsets if not truth[k] and not any(s <= k <= e + 1 for s, e in zip(starts, ends))]
    minutes = len(truth) / rate_hz / 60
    found = [x for x in latencies if x is not None]
    return {'contacts': len(starts), 'missed': latencies.count(None),
            'latency_periods': latencies, 'latency_max_s': (max(found) / rate_hz) if found else None,
            'false_positives': len(false), 'false_per_minute': len(false) / minutes if minutes else 0.0}


class CurrentContactSensor:
    """The contact node's core: joint states in, one contact decision per period out.

    The first ``calibration_periods`` periods in motion (some joint faster than ``deadband``)
    are taken as free motion (the antenna searching in the air, as it does when started away
    from objects): they report no contact and fit the ``FreeMotionModel``; from then on
    ``CurrentResidualDetector`` decides. Periods standing still before the motion starts
    report no contact and are not counted. The acceleration is
    the velocity's change over the stamps' time step.
    """

    def __init__(self, calibration_periods: int = 250, rule: Hysteresis = Hysteresis(on=5.0, off=2.5),
                 deadband: float = 0.0):
        if calibration_periods < 10:
            raise ValueError(f'calibration_periods must be >= 10, got {calibration_periods}')
        self.calibration_periods = int(calibration_periods)
        self.rule = rule
        self.deadband = float(deadband)
        self.detector = None
        self.calibration_problem = None        # why the fit is still waiting, if it had enough periods
        self._samples = []
        self._last = None                  # (time s, velocity) of the previous period
        self.residual = None               # the latest period's current beyond the free-motion model [A]
        self.level = None                  # its largest joint's, in noise standard deviations
        self.plain_residual = None         # the residual without the friction band at rest (for slopes)

    @property
    def calibrated(self) -> bool:
        return self.detector is not None

    def update(self, time_s: float, velocity, current) -> bool:
        velocity, current = np.asarray(velocity, float), np.asarray(current, float)
        if self._last is None or not time_s > self._last[0]:
            acceleration = np.zeros_like(velocity)
        else:
            acceleration = (velocity - self._last[1]) / (time_s - self._last[0])
        self._last = (time_s, velocity)
        if self.detector is not None:
            self.residual, self.plain_residual = self.detector.model.residuals(velocity, acceleration, current)
            self.level = float(self.detector.level_of(self.residual))
            return self.detector.decide(self.level)
        if np.any(np.abs(velocity) > self.deadband):       # standing still teaches nothing about friction
            self._samples.append((velocity, acceleration, current))
        if len(self._samples) >= self.calibration_periods:
            v, a, i = (np.array(x) for x in zip(*self._samples))
            try:
                model = FreeMotionModel.fit(v, a, i, self.deadband)
            except ValueError as exc:          # a joint barely moved: calibrate on, and say why
                self.calibration_problem = str(exc)
                return False
            self.detector = CurrentResidualDetector(model, self.rule)
            self._samples = []
        return False


class PushedAgain:
    """A flexible shaft's contact as the CPG must hear it: a touch the motors press on into is a new
    touch.

    The paper's CPG answers a contact *event* (a rising edge) with a 180 degree forward and then
    follows its circle while the contact lasts. A rigid shaft stops at the surface, so a touch ends
    as soon as the circle leaves it. A flexible one bends: after a grazing touch the circle can carry
    the motors on into the object for a whole turn, the rod ever more bent (amperes of current) and
    the CPG told nothing. So while the sensor says contact, a load that has grown for ``rising``
    periods in a row, each by more than ``step`` (in noise standard deviations), ``settle`` periods
    or more after the last event, is reported as one period without contact: the next period is a
    new event, and the CPG turns away from the push as it did from the touch. ``settle``: 10 periods
    (0.2 s). At 3 (the CPG's answer takes that long to turn the motors) a rod held at an edge or a
    corner was reported pushed again every 4 periods, each push flipping the CPG and most of them
    unplaced: on 90 unseen scenes, 843 pushes, a mean of 20.7 contacts to decide and 7 traced to 70,
    against 125, 14.8 and 3 at 10 periods (docs/MODEL.md).

    A touch let go of for a few periods and touched again is one sensed contact to the detector
    (it leaves contact only after min_off quiet periods), though the world touched twice. With
    ``dip`` and ``again`` (the detector's off and on thresholds), a load that fell below ``dip``
    (or below ``DIP_FRACTION`` of its peak since the event: a rod let go of after a hard push
    rings on above the off threshold) and has been back at ``again`` or more for
    ``again_periods`` periods in a row is a new touch, reported the same way. On 60 scenes this
    was 17 of the 36 touches the sensing missed (docs/MODEL.md)."""

    DIP_FRACTION = 0.05

    def __init__(self, rising: int = 2, step: float = 1.0, settle: int = 10, dip: float | None = None,
                 again: float | None = None, again_periods: int = 2):
        if rising < 1 or settle < 1 or not step > 0 or again_periods < 1:
            raise ValueError(f'need rising >= 1, settle >= 1, step > 0 and again_periods >= 1, got {rising}, '
                             f'{settle}, {step}, {again_periods}')
        if (dip is None) != (again is None) or (dip is not None and not 0 < dip < again):
            raise ValueError(f'need 0 < dip < again (or neither), got {dip}, {again}')
        self.rising, self.step, self.settle = int(rising), float(step), int(settle)
        self.dip, self.again, self.again_periods = dip, again, int(again_periods)
        self.peak = 0.0                  # the largest load since the last event
        self.back = 0                    # periods in a row at ``again`` or more since a dip
        self.reported = False
        self.since_event = 0
        self.grown = 0
        self.last_level = None
        self.dipped = False              # the load fell below ``dip`` (or DIP_FRACTION of its peak) since the last event
        self.pushes = 0                  # how often a push was reported as a new touch

    def update(self, contact: bool, level: float) -> bool:
        """The contact to report this period, from the sensor's decision and its level."""
        if not contact:
            self.reported, self.grown, self.last_level = False, 0, None
            self.dipped, self.back, self.peak = False, 0, 0.0
            return False
        if not self.reported:                          # a touch: the CPG's event
            self.reported, self.since_event, self.grown, self.last_level = True, 0, 0, level
            self.dipped, self.back = False, 0
            self._follow_load(level)                   # after a push: the touch's peak carries on
            return True
        self.since_event += 1
        self.grown = self.grown + 1 if self.last_level is not None and level > self.last_level + self.step else 0
        self.last_level = level
        self._follow_load(level)
        touched_again = self.dipped and self.back >= self.again_periods
        if touched_again or (self.since_event >= self.settle and self.grown >= self.rising):
            self.reported, self.pushes = False, self.pushes + 1      # one period apart, then a new event
            return False
        return True

    def _follow_load(self, level: float) -> None:
        """The dip and the load's return after it (``dip`` set)."""
        if self.dip is None:
            return
        if level < max(self.dip, self.DIP_FRACTION * self.peak):
            self.dipped, self.back = True, 0
        elif self.dipped:
            self.back = self.back + 1 if level >= self.again else 0
        self.peak = max(self.peak, level)

