"""Where a flexible shaft touched, from torque against angle (issue 41): the estimator and its
calibration against a beam solved numerically, the emulated rod against the same beam, and a bad
calibration file refused by name.

The truth here is an Euler-Bernoulli beam solved by finite differences (``beam_base_moment``):
clamped at the base turned by theta, pinned where it touched, no moment at the pin. The
estimator and the emulated rod use the closed form 3 EI theta / d; the beam never does.
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from contour_net.hardware.contact_distance import (CalibrationError, ShaftCalibration, TouchDistance, calibrate,
                                                   joint_weights)

LENGTH_UNITS = 38.0          # the model's shaft
LENGTH_M = 0.38
EI = 2.5                     # N m^2
KT = 1.78                    # N m / A


def beam_base_moment(theta: float, d: float, ei: float, nodes: int = 400) -> float:
    """The base moment [N m] of a beam clamped at x = 0 with slope ``theta``, pinned (w = 0, no
    moment) at x = d, by finite differences of EI w'''' = 0: the moment EI w'' is linear between
    the supports, so the system solved is w'' = m(x) / EI with m unknown at both ends, w(0) = 0,
    w'(0) = theta, w(d) = 0, m(d) = 0."""
    x = np.linspace(0.0, d, nodes)
    h = x[1] - x[0]
    # unknowns: w_0..w_{n-1}, m0 (the base moment); m(x) = m0 (1 - x / d)
    n = nodes
    a = np.zeros((n + 1, n + 1))
    b = np.zeros(n + 1)
    for i in range(1, n - 1):                          # (w_{i-1} - 2 w_i + w_{i+1}) / h^2 = m(x_i) / EI
        a[i, i - 1], a[i, i], a[i, i + 1] = 1 / h ** 2, -2 / h ** 2, 1 / h ** 2
        a[i, n] = -(1 - x[i] / d) / ei
    a[0, 0] = 1.0                                      # w(0) = 0
    a[n - 1, n - 1] = 1.0                              # w(d) = 0
    # w'(0) = theta, second order one-sided: (-3 w0 + 4 w1 - w2) / 2h
    a[n, 0], a[n, 1], a[n, 2] = -3 / (2 * h), 4 / (2 * h), -1 / (2 * h)
    b[n] = theta
    solution = np.linalg.solve(a, b)
    return -solution[n]           # the moment the beam puts back on the clamp, against theta


@functools.lru_cache(maxsize=None)
def beam_moment_per_radian(d: float, ei: float) -> float:
    """The numerical beam's base moment per radian (the solve is linear in theta)."""
    return beam_base_moment(1e-3, d, ei) / 1e-3


def test_the_numerical_beam_is_not_the_closed_form_by_construction_but_agrees_with_it():
    for d in (0.1, 0.25, 0.38):
        moment = beam_base_moment(0.004, d, EI)
        assert moment == pytest.approx(3 * EI * 0.004 / d, rel=2e-3)


def touch(d_units: float, beta: float, theta_path: np.ndarray, ei=EI, kt=(KT, KT), noise=0.0, rng=None):
    """A touch's loaded samples: joint angles along ``theta_path`` (T, 2) past the touch at
    (0.1, beta), and each joint's current from the numerical beam (alpha bends it by cos beta)."""
    d_m = d_units * LENGTH_M / LENGTH_UNITS
    q0 = np.array([0.1, beta])
    angles = q0 + theta_path
    residual = np.empty_like(theta_path)
    for k, theta in enumerate(theta_path):
        # the alpha turn moves the held point by d cos(beta) theta: a beam turned cos(beta) theta,
        # whose moment acts on the alpha axis through cos(beta) again
        residual[k, 0] = math.cos(beta) * beam_moment_per_radian(d_m, ei) * math.cos(beta) * theta[0] / kt[0]
        residual[k, 1] = beam_moment_per_radian(d_m, ei) * theta[1] / kt[1]
    if noise:
        residual += rng.normal(0, noise, residual.shape)
    return angles, residual


def closed_form_calibration(ei=EI, kt=KT) -> ShaftCalibration:
    k = 3 * ei / kt * LENGTH_UNITS / LENGTH_M
    return ShaftCalibration((k, k), LENGTH_UNITS)


PUSH = np.outer(np.linspace(0.0, 0.006, 7), [1.0, 0.6])          # 6 mrad past the touch, both joints


@pytest.mark.parametrize('d', [6.0, 15.0, 25.0, 37.0])
def test_the_estimate_is_the_numerical_beams_distance(d):
    angles, residual = touch(d, 0.2, PUSH)
    estimate = TouchDistance(closed_form_calibration()).estimate(angles, residual)
    assert estimate.distance == pytest.approx(d, rel=5e-3)
    assert estimate.samples == len(PUSH)


def test_the_angle_at_the_touch_need_not_be_known_and_noise_widens_the_stated_error():
    rng = np.random.default_rng(4)
    offset = PUSH + 0.0023                                     # sampled from an unknown angle past the touch
    calibration = closed_form_calibration()
    errors, sigmas = [], []
    for _ in range(200):
        angles, residual = touch(20.0, 0.1, offset, noise=0.004, rng=rng)
        estimate = TouchDistance(calibration).estimate(angles, residual)
        errors.append(estimate.distance - 20.0)
        sigmas.append(estimate.sigma)
    errors = np.array(errors)
    assert abs(np.median(errors)) < 0.5                         # unbiased to 1.3 % of the shaft
    # the stated standard error is the spread's own size (within 40 %)
    assert 0.6 < np.median(sigmas) / np.std(errors) < 1.4


def test_too_few_or_unloaded_samples_carry_no_distance():
    estimator = TouchDistance(closed_form_calibration())
    angles, residual = touch(20.0, 0.0, PUSH[:2])
    assert math.isnan(estimator.estimate(angles, residual).distance)
    assert math.isnan(estimator.estimate(np.zeros((5, 2)), np.zeros((5, 2))).distance)
    flat = estimator.estimate(np.outer(np.arange(5), [1e-3, 0]), np.zeros((5, 2)))
    assert math.isnan(flat.distance) and flat.sigma == math.inf


def test_calibration_recovers_a_stiffness_and_torque_constants_it_was_not_told():
    rng = np.random.default_rng(7)
    ei, kt = 1.2 * EI, (0.8 * KT, 0.9 * KT)                     # a stiffer rod, two different servos
    post = 25.0
    touches = [touch(post, 0.05, PUSH * rng.uniform(0.6, 1.4), ei=ei, kt=kt, noise=0.002, rng=rng) for _ in range(12)]
    calibration = calibrate(touches, post, LENGTH_UNITS, source='test')
    truth = [3 * ei / k * LENGTH_UNITS / LENGTH_M for k in kt]
    assert calibration.current_per_radian == pytest.approx(truth, rel=0.02)
    # and then it places touches elsewhere on that rod
    for d in (8.0, 30.0):
        angles, residual = touch(d, 0.3, PUSH, ei=ei, kt=kt)
        assert TouchDistance(calibration).estimate(angles, residual).distance == pytest.approx(d, rel=0.03)


def test_calibration_refuses_a_post_off_the_shaft_and_a_joint_that_never_bent_it():
    angles, residual = touch(20.0, 0.0, np.outer(np.linspace(0, 0.006, 6), [1.0, 0.0]))
    with pytest.raises(ValueError, match='joint 1 did not bend the rod'):
        calibrate([(angles, residual)], 20.0, LENGTH_UNITS)
    with pytest.raises(ValueError, match='on the shaft'):
        calibrate([(angles, residual)], 40.0, LENGTH_UNITS)


def test_joint_weights_follow_the_elevation():
    assert joint_weights(0.0).tolist() == [1.0, 1.0]
    assert joint_weights(np.pi / 3) == pytest.approx([0.25, 1.0])


def test_a_calibration_file_round_trips_and_a_bad_one_is_refused_with_its_name(tmp_path):
    path = tmp_path / 'contact_calibration.yaml'
    written = ShaftCalibration((101.5, 99.0), LENGTH_UNITS, 'post at 25')
    written.write(str(path))
    assert ShaftCalibration.read(str(path)) == written
    for text, why in (('format: 1\ncurrent_per_radian: [1.0]\nantenna_length: 38\n', 'two finite values'),
                      ('format: 1\ncurrent_per_radian: [1, -2]\nantenna_length: 38\n', 'two finite values'),
                      ('format: 1\nantenna_length: 38\n', 'current_per_radian'),
                      ('{{{', 'not YAML'),
                      ('- just a list\n', 'not a calibration'),
                      ('!!python/object:os.system ls\n', 'not YAML')):
        path.write_text(text)
        with pytest.raises(CalibrationError, match=why) as refused:
            ShaftCalibration.read(str(path))
        assert str(path) in str(refused.value)
    with pytest.raises(CalibrationError, match='cannot read') as missing:
        ShaftCalibration.read(str(tmp_path / 'none.yaml'))
    assert 'none.yaml' in str(missing.value)


def test_the_emulated_rod_is_held_where_it_touched_and_bends_as_the_numerical_beam():
    from sim_bridge.bending_rod import RodStiffness
    from sim_bridge.world3d import AntennaWorld, Scene3D

    identity = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    scene = Scene3D('cube', 0.3, identity, (25.0, 0.0, 2.0), (0.0, 0.0), (0.0, 0.0))   # a box above the shaft
    up = np.array([[0.0, 0.05]])                                                       # lift: into its underside
    with AntennaWorld([scene], dt=0.005, rod=RodStiffness(EI, LENGTH_M)) as world:
        steps = [world.step(up)]
        while not steps[-1].contact[0]:
            assert len(steps) < 400, 'the shaft never touched the box'
            steps.append(world.step(up))
        touched = len(steps) - 1
        steps += [world.step(up) for _ in range(39)]
        held = steps[touched:]
        assert all(s.contact[0] for s in held)                      # the motor turns on, the rod is held
        assert np.ptp([s.point[0] for s in held], axis=0).max() == 0.0
        point = held[0].point[0]                                    # on the box's underside, from the base
        assert point[2] == pytest.approx(scene.mesh()[0][:, 2].min(), abs=1e-6)
        assert held[0].distance[0] == pytest.approx(np.linalg.norm(point), rel=1e-9)
        beta0 = steps[touched - 1].joints[0, 1]
        for s in held[5::10]:
            theta = s.joints[0, 1] - beta0
            beam = beam_moment_per_radian(s.distance[0] * LENGTH_M / LENGTH_UNITS, EI) * theta
            assert s.torque[0, 1] == pytest.approx(beam, rel=5e-3)
            assert s.torque[0, 0] == 0.0                            # alpha did not turn
        assert held[-1].joints[0, 1] - beta0 == pytest.approx(40 * 0.05 * 0.005, rel=1e-9)
        back = [world.step(-up) for _ in range(60)]                 # back down: let go where it was touched
        released = next(k for k, s in enumerate(back) if not s.contact[0])
        assert 39 <= released <= 41
        assert not any(s.contact[0] for s in back[released:])
