"""The Hopf oscillator of paper section 2.1, vectorised over N independent oscillators.

    dx/dt = gamma (mu^2 - r^2) x - omega y
    dy/dt = gamma (mu^2 - r^2) y + omega x,      r = sqrt(x^2 + y^2)

Integrated with first-order forward Euler at a fixed dt, as in the paper. All arguments
broadcast, so gamma, mu and omega may be per-oscillator arrays (each antenna has its own
mode) or scalars.
"""
from __future__ import annotations

import numpy as np


def hopf_derivative(x, y, gamma, mu, omega):
    """Right-hand side (dx/dt, dy/dt) of the Hopf equations."""
    radial = gamma * (mu * mu - (x * x + y * y))
    return radial * x - omega * y, radial * y + omega * x


def hopf_euler_step(x, y, gamma, mu, omega, dt):
    """One forward-Euler step; returns the new (x, y)."""
    dx, dy = hopf_derivative(x, y, gamma, mu, omega)
    return x + dt * dx, y + dt * dy


def state_from_phase(amplitude, phase):
    """Oscillator state with the given amplitude and phase: x = r cos(phi), y = r sin(phi)."""
    amplitude = np.asarray(amplitude, dtype=float)
    phase = np.asarray(phase, dtype=float)
    return amplitude * np.cos(phase), amplitude * np.sin(phase)


def amplitude_and_phase(x, y):
    """Inverse of :func:`state_from_phase`."""
    return np.hypot(x, y), np.arctan2(y, x)
