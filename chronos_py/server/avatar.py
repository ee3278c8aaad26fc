"""Avatar hosting: a core controller stepped on estimated phases, integrated, turned into x.

Integration choice (documented in docs/wire-protocol.md): a policy avatar (CA) integrates at the
Δt its policy was trained for, with as many substeps per tick as fit (a time accumulator: with
Δt = 0.01 s and a 25 ms tick that is 2 or 3 substeps, 2.5 on average); the humans' phases inside
a tick are extrapolated from their estimated phase velocity. ``integration="tick"`` steps once per
tick with Δt = the tick period instead (the original Chronos' deployed CA did that);
:func:`integration_note` says which applies, in words a lab reads (chronos-server prints it once
per session). The naive and fixed avatars step once per tick (the naive coefficient is defined
per 25 ms step).

Each tick the avatar is shown as it was stepped, during the previous tick, on that tick's
estimates (forward Euler needs nothing newer): :meth:`AvatarHost.step` keeps the state it
reaches for :meth:`AvatarHost.shown_next`, and a tick that does not step the avatar drops it
(:meth:`AvatarHost.rest`).

Avatar phase: dθ_a/dt = ω_a + gain Σ_{j observed} sin(θ_j − θ_a), gain = c / (number observed)
with ``degree`` normalization (the deployed avatar), c with ``none``, c / n_humans with
``group_size``. Position x_a = A cos θ_a, A the averaged half-cycle amplitudes of the observed
participants (all the avatar's attachments if it observes nobody), clipped to [-5, 5].
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from chronos_py.core.angles import wrap
from chronos_py.core.avatars import FixedFrequencyController, NaiveController
from chronos_py.core.controller import AvatarController, Capability, supports
from chronos_py.core.observation import extrapolate, tick_velocity
from chronos_py.core.phase_estimation import averaged_amplitudes, phase_to_position
from chronos_py.wire.messages import X_LIMIT

from .realtime import freeze_long_lived_objects
from .trial import AvatarSpec, Routing, TrialSpec

if TYPE_CHECKING:
    from chronos_py.core.phase_estimation import PhaseEstimatorState
    from chronos_py.policy import Policy

    from .participants import TrialRows

log = logging.getLogger("chronos.server.avatar")


POLICY_WARMUP_CALLS = 5  # TorchScript's profiling executor optimizes on the first calls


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


def integration_note(policy_dt: float | None, tick_dt: float, integration: str,
                     name: str = "the avatar's policy") -> str | None:
    """How a policy avatar is stepped, in a lab's words (None when the policy's Δt is the tick's):
    with ``integration="policy"`` a policy trained with shorter steps takes several per tick, as
    trained; with ``"tick"`` it takes one tick-long step, unlike its training."""
    if policy_dt is None or abs(float(policy_dt) - float(tick_dt)) <= 1e-12:
        return None

    def ms(s: float) -> str:
        return f"{s * 1e3:.3g} ms"

    if integration == "policy":
        return (f"{name} was trained with {ms(policy_dt)} steps and the screens update every "
                f"{ms(tick_dt)}, so the avatar takes {tick_dt / policy_dt:.3g} of its steps per update "
                f"on average, as in its training; nothing to do")
    return (f"{name} was trained with {ms(policy_dt)} steps, but the tick integration "
            f"(--avatar-integration tick) makes it take one {ms(tick_dt)} step per screen update, "
            f"so it behaves differently from its training (as the original Chronos did); "
            f"--avatar-integration policy steps it as trained")


class AvatarHost:
    """One avatar; ``step`` once per tick with the participants' estimates.

    ``controller``: an :class:`AvatarController` stepped with a batch of one (step(theta
    (1, n+1), observed (n+1,), dt) -> ω (1,)); None for a naive or fixed ``spec``.
    ``policy_dt``: the Δt a policy was trained at (None for naive/fixed).
    """

    def __init__(self, spec: AvatarSpec, tick_dt: float, n_humans_in_trial: int,
                 controller: AvatarController | None = None, policy_dt: float | None = None,
                 integration: str = "policy"):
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
        self.controller: AvatarController = controller
        self.controller.reset(1)
        if spec.kind == "ca":
            self.controller.omega_a = np.full(1, float(spec.initial_omega))
        self.policy_dt = policy_dt
        if policy_dt is not None and integration == "policy":
            self.step_dt = float(policy_dt)
        else:
            self.step_dt = self.tick_dt
        note = integration_note(policy_dt, self.tick_dt, integration)
        if note:  # the session says it once, at its start (chronos-server); here per trial
            log.debug("%s", note)
        self.theta = float(wrap(spec.initial_theta))
        self.omega = float(self.controller.omega_a[0])
        self._acc = 0.0
        self._prev_theta: np.ndarray | None = None
        self._next: AvatarStep | None = None  # the state the last step reached, shown next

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

    def shown_next(self, amp_pos: np.ndarray, amp_neg: np.ndarray, amp_mask: np.ndarray) -> AvatarStep:
        """The avatar as the next views show it: the state its last :meth:`step` reached, or its
        current state (:meth:`shown`) when the last tick did not step it."""
        return self._next if self._next is not None else self.shown(amp_pos, amp_neg, amp_mask)

    def rest(self) -> None:
        """A tick that does not step the avatar: the next views show its current state."""
        self._next = None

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
        ctrl = self.controller
        if k and supports(ctrl, Capability.Q_VALUES) and ctrl.last_action is not None:
            a = int(np.asarray(ctrl.last_action)[0])
            out.action = a
            out.delta_omega = float(ctrl.actions[a])
            out.q_values = [float(v) for v in np.asarray(ctrl.last_q)[0]]
            out.xi = [float(v) for v in np.asarray(ctrl.last_xi)[0]]
        elif k and supports(ctrl, Capability.FEATURES) and ctrl.last_xi is not None:
            # a law avatar: xi = [arg q_a, 1 - |q_a|, omega_hat, delta (, g)] of the last substep
            out.xi = [float(v) for v in np.asarray(ctrl.last_xi)[0]]
        self._next = out
        return out


class PolicyCache:
    """The TorchScript policies loaded in this process, and the last controller of each
    policy whose controller declares ``Capability.CONTINUE``, whose adapted state the next trial
    with that policy starts from: the people's reaction delays do not change between the trials
    of a session."""

    def __init__(self):
        self._policies: dict[str, "Policy"] = {}
        self.lead_memory: dict[str, AvatarController] = {}

    def load(self, policy: str) -> "Policy":
        """Load (and warm up) a policy once; importing torch and the first TorchScript calls take
        seconds and hold the GIL, so a session loads its policies before it starts."""
        pol = self._policies.get(policy)
        if pol is None:
            from chronos_py.policy import load_policy  # server extra: torch

            pol = load_policy(policy)
            x = np.zeros((1, pol.input_dim), np.float32)
            for _ in range(POLICY_WARMUP_CALLS):
                pol.forward(x)
            self._policies[policy] = pol
            freeze_long_lived_objects()  # torch's objects: out of the collector's full scans
        return pol

    def controller(self, policy: str, initial_omega: float) -> tuple[AvatarController, "Policy"]:
        """(a new controller of ``policy``, the policy); one that declares ``CONTINUE`` continues
        from the last controller of the same policy."""
        pol = self.load(policy)
        ctrl = pol.make_controller(initial_omega=initial_omega)
        if supports(ctrl, Capability.CONTINUE):
            prev = self.lead_memory.get(policy)
            if prev is not None:
                ctrl.continue_from(prev)
            self.lead_memory[policy] = ctrl
        return ctrl, pol


class AvatarSetup(NamedTuple):
    """A trial's avatar (None without one) and what its TrialConfig record says about it."""

    host: AvatarHost | None
    policy: str | None  # the policy's path, for a CA avatar
    policy_dt: float | None
    substeps: int  # per tick, nominal


