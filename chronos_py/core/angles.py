"""Circular helpers."""

from __future__ import annotations

import numpy as np

TWO_PI = 2.0 * np.pi


def wrap(angle):
    """Wrap angles (rad) to (-pi, pi]. Works on scalars and arrays of any shape."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), TWO_PI)


def circular_mean(angles, axis=-1, weights=None):
    """Mean direction (rad, (-pi, pi]) of ``angles`` along ``axis``."""
    z = np.exp(1j * np.asarray(angles, dtype=float))
    if weights is None:
        m = z.mean(axis=axis)
    else:
        w = np.asarray(weights, dtype=float)
        m = (z * w).sum(axis=axis) / w.sum(axis=axis)
    return wrap(np.angle(m))


def circular_variance(angles, axis=-1):
    """Circular variance 1 - |mean e^{i angle}| in [0, 1] along ``axis``."""
    z = np.exp(1j * np.asarray(angles, dtype=float))
    return 1.0 - np.abs(z.mean(axis=axis))


def phase_velocity(theta_now, theta_prev, dt):
    """Finite-difference angular velocity (rad/s) of wrapped phases, unwrapping one step."""
    return wrap(np.asarray(theta_now) - np.asarray(theta_prev)) / dt
