"""The Hopf oscillator against analytic results.

Continuous system: limit cycle radius mu, angular frequency omega. The forward-Euler map
the paper uses has its own exact fixed circle, derived independently here: one step scales
the radius by sqrt((1 + a)^2 + (omega dt)^2) with a = dt gamma (mu^2 - r^2), so the
invariant circle has (1 + a)^2 + (omega dt)^2 = 1, i.e.
    r*^2 = mu^2 + (1 - sqrt(1 - (omega dt)^2)) / (gamma dt),
and on it each step turns by exactly asin(omega dt). As dt -> 0 both tend to mu and omega.
"""
import math

import numpy as np
import pytest

from contour_net.model.hopf import amplitude_and_phase, hopf_euler_step, state_from_phase
from contour_net.model.params import default_params

TABLE_1_MODES = [
    # (gamma, mu, omega, dt): both modes of both columns of Table 1
    (4.0, 1.0, 1.0, 0.02), (4.0, 0.2, 2.0, 0.02),   # 2D searching, sampling
    (4.0, 0.5, 1.0, 0.02), (4.0, 0.1, 2.0, 0.02),   # 3D searching, sampling
]


def euler_fixed_radius(gamma, mu, omega, dt):
    return math.sqrt(mu ** 2 + (1 - math.sqrt(1 - (omega * dt) ** 2)) / (gamma * dt))


def run(x, y, gamma, mu, omega, dt, steps):
    for _ in range(steps):
        x, y = hopf_euler_step(x, y, gamma, mu, omega, dt)
    return x, y


@pytest.mark.parametrize('gamma,mu,omega,dt', TABLE_1_MODES)
def test_euler_map_converges_to_its_analytic_circle_from_many_starts(gamma, mu, omega, dt):
    starts = np.array([0.01, 0.5 * mu, mu, 2 * mu, 3 * mu])
    phases = np.linspace(0, 2 * np.pi, len(starts), endpoint=False)
    x, y = state_from_phase(starts, phases)
    r_star = euler_fixed_radius(gamma, mu, omega, dt)
    # Near the circle r^2 relaxes at the rate 2 gamma r*^2; small amplitudes converge slowly
    # (3D sampling: 0.16 /s), so run long enough for 1e-9 from every start.
    seconds = 40.0 / (2 * gamma * r_star ** 2) + 20.0
    x, y = run(x, y, gamma, mu, omega, dt, steps=int(seconds / dt))
    r, _ = amplitude_and_phase(x, y)
    np.testing.assert_allclose(r, r_star, rtol=1e-9)
    # To first order in dt the Euler circle is inflated by r*^2 - mu^2 = omega^2 dt / (2 gamma):
    # with Table 1 this is 12 % in 2D sampling (0.2236 for mu = 0.2), 41 % in 3D sampling
    # (0.1414 for mu = 0.1). docs/MODEL.md discusses it.
    assert r_star ** 2 - mu ** 2 == pytest.approx(omega ** 2 * dt / (2 * gamma), rel=2 * (omega * dt) ** 2)


@pytest.mark.parametrize('gamma,mu,omega,dt', TABLE_1_MODES)
def test_euler_map_turns_by_asin_omega_dt_per_step(gamma, mu, omega, dt):
    x0, y0 = state_from_phase(euler_fixed_radius(gamma, mu, omega, dt), 0.3)
    steps = 1000
    xs, ys = [x0], [y0]
    cx, cy = np.array([x0]), np.array([y0])
    for _ in range(steps):
        cx, cy = hopf_euler_step(cx, cy, gamma, mu, omega, dt)
        xs.append(cx[0]); ys.append(cy[0])
    turned = np.unwrap(np.arctan2(ys, xs))
    per_step = np.diff(turned)
    np.testing.assert_allclose(per_step, math.asin(omega * dt), rtol=1e-9)
    # Counter-clockwise, and faster than omega by asin(w dt)/(w dt) - 1 ~ (omega dt)^2 / 6,
    # 0.03 % at Table 1's dt.
    assert 0 < per_step.mean() / dt - omega <= ((omega * dt) ** 2 / 6 + 1e-6) * omega


@pytest.mark.parametrize('gamma,mu,omega', [(4.0, 1.0, 1.0), (4.0, 0.2, 2.0)])
def test_small_dt_recovers_the_continuous_limit_cycle(gamma, mu, omega):
    """As dt -> 0 the radius tends to mu and the frequency to omega (continuous Hopf)."""
    dt = 2e-4
    for r0, phi0 in [(0.3 * mu, 0.0), (2.5 * mu, 2.0)]:
        x, y = r0 * math.cos(phi0), r0 * math.sin(phi0)
        for _ in range(int((25.0 / (2 * gamma * mu ** 2) + 5) / dt)):
            x, y = hopf_euler_step(x, y, gamma, mu, omega, dt)
        # Euler inflation at this dt: omega^2 dt / (4 gamma mu^2) relative, <= 0.13 %.
        assert abs(math.hypot(x, y) - mu) < 2e-3 * mu
        elapsed, turned = 0.0, 0.0
        while turned < 2 * math.pi:   # time one full turn
            nx, ny = hopf_euler_step(x, y, gamma, mu, omega, dt)
            turned += math.atan2(x * ny - y * nx, x * nx + y * ny)
            x, y = nx, ny
            elapsed += dt
        assert abs(2 * math.pi / elapsed - omega) < 1e-3 * omega


def test_phase_setting_is_x_r_cos_phi_y_r_sin_phi():
    x, y = state_from_phase(0.7, np.pi / 3)
    assert x == pytest.approx(0.35)
    assert y == pytest.approx(0.7 * math.sqrt(3) / 2)


def test_vectorised_step_equals_scalar_steps():
    rng = np.random.default_rng(1)
    x, y = rng.normal(size=(2, 50))
    mu = rng.uniform(0.1, 1.0, 50)
    omega = rng.uniform(0.5, 3.0, 50)
    bx, by = hopf_euler_step(x, y, 4.0, mu, omega, 0.02)
    for i in range(50):
        sx, sy = hopf_euler_step(x[i], y[i], 4.0, mu[i], omega[i], 0.02)
        assert (sx, sy) == (bx[i], by[i])


def test_table_1_columns_in_config():
    p2, p3 = default_params(2), default_params(3)
    assert (p2.gamma, p2.mu_searching, p2.mu_sampling, p2.omega_searching, p2.omega_sampling,
            p2.dt, p2.s1, p2.s2) == (4.0, 1.0, 0.2, 1.0, 2.0, 0.02, 1.0, 1.0)
    assert (p3.gamma, p3.mu_searching, p3.mu_sampling, p3.omega_searching, p3.omega_sampling,
            p3.dt, p3.s1, p3.s2) == (4.0, 0.5, 0.1, 1.0, 2.0, 0.02, 0.5, 0.5)
