"""Calibrating a flexible shaft on the antenna itself: touches of a post at a known distance
(``contour-net calibrate-contact``; issue 41).

The estimator (contour_net.hardware.contact_distance) needs one constant, k = 3 EI / Kt: the
rod's stiffness over the servos' torque constant. Neither is on a data sheet to the precision
needed (a rod's EI varies with its diameter to the fourth power; a servo's torque constant with
its winding and temperature), so it is measured where it is used:

1. the user stands a thin post beside the antenna, on its +alpha side, so that turning alpha up
   from the start pose the shaft meets it ``distance`` from its base;
2. ``free_motion``: the joints swing away from the post and back, and the free-motion current
   model is fitted (as contact_node does at start);
3. ``touches``: from the start pose (both joints brought back to it by position feedback before
   each push), alpha turns up until the current says contact, pushes on a few periods, and turns
   back, until that many touches have loaded samples (three times as many pushes at most); each
   gives a slope k / distance;
4. k is written to a YAML file (ShaftCalibration.write) that contact_node's ``contact_calibration``
   names.

The routine drives anything with ``read(patient=True)`` (a JointReading; a lost status asked again
within the driver's patience) and ``write_velocity(v)``: the
Dynamixel driver on a real bus or on the emulated one. It paces itself at ``period_s`` of wall
time, as the driver node does, and times each reading by the servo's own clock (its Realtime
Tick, where the reading has one): a late period then integrates what the servo really did in it.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from contour_net.hardware.contact_distance import SAME_MOTION, ShaftCalibration, TouchDistance, TouchSampler, calibrate
from contour_net.hardware.contact_sensing import CurrentContactSensor, Hysteresis
from contour_net.hardware.dynamixel import ServoClock


# Steady periods a search needs before a contact counts: past the start's inertia current, and
# more than the sampler's LOOK_BACK, so a touch's velocity before it is the search's.
SETTLE_PERIODS = 5
HOME_TOLERANCE = 0.002     # rad: a joint this close to the start pose is back
HOME_PERIODS = 5           # the return's time constant [periods]
MIN_SPEED = 0.03           # rad/s: the slowest return, over one step of a Dynamixel X's velocity (0.024)


@dataclass(frozen=True)
class PostRoutine:
    """How the routine moves: its speeds [rad/s] and durations [periods]."""

    period_s: float = 0.02
    free_periods: int = 200          # swinging in the air, away from the post (fits the free-motion current)
    swing_speed: float = 0.12        # the free swing's peak joint speed
    touches: int = 10
    touch_speed: float = 0.1         # alpha's speed into the post: a touch of the searching circle's speed
    push_periods: int = 3            # on past the detected touch, at most
    max_push_current: float = 1.0    # A: and no further than this (well under an X-series' current limit)
    back_periods: int = 10           # back further than it came, so the rod is free again
    max_search_periods: int = 500    # turning up this long without touching: no post there

    def __post_init__(self):
        if not (self.period_s > 0 and self.swing_speed > 0 and self.touch_speed > 0 and self.max_push_current > 0):
            raise ValueError('period_s, the speeds and max_push_current must be > 0')
        if min(self.free_periods, self.touches, self.push_periods, self.back_periods, self.max_search_periods) < 1:
            raise ValueError('every count of periods and touches must be >= 1')


class NoPost(RuntimeError):
    """The shaft turned up for max_search_periods without touching anything."""


def calibrate_on_post(servos, distance: float, antenna_length: float, routine: PostRoutine = PostRoutine(),
                      progress=None) -> ShaftCalibration:
    """Run the routine on ``servos`` (two joints) and return the calibration. ``progress(text)``
    is told each step. The caller turns torque on before and off after, whatever happens."""
    say = progress or (lambda text: None)
    clock = _Pace(routine.period_s)
    sensor = CurrentContactSensor(routine.free_periods // 2, Hysteresis(on=5.0, off=2.5, min_on=2, min_off=3),
                                  deadband=0.03)
    say(f'swinging away from the post for {routine.free_periods * routine.period_s:.1f} s (free-motion current)')
    reading = servos.read(patient=True)
    home = np.asarray(reading.position, float)       # every search starts here
    for k in range(routine.free_periods):
        phase = 2 * math.pi * k / routine.free_periods
        # alpha away from the post and back (never past the start), beta up and down around it
        reading, _ = _step(servos, sensor, clock,
                           [-routine.swing_speed * math.sin(phase), routine.swing_speed * math.sin(2 * phase)])
    if not sensor.calibrated:
        raise RuntimeError(f'the free-motion current could not be fitted: {sensor.calibration_problem}')
    sampler = TouchSampler(TouchDistance(ShaftCalibration(1.0, antenna_length)), sensor.detector.model.noise)
    loaded = []
    for touch in range(3 * routine.touches):        # until that many touches loaded the rod measurably
        if len(loaded) >= routine.touches:
            break
        reading = _return_to(servos, sensor, clock, sampler, home, reading, routine)
        reached, reading = _search(servos, sensor, clock, sampler, routine)
        touched_at = float(reading.position[0])
        for _ in range(routine.push_periods):      # a late period pushes further: stop short of the limit
            reading, _ = _step(servos, sensor, clock, [routine.touch_speed, 0.0], sampler)
            if np.nanmax(np.abs(reading.current)) >= routine.max_push_current:
                break
        for _ in range(reached + routine.push_periods + routine.back_periods):
            reading, done = _step(servos, sensor, clock, [-routine.touch_speed, 0.0], sampler, want_touch=True)
            if done is not None and done.loaded:
                loaded.append(done.loaded)
        say(f'push {touch + 1}: touched at alpha {touched_at:+.3f} rad after {reached + 1} periods; '
            f'{len(loaded)} of {routine.touches} touches with loaded samples')
    servos.write_velocity(np.zeros(2))
    return calibrate(loaded, distance, antenna_length,
                     source=f'calibrate-contact: {len(loaded)} touches of a post at {distance:g} along the shaft')


def _return_to(servos, sensor, clock, sampler, home, reading, routine):
    """Both joints back to ``home`` by position feedback, then stopped: the swing and the back-off
    are velocity commands, and a late period (a loaded host) carries a joint further than planned,
    so without this the searches drift (a shaft a little low passes under a short post)."""
    for _ in range(routine.max_search_periods):
        error = home - np.asarray(reading.position, float)
        far = np.abs(error) > HOME_TOLERANCE
        if not far.any():
            break
        speed = np.clip(np.abs(error) / (HOME_PERIODS * routine.period_s), MIN_SPEED, routine.touch_speed)
        reading, _ = _step(servos, sensor, clock, np.where(far, np.sign(error) * speed, 0.0), sampler)
    else:
        raise RuntimeError(f'the joints did not come back to the start pose {np.round(home, 3).tolist()} rad '
                           f'within {routine.max_search_periods} periods (at {np.round(reading.position, 3).tolist()})')
    reading, _ = _step(servos, sensor, clock, [0.0, 0.0], sampler)
    return reading


def _search(servos, sensor, clock, sampler, routine):
    """Alpha turning up until a touch: (periods it took, reading then). A contact counts only
    after SETTLE_PERIODS periods of steady motion without one: starting to turn draws an
    inertia current the free swing's gentle accelerations did not teach the model, and on a
    loaded host the detector took that for a touch, push after push, while the back-offs carried
    the shaft ever further from the post (0 of 6 touches loaded in 9 pushes, one CI run)."""
    steady = 0
    for k in range(routine.max_search_periods):
        reading, contact = _step(servos, sensor, clock, [routine.touch_speed, 0.0], sampler)
        if contact and steady >= SETTLE_PERIODS:
            return k, reading
        moving = abs(float(reading.velocity[0]) - routine.touch_speed) <= SAME_MOTION
        steady = steady + 1 if moving and not contact else 0
    raise NoPost(f'alpha turned up {routine.max_search_periods * routine.period_s * routine.touch_speed:.2f} '
                 f'rad without touching: is the post on the +alpha side, within reach?')


def _step(servos, sensor, clock, velocity, sampler=None, want_touch=False):
    """One period: command, wait for the period's end, read, decide; (reading, contact), or with
    ``want_touch`` (reading, the touch the sampler closed this period, None if none)."""
    servos.write_velocity(np.asarray(velocity, float))
    clock.wait()
    reading = servos.read(patient=True)        # a status lost on a noisy bus is asked again, as the driver node does
    stamp_ns = clock.stamp_ns(reading)
    contact = sensor.update(stamp_ns * 1e-9, reading.velocity, reading.current)
    touch = None
    if sampler is not None and sensor.residual is not None:
        touch = sampler.update(stamp_ns, reading.position, reading.velocity, sensor.residual, contact)
    return (reading, touch) if want_touch else (reading, contact)


class _Pace:
    """Waits for the end of each period of wall time (catching up, not bunching, when late), and
    says when a reading was sampled: by the servo's Realtime Tick where it has one, else now."""

    def __init__(self, period_s: float):
        self.period_s = period_s
        self.next = time.monotonic() + period_s
        self.servo_clock = ServoClock()

    def stamp_ns(self, reading) -> int:
        servo_ms = getattr(reading, 'servo_ms', None)
        return time.monotonic_ns() if servo_ms is None else self.servo_clock.stamp_ns(servo_ms)

    def wait(self) -> None:
        delay = self.next - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        self.next = max(self.next + self.period_s, time.monotonic())
