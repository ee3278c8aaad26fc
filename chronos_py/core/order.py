"""Order parameters and group synchronization indices.

``theta`` arrays have the oscillators on the last axis; any leading axes (time, batch) are kept.
``mask`` (n,) bool selects the oscillators that count (e.g. the humans for *net* quantities).
"""

from __future__ import annotations

import numpy as np

from .angles import wrap


def phasor(theta: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Average phasor ``q = mean_i e^{i theta_i}`` over the last axis (complex)."""
    z = np.exp(1j * np.asarray(theta, dtype=float))
    if mask is not None:
        z = z[..., np.asarray(mask, dtype=bool)]
    return z.mean(axis=-1)


def order_parameter(theta: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """``r = |q|`` in [0, 1] over the last axis."""
    return np.clip(np.abs(phasor(theta, mask)), 0.0, 1.0)


def humans_mask(n: int, has_avatar: bool) -> np.ndarray:
    """Boolean mask (n,) of humans when the avatar (if any) is the last oscillator."""
    m = np.ones(n, dtype=bool)
    if has_avatar:
        m[-1] = False
    return m


def r_tot(theta: np.ndarray) -> np.ndarray:
    """Total order parameter (avatar included)."""
    return order_parameter(theta)


def r_net(theta: np.ndarray, has_avatar: bool = True) -> np.ndarray:
    """Net order parameter (humans only; the avatar is the last oscillator when present)."""
    return order_parameter(theta, humans_mask(np.shape(theta)[-1], has_avatar))


def time_average(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """<x>: the mean over the time axis (samples equally spaced)."""
    return np.mean(x, axis=axis)


def _moving_mean(z: np.ndarray, window: int) -> np.ndarray:
    """Causal moving mean over axis 0 for windows ending at t = window-1 .. T-1."""
    c = np.cumsum(z, axis=0)
    c = np.concatenate([np.zeros_like(c[:1]), c], axis=0)
    return (c[window:] - c[:-window]) / window


def group_sync_index(theta: np.ndarray, dt: float, window_s: float,
                     mask: np.ndarray | None = None) -> np.ndarray:
    """Group synchronization index rho(t) of the paper's appendix (time on axis 0).

    ``theta`` (T, ..., n). The mean phase psi is taken over the masked oscillators; phi_i =
    theta_i - psi; s_i(t) is the mean of e^{i phi_i} over the window [t - T_w, t]; rho(t) =
    |mean_i e^{i (phi_i - arg s_i)}|. Returns (T - W + 1, ...) for t >= T_w, W = round(T_w/dt).
    """
    theta = np.asarray(theta, dtype=float)
    if mask is not None:
        theta = theta[..., np.asarray(mask, dtype=bool)]
    W = int(round(window_s / dt))
    if W < 1 or W > theta.shape[0]:
        raise ValueError(f"window {window_s} s = {W} samples does not fit {theta.shape[0]} samples")
    psi = np.angle(np.exp(1j * theta).mean(axis=-1))
    phi = theta - psi[..., None]
    s = _moving_mean(np.exp(1j * phi), W)
    dphi = phi[W - 1:] - np.angle(s)
    return np.abs(np.exp(1j * dphi).mean(axis=-1))


def rho_tot(theta: np.ndarray, dt: float, window_s: float) -> np.ndarray:
    return group_sync_index(theta, dt, window_s)


def rho_net(theta: np.ndarray, dt: float, window_s: float, has_avatar: bool = True) -> np.ndarray:
    return group_sync_index(theta, dt, window_s, humans_mask(theta.shape[-1], has_avatar))


def relative_phase(theta_i: np.ndarray, theta_j: np.ndarray) -> np.ndarray:
    """theta_i - theta_j wrapped to (-pi, pi]."""
    return wrap(np.asarray(theta_i) - np.asarray(theta_j))
