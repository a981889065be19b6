"""The Contour-Net state machine: modes, T_sampling, one phase forward per event, normals."""
import dataclasses
import math

import numpy as np
import pytest

from contour_net.model.controller import (RECOVERY_FORWARD, RECOVERY_FORWARDS, SAMPLING, SEARCHING, STRIDE_ANGLE,
                                          ContourNetController)
from contour_net.model.params import ContourNetParams, ParameterError, default_params

P2 = default_params(2)
# the limit cycle of the 2D sampling mode under forward Euler: sqrt(0.04 + (1 - sqrt(1 - 0.04**2)) / 0.08)
EULER_SAMPLING_AMPLITUDE = math.sqrt(0.04 + (1 - math.sqrt(1 - 0.04 ** 2)) / 0.08)


def controller(n=1, **overrides):
    return ContourNetController(dataclasses.replace(P2, **overrides), n=n)


def test_starts_searching_and_switches_to_sampling_on_the_contact_step():
    c = controller()
    c.step([False])
    assert c.mode[0] == SEARCHING
    out = c.step([True])
    assert out.event[0] and out.sampling[0] and c.mode[0] == SAMPLING


def test_sampling_mode_drives_the_amplitude_to_the_sampling_circle():
    c = controller(t_sampling=1000.0)
    c.step([True])
    for _ in range(int(200.0 / P2.dt)):   # sampling mode relaxes at 2 gamma r^2 = 0.4 /s
        c.step([False])
    r = math.hypot(c.x[0], c.y[0])
    assert r == pytest.approx(EULER_SAMPLING_AMPLITUDE, rel=1e-6)


def test_returns_to_searching_exactly_after_t_sampling_without_contact():
    c = controller(t_sampling=1.0)
    c.step([True])
    steps_in_sampling = 0
    while c.mode[0] == SAMPLING:
        c.step([False])
        steps_in_sampling += 1
        assert steps_in_sampling < 1000
    # time_since_contact reaches t_sampling after t_sampling / dt contact-free steps
    assert steps_in_sampling == round(1.0 / P2.dt)


def test_a_new_contact_restarts_the_sampling_clock():
    c = controller(t_sampling=1.0)
    c.step([True])
    for _ in range(40):
        c.step([False])
    c.step([True])
    for _ in range(40):
        c.step([False])
    assert c.mode[0] == SAMPLING     # 80 steps = 1.6 s since the first, 0.8 s since the last


@pytest.mark.parametrize('duration', [1, 2, 10])
def test_exactly_one_phase_forward_per_contact_event(duration):
    c = controller()
    for _ in range(5):
        c.step([False])
    before = np.array([c.x[0], c.y[0]])
    out = c.step([True])
    # The first command after the event is the reversed state (180 degree forward).
    np.testing.assert_allclose(out.velocity[0], -before * [P2.s1, P2.s2], rtol=1e-12)
    forwards = [out.event[0]]
    for _ in range(duration - 1):
        forwards.append(c.step([True]).event[0])
    forwards.append(c.step([False]).event[0])
    assert sum(forwards) == 1
    assert c.phase_forwards[0] == 1


def test_forward_is_a_pure_negation_of_the_state():
    c = controller()
    c.x[:] = 0.3
    c.y[:] = -0.4
    c.step([True])
    # after the step the state advanced once from (-0.3, 0.4)
    from contour_net.model.hopf import hopf_euler_step
    ex, ey = hopf_euler_step(-0.3, 0.4, P2.gamma, P2.mu_sampling, P2.omega_sampling, P2.dt)
    assert (c.x[0], c.y[0]) == pytest.approx((ex, ey), abs=1e-15)


