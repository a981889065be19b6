"""Contact from the antenna's own signals, on synthetic signals whose contact times are known."""
import math

import numpy as np
import pytest

from contour_net.hardware.contact_sensing import (BandEnergy, CurrentResidualDetector, FreeMotionModel, Hysteresis,
                                                  VibrationDetector, detection_figures)

RATE = 50.0                                     # the control period of the antenna, Hz
TRUE = np.array([[0.8, 0.12, 0.05, 0.02],       # kv, kc, ka, i0 of each joint [A per rad/s, A, A per rad/s^2, A]
                 [1.1, 0.09, 0.03, -0.01]])
NOISE = 0.01                                    # A, current noise (std)


def contact_schedule(rng, seconds, rate, count, shortest, longest, free_start):
    """(T,) bool: ``count`` contacts of random length at random times after ``free_start`` s."""
    truth = np.zeros(int(seconds * rate), bool)
    for start in np.sort(rng.uniform(free_start, seconds - longest - 1, count)):
        k = int(start * rate)
        if not truth[max(0, k - int(rate)):k + int(longest * rate) + int(rate)].any():   # a second apart at least
            truth[k:k + int(rng.uniform(shortest, longest) * rate)] = True
    return truth


def antenna_signals(seed, minutes=10.0, contacts=60):
    """Velocity, acceleration and current of two joints sweeping like the searching CPG; on
    contact the pushing joint slows and draws a load current (as a stalled servo does)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(minutes * 60 * RATE)) / RATE
    velocity = 0.25 * np.stack([np.cos(2 * math.pi * 0.1 * t), np.sin(2 * math.pi * 0.1 * t)], axis=1)
    truth = contact_schedule(rng, minutes * 60, RATE, contacts, 0.2, 1.0, free_start=12.0)
    load = np.where(truth[:, None], np.array([0.12, 0.08]) * rng.uniform(0.8, 1.2, (len(t), 1)), 0.0)
    velocity = np.where(truth[:, None], 0.2 * velocity, velocity)
    acceleration = np.gradient(velocity, 1 / RATE, axis=0)
    current = (np.einsum('tjk,jk->tj', FreeMotionModel._design(velocity, acceleration), TRUE) + load
               + rng.normal(0, NOISE, velocity.shape))
    return velocity, acceleration, current, truth


def test_the_free_motion_model_recovers_the_friction_and_inertia_terms():
    velocity, acceleration, current, truth = antenna_signals(seed=1)
    free = slice(0, int(10 * RATE))                       # the first 10 s have no contact
    assert not truth[free].any()
    model = FreeMotionModel.fit(velocity[free], acceleration[free], current[free])
    np.testing.assert_allclose(model.coefficients[:, [0, 1, 3]], TRUE[:, [0, 1, 3]], atol=0.01)
    np.testing.assert_allclose(model.noise, NOISE, rtol=0.15)


def test_a_touch_during_the_free_motion_is_left_out_of_its_fit():
    """The antenna started against something: a fifth of the fitting stretch loaded by a bent rod
    (an ampere, as a flexible shaft held for seconds draws). The fit is the one of the free samples
    alone, not a noise of amperes that would hide every later touch."""
    velocity, acceleration, current, _ = antenna_signals(seed=1)
    free = slice(0, int(10 * RATE))
    loaded = current[free].copy()
    loaded[100:200, 0] += np.linspace(0.2, 1.2, 100)
    model = FreeMotionModel.fit(velocity[free], acceleration[free], loaded)
    np.testing.assert_allclose(model.coefficients[:, [0, 1, 3]], TRUE[:, [0, 1, 3]], atol=0.01)
    np.testing.assert_allclose(model.noise, NOISE, rtol=0.15)


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_the_current_residual_finds_every_contact_within_two_periods_and_no_false_ones(seed):
    velocity, acceleration, current, truth = antenna_signals(seed)
    free = slice(0, int(10 * RATE))
    detector = CurrentResidualDetector(FreeMotionModel.fit(velocity[free], acceleration[free], current[free]),
                                       Hysteresis(on=5.0, off=2.5, min_on=2, min_off=3))
    figures = detection_figures(truth, detector.run(velocity, acceleration, current), RATE)
    print(f'current residual, noise {NOISE} A, seed {seed}: {figures["contacts"]} contacts, '
          f'{figures["missed"]} missed, latency max {figures["latency_max_s"]:.3f} s, '
          f'{figures["false_per_minute"]:.2f} false per minute')
    assert figures['contacts'] >= 30 and figures['missed'] == 0
    assert max(figures['latency_periods']) <= 2           # min_on 2: the second loaded period at most
    assert figures['false_positives'] == 0


def test_a_lost_sample_changes_nothing_and_bad_rules_are_refused():
    velocity, acceleration, current, truth = antenna_signals(seed=4, minutes=1.0, contacts=5)
    free = slice(0, int(10 * RATE))
    detector = CurrentResidualDetector(FreeMotionModel.fit(velocity[free], acceleration[free], current[free]))
    flags = [detector.update(v, a, c) for v, a, c in zip(velocity[:400], acceleration[:400], current[:400])]
    before = detector.update(velocity[400], acceleration[400], current[400])
    assert detector.update(velocity[401], acceleration[401], np.array([np.nan, np.nan])) == before
    assert flags == list(CurrentResidualDetector(detector.model).run(velocity[:400], acceleration[:400], current[:400]))
    for on, off in ((1.0, 2.0), (float('nan'), 1.0), (3.0, -1.0)):
        with pytest.raises(ValueError, match='off < on'):
            Hysteresis(on=on, off=off)


def test_the_band_filter_passes_its_centre_and_stops_far_frequencies():
    rate, low, high = 1000.0, 20.0, 80.0
    t = np.arange(4000) / rate

    def steady_gain(freq):
        band = BandEnergy(rate, low, high, smoothing_s=0.5)
        for x in np.sin(2 * math.pi * freq * t):
            energy = band.update(x)
        return math.sqrt(2 * energy)                      # a sine of amplitude A has mean square A^2 / 2

    assert steady_gain(math.sqrt(low * high)) == pytest.approx(1.0, abs=0.03)   # 0 dB at the centre
    assert steady_gain(2.0) < 0.1 and steady_gain(400.0) < 0.2


def test_the_tip_accelerometer_finds_each_touch_within_20_ms():
    """1 kHz accelerometer at the tip: noise, and at each contact a damped 45 Hz ring of the rod
    plus rubbing while it lasts."""
    rate = 1000.0
    rng = np.random.default_rng(7)
    seconds = 120.0
    truth = contact_schedule(rng, seconds, rate, 40, 0.2, 0.8, free_start=5.0)
    signal = rng.normal(0, 0.02, len(truth))
    t = np.arange(len(truth)) / rate
    for start in np.flatnonzero(truth & ~np.r_[False, truth[:-1]]):
        ring = t[start:start + 500] - t[start]
        signal[start:start + 500] += 0.5 * np.exp(-ring / 0.08) * np.sin(2 * math.pi * 45 * ring)
    signal += np.where(truth, rng.normal(0, 0.1, len(truth)), 0.0)
    detector = VibrationDetector(rate, band=(20.0, 80.0), smoothing_s=0.01, rule=Hysteresis(on=8.0, off=3.0,
                                                                                             min_on=3, min_off=40))
    detector.calibrate(signal[:int(4 * rate)])
    figures = detection_figures(truth, detector.run(signal), rate)
    print(f'tip accelerometer, noise 0.02: {figures["contacts"]} contacts, {figures["missed"]} missed, '
          f'latency max {figures["latency_max_s"]:.3f} s, {figures["false_per_minute"]:.2f} false per minute')
    assert figures['contacts'] >= 20 and figures['missed'] == 0
    assert figures['latency_max_s'] <= 0.020
    assert figures['false_per_minute'] <= 0.5
