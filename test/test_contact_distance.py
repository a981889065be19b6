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

from contour_net.hardware.contact_distance import CalibrationError, ShaftCalibration, TouchDistance, calibrate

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


DT = 0.02


def touch(d_units: float, beta: float, across, velocity, periods: int = 3, kt=KT, ei=EI, offset=0.3,
          noise=0.0, rng=None):
    """A touch's loaded samples (times, velocity, residual, beta): the motors turning at
    ``velocity`` (2,) past a touch at distance ``d_units``, the surface pushing back across the
    shaft along ``across`` (an angle in the plane across the shaft: 0 is along alpha's motion), the
    first sample ``offset`` periods after the touch; currents from the numerical beam turned by the
    motion across the shaft, w . D theta."""
    d_m = d_units * LENGTH_M / LENGTH_UNITS
    w = np.array([math.cos(across), math.sin(across)])
    scale = np.array([math.cos(beta), 1.0])
    times = (offset + np.arange(periods)) * DT
    theta = np.outer(times, velocity)
    bend = (theta * scale) @ w                               # the rod's turn across itself [rad]
    moment = np.array([beam_moment_per_radian(d_m, ei) * b for b in bend])
    residual = np.outer(moment, scale * w) / kt
    if noise:
        residual = residual + rng.normal(0, noise, residual.shape)
    return times + 7.0, np.tile(velocity, (periods, 1)), residual, beta


def closed_form_calibration(ei=EI, kt=KT) -> ShaftCalibration:
    return ShaftCalibration(3 * ei / kt * LENGTH_UNITS / LENGTH_M, LENGTH_UNITS)


@pytest.mark.parametrize('d', [6.0, 15.0, 25.0, 37.0])
@pytest.mark.parametrize('across,beta', [(0.0, 0.0), (1.2, 0.4), (2.5, -0.3)])
def test_the_estimate_is_the_numerical_beams_distance(d, across, beta):
    times, velocity, residual, beta = touch(d, beta, across, np.array([0.05, -0.06]))
    estimate = TouchDistance(closed_form_calibration()).estimate(times, velocity, residual, beta)
    assert estimate.distance == pytest.approx(d, rel=5e-3)
    assert estimate.samples == 3


def test_two_samples_carry_a_distance_and_the_stated_error_is_the_spread_under_noise():
    rng = np.random.default_rng(4)
    calibration = closed_form_calibration()
    noise = np.array([0.004, 0.004])
    errors, sigmas = [], []
    for _ in range(300):
        offset = rng.uniform(0, 1)                            # the touch lies anywhere between two samples
        pushed = math.atan2(0.1, 0.2 * math.cos(0.1)) + rng.uniform(-0.8, 0.8)     # into the surface
        sample = touch(20.0, 0.1, pushed, np.array([0.2, 0.1]), periods=2, offset=offset,
                       noise=0.004, rng=rng)
        estimate = TouchDistance(calibration).estimate(*sample, noise=noise)
        errors.append(estimate.distance - 20.0)
        sigmas.append(estimate.sigma)
    errors = np.array(errors)
    assert abs(np.median(errors)) < 0.6                       # unbiased to 1.5 % of the shaft
    assert 0.5 < np.median(sigmas) / (1.4826 * np.median(np.abs(errors))) < 1.5


def test_too_few_samples_or_a_slide_along_the_surface_carry_no_distance():
    estimator = TouchDistance(closed_form_calibration())
    times, velocity, residual, beta = touch(20.0, 0.0, 0.0, np.array([0.05, 0.0]), periods=1)
    assert math.isnan(estimator.estimate(times, velocity, residual, beta).distance)
    # moving along the surface (beta's motion, the surface pushing across alpha's): nothing bends
    times, velocity, residual, beta = touch(20.0, 0.0, 0.0, np.array([0.0, 0.05]))
    slid = estimator.estimate(times, velocity, residual, beta)
    assert math.isnan(slid.distance) and slid.sigma == math.inf


def test_calibration_recovers_a_stiffness_and_torque_constant_it_was_not_told():
    rng = np.random.default_rng(7)
    ei, kt = 1.2 * EI, 0.8 * KT                                # a stiffer rod, a weaker motor
    post = 25.0
    touches = [touch(post, 0.05, rng.uniform(0, 2 * np.pi), rng.uniform(0.03, 0.2, 2), periods=4, ei=ei, kt=kt,
                     noise=0.002, rng=rng) for _ in range(12)]
    calibration = calibrate(touches, post, LENGTH_UNITS, source='test')
    assert calibration.current_per_radian == pytest.approx(3 * ei / kt * LENGTH_UNITS / LENGTH_M, rel=0.02)
    for d in (8.0, 30.0):                                      # and then it places touches elsewhere on that rod
        sample = touch(d, 0.3, 0.7, np.array([0.1, 0.1]), ei=ei, kt=kt)
        assert TouchDistance(calibration).estimate(*sample).distance == pytest.approx(d, rel=0.03)


def test_calibration_refuses_a_post_off_the_shaft_and_touches_that_never_bent_the_rod():
    slid = touch(20.0, 0.0, 0.0, np.array([0.0, 0.05]))
    with pytest.raises(ValueError, match='0 of 3 touches bent the rod'):
        calibrate([slid] * 3, 20.0, LENGTH_UNITS)
    with pytest.raises(ValueError, match='on the shaft'):
        calibrate([slid], 40.0, LENGTH_UNITS)


