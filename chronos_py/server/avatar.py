"""Avatar hosting: a core controller stepped on estimated phases, integrated, turned into x.

Integration choice (documented in docs/wire-protocol.md): a policy avatar (CA) integrates at the
Δt its policy was trained for, with as many substeps per tick as fit (a time accumulator: with
Δt = 0.01 s and a 25 ms tick that is 2 or 3 substeps, 2.5 on average); the humans' phases inside
a tick are extrapolated from their estimated phase velocity. ``integration="tick"`` steps once per
tick with Δt = the tick period instead (the original Chronos' deployed CA did that); a warning is
logged whenever the policy's Δt differs from the step the server runs. The naive and fixed
avatars step once per tick (the naive coefficient is defined per 25 ms step).

Avatar phase: dθ_a/dt = ω_a + gain Σ_{j observed} sin(θ_j − θ_a), gain = c / (number observed)
with ``degree`` normalization (the deployed avatar), c with ``none``, c / n_humans with
``group_size``. Position x_a = A cos θ_a, A the averaged half-cycle amplitudes of the observed
participants (all the avatar's attachments if it observes nobody), clipped to [-5, 5].
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from chronos_py.core.angles import wrap
from chronos_py.core.avatars import ACTIONS, FixedFrequencyController, NaiveController
from chronos_py.core.observation import extrapolate, tick_velocity
from chronos_py.core.phase_estimation import averaged_amplitudes, phase_to_position
from chronos_py.wire.messages import X_LIMIT

from .trial import AvatarSpec

log = logging.getLogger("chronos.server.avatar")


@dataclass
class AvatarStep:
    theta: float
    omega: float
    x: float
    amp_pos: float
    amp_neg: float
    substeps: int
    action: int | None = None
    delta_omega: float | None = None
    q_values: list[float] | None = None
    xi: list[float] | None = None


def load_policy_controller(policy: str):
    """(controller, policy object) from a TorchScript policy path/bare name (server extra: torch)."""
    from chronos_py.policy.runtime import load_policy

    pol = load_policy(policy)
    return pol.make_controller(), pol


class AvatarHost:
    """One avatar; ``step`` once per tick with the participants' estimates.

    ``controller``: core protocol (reset(B), step(theta (1, n+1), observed (n+1,), dt) -> ω (1,)).
    ``policy_dt``: the Δt a policy was trained at (None for naive/fixed).
    """

    def __init__(self, spec: AvatarSpec, tick_dt: float, n_humans_in_trial: int, controller=None,
                 policy_dt: float | None = None, integration: str = "policy"):
        self.spec = spec
        self.kind = spec.kind
        self.tick_dt = float(tick_dt)
        self.n_humans = max(1, int(n_humans_in_trial))
        if controller is None:
            if spec.kind == "naive":
                controller = NaiveController(memory=spec.naive_coefficient, initial_omega=spec.initial_omega)
            elif spec.kind == "fixed":
                if spec.fixed_omega is None:
                    raise ValueError("a fixed avatar needs fixed_omega (rad/s)")
                controller = FixedFrequencyController(float(spec.fixed_omega))
            else:
                raise ValueError(f"avatar kind {spec.kind!r} needs a controller (policy)")
        self.controller = controller
        self.controller.reset(1)
        if spec.kind == "ca" and hasattr(self.controller, "omega_a"):
            self.controller.omega_a = np.full(1, float(spec.initial_omega))
        self.policy_dt = policy_dt
        if policy_dt is not None and integration == "policy":
            self.step_dt = float(policy_dt)
        else:
            self.step_dt = self.tick_dt
        if policy_dt is not None and abs(policy_dt - self.step_dt) > 1e-12:
            log.warning("policy trained at dt=%.4g s but the avatar steps at %.4g s (integration=%s)",
                        policy_dt, self.step_dt, integration)
        elif policy_dt is not None and abs(policy_dt - self.tick_dt) > 1e-12:
            log.warning("policy dt=%.4g s differs from the server tick %.4g s: integrating with "
                        "substeps of %.4g s (%.3g per tick on average)", policy_dt, self.tick_dt,
                        self.step_dt, self.tick_dt / self.step_dt)
        self.theta = float(wrap(spec.initial_theta))
        self.omega = float(getattr(self.controller, "omega_a", np.zeros(1))[0])
        self._acc = 0.0
        self._prev_theta: np.ndarray | None = None

    def _gain(self, n_obs: int) -> float:
        c = float(self.spec.coupling)
        if self.spec.coupling_normalization == "degree":
            return c / n_obs if n_obs else 0.0
        if self.spec.coupling_normalization == "group_size":
            return c / self.n_humans
        return c

    def coupling_matrix(self, A: np.ndarray, observes) -> np.ndarray:
        """(n + 1, n + 1) coupling matrix for a model-based controller (core.planner): ``A`` (n, n)
        the trial's graph (row i = whom participant i sees), and as last row the avatar's own gain
        to each participant it observes (``observes`` (n,) bool); the avatar's column marks them."""
        A = np.asarray(A, float)
        n = A.shape[0]
        obs = np.asarray(observes, bool)
        K = np.zeros((n + 1, n + 1))
        K[:n, :n] = A != 0
        K[n, :n] = self._gain(int(obs.sum())) * obs
        K[:n, n] = obs
        return K

    def shown(self, amp_pos: np.ndarray, amp_neg: np.ndarray, amp_mask: np.ndarray) -> AvatarStep:
        """The avatar's current state and position (no step): ``substeps`` = 0. Amplitudes (n,),
        ``amp_mask`` (n,) bool as in :meth:`step`."""
        m = np.asarray(amp_mask, bool)
        a_pos, a_neg = averaged_amplitudes(amp_pos, amp_neg, m if m.any() else None)
        x = float(phase_to_position(self.theta, a_pos, a_neg, limit=X_LIMIT))
        return AvatarStep(self.theta, self.omega, x, float(a_pos), float(a_neg), 0)

    def step(self, theta_h: np.ndarray, observed: np.ndarray, amp_pos: np.ndarray,
             amp_neg: np.ndarray, amp_mask: np.ndarray) -> AvatarStep:
        """Advance one tick; the state returned is the avatar's at the next tick. ``theta_h`` (n,)
        estimated phases of the trial's participants, ``observed`` (n,) bool (those the avatar
        observes and that are live), amplitudes (n,), ``amp_mask`` (n,) bool of participants whose
        amplitudes the avatar's position uses."""
        theta_h = np.asarray(theta_h, float)
        same = self._prev_theta is not None and self._prev_theta.shape == theta_h.shape
        vel = tick_velocity(self._prev_theta if same else None, theta_h, self.tick_dt)
        self._prev_theta = theta_h.copy()
        obs = np.asarray(observed, bool)
        self._acc += self.tick_dt
        k = int(np.floor(self._acc / self.step_dt + 1e-9))
        self._acc -= k * self.step_dt
        obs_full = np.append(obs, False)
        gain = self._gain(int(obs.sum()))
        for s in range(k):
            # humans' phases inside the tick, extrapolated from the tick's estimate (s = 0: now)
            th = extrapolate(theta_h, vel, s * self.step_dt)
            full = np.append(th, self.theta)[None, :]
            omega = float(np.asarray(self.controller.step(full, obs_full, self.step_dt))[0])
            coupling = gain * float(np.sin(th[obs] - self.theta).sum()) if obs.any() else 0.0
            self.theta = float(wrap(self.theta + self.step_dt * (omega + coupling)))
            self.omega = omega
        out = self.shown(amp_pos, amp_neg, amp_mask)
        out.substeps = k
        last_a = getattr(self.controller, "last_action", None)
        if last_a is not None and k:
            a = int(np.asarray(last_a)[0])
            out.action = a
            acts = getattr(self.controller, "actions", ACTIONS)
            out.delta_omega = float(acts[a])
            out.q_values = [float(v) for v in np.asarray(self.controller.last_q)[0]]
            out.xi = [float(v) for v in np.asarray(self.controller.last_xi)[0]]
        elif k and getattr(self.controller, "last_xi", None) is not None:
            # a lead avatar: xi = [arg q_a, 1 - |q_a|, omega_hat, delta (, g)] of the last substep
            out.xi = [float(v) for v in np.asarray(self.controller.last_xi)[0]]
        return out