def make_avatar(spec: TrialSpec, routing: Routing, tick_dt: float, integration: str,
                policies: PolicyCache) -> AvatarSetup:
    """The avatar of ``spec`` (its controller from ``policies`` for a CA avatar), told the
    trial's graph when its controller is model-based."""
    av = spec.avatar
    if av is None:
        return AvatarSetup(None, None, None, 1)
    ctrl = policy_dt = policy_name = None
    if av.kind == "ca":
        if not av.policy:
            raise ValueError("a CA avatar needs a policy (path or bundled name)")
        ctrl, pol = policies.controller(av.policy, av.initial_omega)
        policy_dt = float(pol.dt)
        policy_name = str(pol.path)
    host = AvatarHost(av, tick_dt, len(spec.participants), controller=ctrl, policy_dt=policy_dt,
                      integration=integration)
    if ctrl is not None and supports(ctrl, Capability.COUPLING):
        # a model-based avatar is told the graph and its own gains (it fits the rest)
        observes = set(routing.avatar_observes)
        ctrl.bind_coupling(host.coupling_matrix(spec.matrix(), [p in observes for p in spec.participants]))
    return AvatarSetup(host, policy_name, policy_dt, max(1, round(tick_dt / host.step_dt)))


class ActiveTrial(NamedTuple):
    """The trial in force: its routing, its avatar (None without one), its participants' rows."""

    routing: Routing
    host: AvatarHost | None
    members: "TrialRows"
    member_ids: frozenset[int]

    def shown(self, est: "PhaseEstimatorState", live: np.ndarray) -> AvatarStep | None:
        """The avatar as the next views show it (None without one), its amplitude from the live
        participants' estimates ``est``."""
        rows = self.members.rows
        if self.host is None or not len(rows):
            return None
        return self.host.shown_next(est.amp_p_pos[rows], est.amp_p_neg[rows], self.members.amplitude & live[rows])

    def step_avatar(self, est: "PhaseEstimatorState", live: np.ndarray, shown: AvatarStep | None) -> None:
        """The avatar's step to the next tick on this tick's estimates, if this tick showed it."""
        if shown is not None:
            rows, m = self.members.rows, self.members
            lv = live[rows]
            self.host.step(est.theta[rows], m.observed & lv, est.amp_p_pos[rows], est.amp_p_neg[rows],
                           m.amplitude & lv)
        elif self.host is not None:
            self.host.rest()