def test_a_calibration_file_round_trips_and_a_bad_one_is_refused_with_its_name(tmp_path):
    path = tmp_path / 'contact_calibration.yaml'
    written = ShaftCalibration(101.5, LENGTH_UNITS, 'post at 25')
    written.write(str(path))
    assert ShaftCalibration.read(str(path)) == written
    for text, why in (('format: 1\ncurrent_per_radian: [1.0]\nantenna_length: 38\n', 'must be a number'),
                      ('format: 1\ncurrent_per_radian: -2\nantenna_length: 38\n', 'finite number > 0'),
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
        pressed = held[-1].torque[0].copy()
        aside = [world.step(np.array([[0.05, 0.0]])) for _ in range(10)]    # along the surface: it slides
        assert all(s.contact[0] for s in aside)
        assert aside[-1].torque[0] == pytest.approx(pressed, rel=1e-3, abs=1e-12)
        back = [world.step(-up) for _ in range(60)]                 # back down: let go where it was touched
        released = next(k for k, s in enumerate(back) if not s.contact[0])
        assert 39 <= released <= 41
        assert not any(s.contact[0] for s in back[released:])


def segment_meets_mesh(mesh, start, end) -> bool:
    """Whether the segment start-end crosses a triangle of ``mesh`` (vertices, triangles):
    Moeller-Trumbore in numpy, no PyBullet."""
    vertices, triangles = mesh
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    d = end - start
    e1, e2 = b - a, c - a
    p = np.cross(d, e2)
    det = np.einsum('ij,ij->i', e1, p)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = start - a
    u = np.einsum('ij,ij->i', s, p) * inv
    q = np.cross(s, e1)
    v = (q @ d) * inv
    t = np.einsum('ij,ij->i', e2, q) * inv
    return bool((ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)).any())


@pytest.mark.parametrize('shape,seed', [('cube', 2), ('tetrahedron', 2)])
def test_a_sliding_rod_stays_one_loaded_touch_while_its_undeformed_shaft_is_in_the_object(shape, seed):
    """The rod slides along faces that turn away from where it was held: it is one touch as long
    as the undeformed shaft is in the object (checked by a ray-triangle test of our own, not
    PyBullet's), each new hold bent as deep as the shaft is in (clear of the object just beyond
    the angle it is held from). Before, each such step let go and touched anew, unloaded: 290
    touches where the cube had 9."""
    from contour_net.experiments.sensing import EMULATED_CALIBRATION, SensedChain

    chain = SensedChain(shape, seed, ShaftCalibration.read(EMULATED_CALIBRATION))
    world = chain.antenna.world
    steps, world_step = [], world.step

    def step(velocity):
        held, joints0 = bool(world.rods.held[0]), world.rods.joints0[0].copy()
        result = world_step(velocity)
        steps.append((result.joints[0].copy(), bool(result.contact[0]), held and not np.array_equal(
            joints0, world.rods.joints0[0]), world.rods.joints0[0].copy(), float(np.abs(result.torque[0]).max())))
        return result

    world.step = step
    for _ in range(1500):
        chain.step()
    mesh, head, length = chain.antenna.scene.mesh(), world.head, world.antenna.length
    shaft_in = lambda joints: segment_meets_mesh(mesh, head, head + length * world.antenna.direction(joints[None])[0])  # noqa: E731
    inside = np.array([shaft_in(joints) for joints, *_ in steps])
    contact = np.array([c for _, c, *_ in steps])
    onsets = lambda flags: int(np.sum(flags & ~np.r_[False, flags[:-1]]))                  # noqa: E731
    assert onsets(inside) >= 3 and contact.sum() > 50
    assert onsets(contact) == onsets(inside)
    assert np.sum(contact != inside) <= 0.05 * contact.sum()      # grazing steps, where the two tests differ (before: 80 %)
    anchored = [(joints, joints0, torque) for joints, c, anew, joints0, torque in steps if c and anew]
    assert len(anchored) >= 3
    for joints, joints0, torque in anchored:
        assert shaft_in(joints) and not shaft_in(joints0 + 0.1 * (joints0 - joints))
        assert torque > 0.0


@pytest.mark.parametrize('text', [None, 'format: 1\ncurrent_per_radian: nan\nantenna_length: 38\n'])
def test_contact_node_refuses_a_missing_or_bad_calibration_file_naming_it(tmp_path, text):
    import os
    import subprocess
    import sys

    path = tmp_path / 'contact_calibration.yaml'
    if text is not None:
        path.write_text(text)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    done = subprocess.run([sys.executable, '-m', 'contour_net.nodes.contact_node', '--ros-args', '-p',
                           f'contact_calibration:={path}'], cwd=root, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stdout + done.stderr
    assert str(path) in done.stdout + done.stderr


def test_the_sampler_takes_a_touchs_loaded_periods_until_the_motors_turn_back_and_stamps_it_at_the_onset():
    from contour_net.hardware.contact_distance import TouchSampler
    calibration = closed_form_calibration()
    noise = np.array([0.004, 0.004])
    sampler = TouchSampler(TouchDistance(calibration), noise)
    velocity = np.array([0.08, 0.03])
    times, _, residual, beta = touch(20.0, 0.2, 0.9, velocity, periods=3, offset=1.0)
    period_ns = 20_000_000
    angles = np.array([0.1, beta])
    closed = []
    for k in range(4):                                  # free motion before the touch
        closed.append(sampler.update(k * period_ns, angles, velocity, np.zeros(2), False))
    loaded = [(4, residual[0], False), (5, residual[1], True), (6, residual[2], True)]   # reported at period 5
    for k, r, contact in loaded:
        closed.append(sampler.update(k * period_ns, angles, velocity, r, contact))
    assert all(c is None for c in closed)
    done = sampler.update(7 * period_ns, angles, -velocity, residual[2] / 2, True)         # the CPG turned it back
    assert done is not None and done.onset_ns == 5 * period_ns
    assert done.estimate.samples == 3 and done.estimate.distance == pytest.approx(20.0, rel=5e-3)
    assert done.loaded[3] == pytest.approx(beta)