@pytest.mark.parametrize('s1,s2', [(1.0, 1.0), (0.5, 2.0)])
def test_normal_phase_leaves_along_the_normal_with_the_amplitude_kept(s1, s2):
    c = controller(n=3, normal_phase=True, s1=s1, s2=s2)
    for _ in range(7):
        c.step(np.zeros(3, bool))
    amplitude = np.hypot(c.x, c.y)
    angles = np.array([0.3, 2.0, -1.2])
    normals = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    out = c.step(np.ones(3, bool), normals)
    direction = out.velocity / np.linalg.norm(out.velocity, axis=1, keepdims=True)
    np.testing.assert_allclose(direction, normals, atol=1e-12)
    state = out.velocity / [s1, s2]
    np.testing.assert_allclose(np.linalg.norm(state, axis=1), amplitude, rtol=1e-12)


def test_normal_phase_without_a_usable_normal_falls_back_to_the_180_degree_forward():
    c = controller(n=2, normal_phase=True)
    c.step([False, False])
    before = np.stack([c.x, c.y], axis=1)
    out = c.step([True, True], np.array([[np.nan, np.nan], [0.0, 0.0]]))
    np.testing.assert_allclose(out.velocity, -before, rtol=1e-12)


def test_contact_features_are_the_oscillator_derivative_at_the_event():
    from contour_net.model.hopf import hopf_derivative
    c = controller()
    for _ in range(3):
        c.step([False])
    x, y = c.x[0], c.y[0]
    out = c.step([True])
    expected = hopf_derivative(x, y, P2.gamma, P2.mu_searching, P2.omega_searching)
    np.testing.assert_allclose(out.state_derivative[0], expected, rtol=1e-12)
    assert np.isnan(c.step([True]).state_derivative[0]).all()   # no event, no sample


@pytest.mark.parametrize('search_recovery', [False, True])
def test_batch_equals_single_antennas(search_recovery):
    rng = np.random.default_rng(3)
    n, steps = 16, 400
    contacts = rng.random((steps, n)) < 0.05
    params = dataclasses.replace(P2, search_recovery=search_recovery)
    batch = ContourNetController(params, n=n, phase=np.linspace(0, 6, n))
    singles = [ContourNetController(params, n=1, phase=phase) for phase in np.linspace(0, 6, n)]
    for k in range(steps):
        out = batch.step(contacts[k])
        for i, single in enumerate(singles):
            single_out = single.step(contacts[k, i:i + 1])
            assert np.array_equal(single_out.velocity[0], out.velocity[i])
    assert np.array_equal(batch.phase_forwards, [s.phase_forwards[0] for s in singles])
    assert np.array_equal(batch.stride_forwards, [s.stride_forwards[0] for s in singles])
    assert (batch.stride_forwards.sum() > 100) == search_recovery


