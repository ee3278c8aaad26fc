"""Batched group simulation: B Kuramoto groups, optionally with an avatar and reaction delays.

Humans are nodes 0..n_h-1, the avatar (when a controller is given) is node n_h. Per step k:
natural frequencies omega_h(k) come from a frequency source; the controller reads the current
phases and returns omega_a(k+1) (used in this very step, as the original); the phases advance by
forward Euler. With reaction delays, human i perceives every other node ``delay_steps[i]`` steps
late (the avatar perceives current phases).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .angles import wrap
from .controller import Capability
from .kuramoto import TRIG_DTYPE, coupling_term, delayed_coupling_term, rewrap
from .order import order_parameter


def _fast_r(theta: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Order parameter (B,) with float32 trigonometry (see ``kuramoto.TRIG_DTYPE``)."""
    t = (theta if mask is None else theta[:, mask]).astype(TRIG_DTYPE)
    c, s = np.cos(t).mean(axis=-1), np.sin(t).mean(axis=-1)
    return np.minimum(np.sqrt(c * c + s * s), 1.0).astype(np.float64)


@dataclass
class SimulationResult:
    """Outputs of :func:`simulate_group`. Samples are k = 0..n_steps (the initial state included)."""

    dt: float
    n_humans: int
    has_avatar: bool
    mean_r_net: np.ndarray  # (B,)
    mean_r_tot: np.ndarray  # (B,)
    theta: np.ndarray | None = None  # (S, B, n) every ``store_every`` steps
    omega_a: np.ndarray | None = None  # (S, B)
    r_net: np.ndarray | None = None  # (S, B)
    r_tot: np.ndarray | None = None  # (S, B)


def simulate_group(K: np.ndarray, theta0: np.ndarray, frequencies: Callable[[int], np.ndarray],
                   n_steps: int, dt: float, controller=None, avatar_observes: np.ndarray | None = None,
                   delay_steps=None, store: bool = False, store_every: int = 1,
                   attention=None) -> SimulationResult:
    """Simulate B groups for ``n_steps`` Euler steps of ``dt`` seconds.

    K: (n, n) per-edge gains (from :func:`coupling_matrix`), n = n_h (+ 1 with an avatar).
    theta0: (B, n) initial phases. frequencies(k) -> (B, n_h) natural frequencies at step k.
    controller: an :class:`~chronos_py.core.controller.AvatarController` or None. avatar_observes: (n,) bool of the
    nodes the avatar observes (default: the ones it is coupled to, K[-1] > 0, else all humans).
    delay_steps: reaction delay of each human in steps: (n_h,) or (B, n_h) ints, or a callable
    k -> (B, n_h) with attribute ``max_steps`` (e.g. :class:`chronos_py.core.human.DelaySchedule`).
    attention: optional callable (k, A) -> (B, n, n) 0/1 mask of the edges each node attends to
    (e.g. :class:`chronos_py.core.human.LimitedAttention`); the avatar's row is left unmasked.
    """
    theta = wrap(np.array(theta0, dtype=float))
    B, n = theta.shape
    has_avatar = controller is not None
    n_h = n - 1 if has_avatar else n
    mask_h = np.zeros(n, dtype=bool)
    mask_h[:n_h] = True
    if has_avatar:
        controller.reset(B)
        if Capability.COUPLING in controller.capabilities:
            controller.bind_coupling(K)  # a model-based avatar is told the graph and its gains
        if avatar_observes is None:
            # (n,) for shared gains, (B, n) for one gain matrix per group; an avatar coupled to
            # nobody (a pacemaker) observes every human.
            avatar_observes = K[..., -1, :] > 0
            avatar_observes = np.where(avatar_observes.any(axis=-1, keepdims=True),
                                       avatar_observes, mask_h)
        avatar_observes = np.asarray(avatar_observes, dtype=bool)
    delay_fn = None
    if callable(delay_steps):
        delay_fn, hist_len = delay_steps, int(delay_steps.max_steps) + 1
    elif delay_steps is not None and np.any(np.asarray(delay_steps) > 0):
        fixed = np.broadcast_to(np.asarray(delay_steps, dtype=np.int64), (B, n_h))
        delay_fn, hist_len = (lambda k: fixed), int(fixed.max()) + 1
    if delay_fn is not None:
        hist = np.repeat(theta[None], hist_len, axis=0)  # ring buffer of past phases (L, B, n)
        delays = np.zeros((B, n), dtype=np.int64)  # the avatar (if any) perceives current phases
        batch_idx = np.arange(B)[None, :]
    A_bin = (K != 0).astype(float)

    sum_net = order_parameter(theta, mask_h).copy()
    sum_tot = order_parameter(theta).copy()
    S = n_steps // store_every + 1
    th_store = np.empty((S, B, n)) if store else None
    om_store = np.empty((S, B)) if store and has_avatar else None
    if store:
        th_store[0] = theta
        if has_avatar:
            om_store[0] = controller.omega_a
    omega = np.empty((B, n))
    for k in range(n_steps):
        omega[:, :n_h] = frequencies(k)
        if has_avatar:
            omega[:, n_h] = controller.step(theta, avatar_observes, dt)
        K_k = K
        if attention is not None:
            m = attention(k, A_bin)
            if has_avatar:
                m = m.copy()
                m[:, -1, :] = A_bin[-1]
            K_k = K[None] * m
        if delay_fn is None:
            coupling = coupling_term(theta, K_k)
        else:
            delays[:, :n_h] = np.minimum(delay_fn(k), hist_len - 1)
            seen = hist[((k - delays) % hist_len).T, batch_idx]  # (n, B, n): what node i perceives
            coupling = delayed_coupling_term(theta, seen, K_k)
        theta = rewrap(theta + dt * (omega + coupling))
        if delay_fn is not None:
            hist[(k + 1) % hist_len] = theta
        sum_net += _fast_r(theta, mask_h if has_avatar else None)
        sum_tot += _fast_r(theta)
        if store and (k + 1) % store_every == 0:
            s = (k + 1) // store_every
            th_store[s] = theta
            if has_avatar:
                om_store[s] = controller.omega_a
    res = SimulationResult(dt, n_h, has_avatar, sum_net / (n_steps + 1), sum_tot / (n_steps + 1))
    if store:
        res.theta, res.omega_a = th_store, om_store
        res.r_net = order_parameter(th_store, mask_h)
        res.r_tot = order_parameter(th_store)
    return res
