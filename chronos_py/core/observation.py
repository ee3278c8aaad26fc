"""What a server-hosted avatar sees: the humans' phases as Algorithm 1 estimates them at the tick rate.

In the simulator a controller gets the humans' true phases every step. On the server it gets, once
per tick (25 ms at 40 Hz), the phases that Algorithm 1 (:mod:`phase_estimation`) estimates from the
hand positions the participants publish, and inside a tick - the avatar integrates in substeps of
its policy's Δt - those phases extrapolated with their tick-to-tick velocity
(``chronos_py.server.avatar.AvatarHost``; both use :func:`tick_velocity` and :func:`extrapolate`).
:class:`EstimatedObservation` wraps a controller so that
the simulator feeds it the same thing: per tick, the position of each human
``x = A± cos(theta) + motor_noise * N(0, 1)`` (half-cycle amplitudes A+ for |theta| <= pi/2, A-
otherwise), one Algorithm 1 step on it, then the extrapolated estimates on every step of the tick.
The avatar's own phase (last column) is passed through exactly, as on the server.

Shapes: ``theta`` (B, n) with the avatar last; amplitudes and motor noise (B, n - 1) or
broadcastable. Units: rad, s, screen units for positions. Pure numpy; the noise comes from the
``numpy.random.Generator`` given (one draw per group and tick, so rows that share ``group_of_row``
see the same noise: common random numbers across candidates).
"""

from __future__ import annotations

import numpy as np

from .angles import wrap
from .controller import Capability
from .phase_estimation import PhaseEstimatorParams, estimator_step, init_state, phase_to_position

TICK_S = 0.025  # the server's tick (40 Hz)


def tick_velocity(prev: np.ndarray | None, now: np.ndarray, tick_s: float) -> np.ndarray:
    """Phase velocity (rad/s, the shape of ``now``) from two estimates one tick (``tick_s``) apart:
    ``wrap(now - prev) / tick_s``; zeros when there is no previous estimate (``prev`` None)."""
    if prev is None:
        return np.zeros_like(now)
    return wrap(now - prev) / tick_s


def extrapolate(theta: np.ndarray, velocity: np.ndarray, elapsed_s: float) -> np.ndarray:
    """The tick's estimate ``theta`` (rad) carried ``elapsed_s`` into the tick at ``velocity``
    (rad/s), wrapped: what the server's avatar sees on the substeps between two ticks."""
    return wrap(theta + velocity * elapsed_s)


class EstimatedObservation:
    """An :class:`~chronos_py.core.controller.AvatarController` wrapping another; it declares
    ``COUPLING`` when the wrapped one does (and forwards the matrix). The wrapped controller's own
    state (e.g. a lead controller's ``lead``) is on ``inner``.

    ``amp_pos``, ``amp_neg``: (G, n_h) half-cycle amplitudes per group and human; ``motor_noise``
    a scalar, (G,) or (G, n_h) position noise std; ``group_of_row`` (B,) which group each simulated row is
    (default: row b is group b); ``rng`` draws the motor noise (G, n_h) once per tick.
    """

    def __init__(self, inner, amp_pos, amp_neg, motor_noise, rng: np.random.Generator,
                 group_of_row=None, tick_s: float = TICK_S,
                 params: PhaseEstimatorParams = PhaseEstimatorParams()):
        self.inner = inner
        self.capabilities = inner.capabilities & {Capability.COUPLING}
        self.amp_pos = np.asarray(amp_pos, float)
        self.amp_neg = np.asarray(amp_neg, float)
        m = np.asarray(motor_noise, float)
        self.noise = np.broadcast_to(m[:, None] if m.ndim == 1 else m, self.amp_pos.shape)
        self.rng = rng
        self.rows = None if group_of_row is None else np.asarray(group_of_row, np.int64)
        self.tick_s = float(tick_s)
        self.params = params
        self.omega_a = np.zeros(1)

    def bind_coupling(self, K: np.ndarray) -> None:
        """Forwarded to the wrapped controller (declared only when it takes the matrix)."""
        self.inner.bind_coupling(K)

    def reset(self, batch: int) -> None:
        self.inner.reset(batch)
        self.omega_a = self.inner.omega_a
        self._est = None
        self._held = self._vel = None
        self._since_tick = np.inf  # s since the last tick: the first step is a tick

    def _expand(self, a: np.ndarray) -> np.ndarray:
        return a if self.rows is None else a[self.rows]

    def step(self, theta: np.ndarray, observed: np.ndarray, dt: float) -> np.ndarray:
        theta = np.asarray(theta, float)
        humans = theta[:, :-1]
        B, n_h = humans.shape
        if self._since_tick + 1e-9 >= self.tick_s:
            self._since_tick = 0.0 if np.isinf(self._since_tick) else self._since_tick - self.tick_s
            z = self._expand(self.noise * self.rng.standard_normal(self.noise.shape))
            x = phase_to_position(humans, self._expand(self.amp_pos), self._expand(self.amp_neg)) + z
            if self._est is None:
                self._est = init_state(B * n_h, self.params)
            self._est = estimator_step(self._est, x.reshape(-1), self.tick_s, self.params)
            est = self._est.theta.reshape(B, n_h)
            self._vel = tick_velocity(self._held, est, self.tick_s)
            self._held = est
        seen = extrapolate(self._held, self._vel, self._since_tick)
        self._since_tick += dt
        out = self.inner.step(np.concatenate([seen, theta[:, -1:]], axis=1), observed, dt)
        self.omega_a = self.inner.omega_a
        return out