@pytest.mark.parametrize('search_recovery', [False, True])
def test_a_taken_part_of_a_batch_steps_on_as_it_would_have_in_the_batch(search_recovery):
    """The engine drops antennas that are done (``take``) and writes them back (``put``): the
    antennas kept must go on bit for bit as in the whole batch, and ``put`` restore them."""
    rng = np.random.default_rng(4)
    n, steps = 12, 300
    contacts = rng.random((steps, n)) < 0.05
    params = dataclasses.replace(P2, search_recovery=search_recovery)
    whole = ContourNetController(params, n=n, phase=np.linspace(0, 6, n))
    part_of = ContourNetController(params, n=n, phase=np.linspace(0, 6, n))
    rows = np.array([1, 4, 5, 10])
    for k in range(steps // 2):
        whole.step(contacts[k])
        part_of.step(contacts[k])
    part = part_of.take(rows)
    assert part.n == 4
    for k in range(steps // 2, steps):
        expected = whole.step(contacts[k])
        got = part.step(contacts[k, rows])
        assert np.array_equal(got.velocity, expected.velocity[rows])
        assert np.array_equal(got.event, expected.event[rows])
    part_of.put(rows, part)
    for name in ('x', 'y', 'sampling', 'in_contact', 'time_since_contact', 'phase_forwards',
                 'recovery_forwards', 'stride_forwards', 'departure_heading'):
        assert np.array_equal(getattr(part_of, name)[rows], getattr(whole, name)[rows], equal_nan=True), name
    with pytest.raises(ValueError, match='4 antennas do not fit 3 rows'):
        part_of.put(rows[:3], part)


def test_wrong_length_contact_is_refused():
    c = controller(n=3)
    with pytest.raises(ValueError, match='shape'):
        c.step([True, False])


@pytest.mark.parametrize('name,value', [
    ('gamma', 0.0), ('gamma', -1.0), ('mu_searching', 0.0), ('mu_sampling', -0.2),
    ('dt', 0.0), ('dt', -0.02), ('gamma', float('nan')), ('mu_sampling', float('nan')),
    ('dt', float('inf')), ('omega_sampling', 0.0), ('t_sampling', 0.0), ('s1', 0.0),
])
def test_bad_parameters_raise_an_error_naming_the_parameter(name, value):
    with pytest.raises(ParameterError) as info:
        ContourNetParams(**{**P2.as_dict(), name: value})
    assert info.value.name == name
    assert name in str(info.value)


def test_euler_instability_is_refused_with_a_reason():
    with pytest.raises(ParameterError, match='omega_sampling'):
        ContourNetParams(**{**P2.as_dict(), 'omega_sampling': 60.0})


def _lose_the_surface(c, periods):
    """One contact, then none for ``periods`` sampling periods: the command-space path
    (integrated velocities, the contact at 0) where each recovery forward happened, and the
    mode at the end of each period."""
    period_steps = 2 * np.pi / c.params.omega_sampling / c.params.dt
    position = np.zeros(2)
    out = c.step([True])
    turned_at, modes = [], []
    for k in range(int(periods * period_steps) + 1):
        position += c.params.dt * out.velocity[0]
        forwards = int(c.recovery_forwards[0])
        out = c.step([False])
        if c.recovery_forwards[0] > forwards:
            turned_at.append(position.copy())
        if int((k + 1) / period_steps) > int(k / period_steps):
            modes.append(int(c.mode[0]))
    return np.array(turned_at).reshape(-1, 2), modes


def test_search_recovery_turns_the_lost_circle_about_the_last_contact_then_searches():
    # on the sampling circle (one period = 157 steps of 0.02 s, 2 pi / omega to 0.05 %) the
    # probe is back at the contact every period; there the phase goes 45 degrees on, 8 times
    c = controller(search_recovery=True, t_sampling=1.0)
    c.x[:], c.y[:] = EULER_SAMPLING_AMPLITUDE, 0.0   # on the sampling circle already
    turned_at, modes = _lose_the_surface(c, RECOVERY_FORWARDS + 2)
    # each turn in the step (0.0045 long) that ends a period after the contact: circles through it, 0.11 in radius
    step_length = P2.dt * P2.s1 * EULER_SAMPLING_AMPLITUDE
    assert len(turned_at) == RECOVERY_FORWARDS
    assert np.linalg.norm(turned_at, axis=1).max() < 1.5 * step_length
    assert modes[:RECOVERY_FORWARDS] == [SAMPLING] * RECOVERY_FORWARDS       # kept sampling past t_sampling = 1 s
    assert modes[-1] == SEARCHING
    assert c.phase_forwards[0] == 1


def test_each_recovery_forward_turns_the_velocity_by_45_degrees_in_the_oscillators_sense():
    c = controller(search_recovery=True)
    c.x[:], c.y[:] = P2.mu_sampling, 0.0
    plain = controller(search_recovery=False, t_sampling=100.0)
    plain.x[:], plain.y[:] = P2.mu_sampling, 0.0
    period_steps = round(2 * np.pi / P2.omega_sampling / P2.dt)
    c.step([True])
    plain.step([True])
    for k in range(3 * period_steps + 1):          # the third period ends in step 472 (157.08 steps each)
        turned, free = c.step([False]).velocity[0], plain.step([False]).velocity[0]
    angle = np.arctan2(free[0] * turned[1] - free[1] * turned[0], free @ turned)
    assert angle == pytest.approx(3 * RECOVERY_FORWARD, abs=1e-9)
    assert np.linalg.norm(turned) == pytest.approx(np.linalg.norm(free), rel=1e-12)


def test_without_search_recovery_a_lost_antenna_keeps_the_papers_behaviour():
    c = controller(t_sampling=10.0)
    c.x[:], c.y[:] = P2.mu_sampling, 0.0
    turned_at, modes = _lose_the_surface(c, 4)
    assert len(turned_at) == 0 and c.recovery_forwards[0] == 0
    assert modes == [SAMPLING, SAMPLING, SAMPLING, SEARCHING]     # T_sampling = 10 s, a period 3.14 s


def _walk_a_wall(c, steps):
    """The probe over a flat object filling y < 0 (a world of its own: a step that would cross
    y = 0 ends on it, in contact). Contact points and the heading each event's next step leaves at."""
    position = np.array([0.0, 0.05])
    contact, points, leaving = False, [], []
    out = c.step([False])
    for _ in range(steps):
        move = c.params.dt * out.velocity[0]
        if position[1] + move[1] <= 0.0:
            position = position + move * (position[1] / -move[1])
            position[1] = 0.0
            contact = True
        else:
            position, contact = position + move, False
        out = c.step([contact])
        if out.event[0]:
            points.append(position[0])
            leaving.append(math.atan2(out.velocity[0, 1], out.velocity[0, 0]))
    return np.array(points), np.array(leaving)


def test_search_recovery_strides_along_a_flat_surface_in_even_steps_off_it_by_the_stride_angle():
    # a circle of radius R leaving a line at angle a comes back 2 R sin(a) further on
    c = controller(search_recovery=True)
    c.x[:], c.y[:] = 0.0, -EULER_SAMPLING_AMPLITUDE           # heading down, on the sampling circle
    c.sampling[:], c.time_since_contact[:] = True, 0.0      # sampling, as if just in contact
    points, leaving = _walk_a_wall(c, 4000)
    radius = P2.s1 * EULER_SAMPLING_AMPLITUDE / P2.omega_sampling
    steps = np.diff(points)[5:]                               # the first steps settle the chord
    assert len(steps) > 150 and c.stride_forwards[0] == len(points) - 1     # a stride: 2 x 20 degrees of turn
    assert np.all(steps < 0)                                  # one way, the object on the probe's left
    # to within one Euler step's turn (0.04 rad) of the stride angle: the probe moves in straight steps
    turn = P2.omega_sampling * P2.dt
    assert np.all((np.abs(steps) > 2 * radius * math.sin(STRIDE_ANGLE - turn))
                  & (np.abs(steps) < 2 * radius * math.sin(STRIDE_ANGLE + turn)))
    # leaving the surface STRIDE_ANGLE up from the walking direction (-x)
    assert np.pi - leaving[5:] == pytest.approx(STRIDE_ANGLE, abs=turn)


def test_the_papers_forward_on_a_flat_surface_leaves_at_whatever_angle_it_arrived():
    c = controller(t_sampling=100.0)
    c.x[:], c.y[:] = 0.0, -EULER_SAMPLING_AMPLITUDE
    c.sampling[:], c.time_since_contact[:] = True, 0.0      # sampling, as if just in contact
    points, leaving = _walk_a_wall(c, 4000)
    assert c.stride_forwards[0] == 0 and len(points) < 100    # about two contacts a period of 157 steps
    assert np.ptp(np.abs(np.diff(points))) < 0.01            # the walk keeps its first chord ...
    assert abs(np.pi - leaving[-1] - STRIDE_ANGLE) > 0.2      # ... which is not the stride's
