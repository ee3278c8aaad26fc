"""Avatar controllers, policy-agnostic, vectorized over a batch of B groups.

Every controller implements :class:`chronos_py.core.controller.AvatarController`: explicit state,
a ``reset(batch)`` and a ``step(theta, observed, dt)`` that takes the phases the avatar perceives
(B, n) (avatar last), a boolean mask (n,) of the nodes it observes (one mask per group, (B, n),
for those that declare ``Capability.ROW_MASKS``), and returns its new frequency omega_a (B,) in
rad/s. The caller integrates the phase.

The CA (paper §4): xi = [arg q_a, 1 - |q_a|, omega_a] with q_a = mean_j e^{i(theta_a - theta_j)}
over the observed humans; the action index argmax_a Q(xi) selects Delta omega from ``ACTIONS``;
omega_a <- sat(omega_a + Delta omega) within ``bounds`` (the original clamps to [-15, 15]).
The Q function is any callable (B, 3) float32 -> (B, 11): a TorchScript policy, a numpy MLP, ...
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, ClassVar

import numpy as np

from .angles import wrap
from .controller import Capability

ACTIONS: np.ndarray = np.round(np.linspace(-0.5, 0.5, 11), 10)
OMEGA_BOUNDS: tuple[float, float] = (-15.0, 15.0)
QFunction = Callable[[np.ndarray], np.ndarray]

def ca_observation(theta_avatar: np.ndarray, theta_others: np.ndarray, observed: np.ndarray,
                   omega_avatar: np.ndarray) -> np.ndarray:
    """The CA state xi (B, 3) float32 = [arg q_a (rad), 1 - |q_a|, omega_a (rad/s)].

    ``theta_avatar`` (B,), ``theta_others`` (B, m), ``observed`` (m,) or (B, m) bool (which of the
    m nodes the avatar sees), ``omega_avatar`` (B,) - the frequency *before* this step's update.
    """
    obs = np.broadcast_to(np.asarray(observed, dtype=bool), np.shape(theta_others))
    z = np.exp(1j * (np.asarray(theta_avatar)[:, None] - theta_others)) * obs
    count = np.maximum(obs.sum(axis=-1), 1)
    q = z.sum(axis=-1) / count
    xi = np.stack([wrap(np.angle(q)), 1.0 - np.abs(q), np.asarray(omega_avatar, float)], axis=-1)
    return xi.astype(np.float32)


def apply_action(omega: np.ndarray, delta: np.ndarray,
                 bounds: tuple[float, float] = OMEGA_BOUNDS) -> np.ndarray:
    """omega <- sat(omega + delta) within ``bounds``."""
    return np.clip(np.asarray(omega, float) + delta, bounds[0], bounds[1])


def greedy_actions(q_values: np.ndarray) -> np.ndarray:
    """Index of the largest Q-value per row (the first on ties, as the original)."""
    return np.argmax(np.asarray(q_values), axis=-1)


@dataclass
class FixedFrequencyController:
    """An avatar at a constant frequency ``omega`` (rad/s)."""

    capabilities: ClassVar[frozenset[Capability]] = frozenset({Capability.ROW_MASKS})
    omega: float
    omega_a: np.ndarray = field(default_factory=lambda: np.zeros(1))

    def reset(self, batch: int) -> None:
        self.omega_a = np.full(batch, float(self.omega))

    def step(self, theta: np.ndarray, observed: np.ndarray, dt: float) -> np.ndarray:
        return self.omega_a


@dataclass
class NaiveController:
    """The naive avatar (docs/model.md §4): omega_a(k) = a omega_a(k-1) + (1 - a) mean_j dtheta_j/dt.

    ``memory`` is a; when None it is ``max(0, 1 - pole_rate * dt)`` (0.25 at the original's
    25 ms step with pole_rate = 30 /s). The velocity is a finite difference of the observed phases.
    """

    capabilities: ClassVar[frozenset[Capability]] = frozenset({Capability.ROW_MASKS})

    memory: float | None = None
    pole_rate: float = 30.0
    initial_omega: float = 0.0
    bounds: tuple[float, float] = OMEGA_BOUNDS
    omega_a: np.ndarray = field(default_factory=lambda: np.zeros(1))
    _theta_prev: np.ndarray | None = None

    def coefficient(self, dt: float) -> float:
        return float(self.memory) if self.memory is not None else max(0.0, 1.0 - self.pole_rate * dt)

    def reset(self, batch: int) -> None:
        self.omega_a = np.full(batch, float(self.initial_omega))
        self._theta_prev = None

    def step(self, theta: np.ndarray, observed: np.ndarray, dt: float) -> np.ndarray:
        others = theta[:, :-1]
        obs = np.asarray(observed, dtype=bool)[..., : others.shape[1]]
        if self._theta_prev is not None and obs.ndim == 2:  # one mask per group (B, n - 1)
            vel = wrap(others - self._theta_prev) / dt
            cnt = obs.sum(axis=1)
            mean_vel = (vel * obs).sum(axis=1) / np.maximum(cnt, 1)
            a = self.coefficient(dt)
            new = np.clip(a * self.omega_a + (1.0 - a) * mean_vel, *self.bounds)
            self.omega_a = np.where(cnt > 0, new, self.omega_a)
        elif self._theta_prev is not None and obs.any():
            vel = wrap(others - self._theta_prev) / dt
            mean_vel = vel[:, obs].mean(axis=1)
            a = self.coefficient(dt)
            self.omega_a = np.clip(a * self.omega_a + (1.0 - a) * mean_vel, *self.bounds)
        self._theta_prev = others.copy()
        return self.omega_a


@dataclass
class CAController:
    """The cognitive architecture: greedy actions of a Q function on xi."""

    capabilities: ClassVar[frozenset[Capability]] = frozenset(
        {Capability.ROW_MASKS, Capability.FEATURES, Capability.Q_VALUES})

    q_function: QFunction
    actions: np.ndarray = field(default_factory=lambda: ACTIONS.copy())
    bounds: tuple[float, float] = OMEGA_BOUNDS
    initial_omega: float = 0.0
    omega_a: np.ndarray = field(default_factory=lambda: np.zeros(1))
    last_action: np.ndarray | None = None
    last_q: np.ndarray | None = None
    last_xi: np.ndarray | None = None

    def reset(self, batch: int) -> None:
        self.omega_a = np.full(batch, float(self.initial_omega))
        self.last_action = self.last_q = self.last_xi = None

    def q_input(self, xi: np.ndarray) -> np.ndarray:
        """The Q function's input from this step's state ``xi`` (B, 3): ``xi`` itself (a
        contract with more inputs, e.g. a history of states, overrides this)."""
        return xi

    def step(self, theta: np.ndarray, observed: np.ndarray, dt: float) -> np.ndarray:
        others = theta[:, :-1]
        obs = np.asarray(observed, dtype=bool)[..., : others.shape[1]]  # (n-1,) or (B, n-1)
        xi = self.q_input(ca_observation(theta[:, -1], others, obs, self.omega_a))
        q = np.asarray(self.q_function(xi))
        a = greedy_actions(q)
        if obs.ndim == 2:  # per-group masks: groups observing nobody hold their frequency
            a = np.where(obs.any(axis=1), a, int(np.argmin(np.abs(self.actions))))
        elif not obs.any():  # nobody to observe: hold the frequency (the original's NaN branch)
            a = np.full(len(a), int(np.argmin(np.abs(self.actions))))
        self.omega_a = apply_action(self.omega_a, self.actions[a], self.bounds)
        self.last_action, self.last_q, self.last_xi = a, q, xi
        return self.omega_a


def mlp_q_function(weights: list[tuple[np.ndarray, np.ndarray]]) -> QFunction:
    """A ReLU MLP in numpy from [(W (out, in), b (out,)), ...] -> callable (B, in) -> (B, out)."""
    layers = [(np.asarray(W, np.float64), np.asarray(b, np.float64)) for W, b in weights]

    def q(xi: np.ndarray) -> np.ndarray:
        h = np.asarray(xi, np.float64)
        for k, (W, b) in enumerate(layers):
            h = h @ W.T + b
            if k < len(layers) - 1:
                h = np.maximum(h, 0.0)
        return h

    return q
