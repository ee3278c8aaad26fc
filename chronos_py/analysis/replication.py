"""Synthetic replications of recorded trials (the paper's synthetic-vs-real comparison).

For each recorded trial, B groups are simulated with :func:`chronos_py.core.simulation.simulate_group`
on the trial's own network (the same humans, graph, avatar attachments, replaced participant):

* humans: natural frequencies = the participants' Solo frequencies, redrawn every step from a
  Gaussian of std ``jitter_std`` (the estimate of :mod:`.coupling` unless given); each ball a
  human sees pulls with the estimated group coupling c (``normalization`` as in the estimate);
* the avatar: the trial's controller (the CA from its recorded policy file via
  ``chronos_py.policy.load_policy(path).make_controller()``, the naive avatar, or a fixed
  frequency), with its own Kuramoto term c_a / (number it observes) (``TrialConfig.coupling``,
  default 1.25, the deployed avatar's "degree" normalization), starting at theta_a = pi/2, omega_a = 0
  as the server's;
* initial phases: the trial's first recorded phases (humans), pi/2 (avatar);
* the humans perceive the others ``lag_s`` late (the perception lag of the coupling fit), the
  avatar perceives current phases (``simulate_group``'s ``delay_steps``);
* Euler steps of ``sim_dt`` (0.01 s, the paper CA's training Delta t; a CA trial runs at its
  policy's own Delta t, the jitter rescaled to the same phase diffusion) for the trial's duration.

When the policy cannot be loaded the CA is replaced by the naive avatar and a note says so.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from chronos_py.core.avatars import FixedFrequencyController, NaiveController
from chronos_py.core.kuramoto import GaussianFrequencies, coupling_matrix
from chronos_py.core.simulation import simulate_group
from chronos_py.policy import DEFAULT_CA_POLICY

from .metrics import DEFAULT_WINDOW_S, order_metrics, paper_metric
from .session import TrialData

log = logging.getLogger(__name__)
DEFAULT_AVATAR_COUPLING = 1.25


@dataclass
class Replication:
    """Metrics of the B simulated replications of one recorded trial."""

    trial_index: int
    condition: str | None
    metric: str
    values: dict[str, list[float]]  # metric name -> B values
    controller: str
    notes: list[str] = field(default_factory=list)

    @property
    def paper_values(self) -> list[float]:
        return self.values[self.metric]


_POLICIES: dict[str, object] = {}  # name -> the loaded Policy
_POLICY_ERRORS: dict[str, str] = {}  # name -> why it could not be loaded


def _load_policy(name: str):
    """The policy (cached per name), or None when it cannot be loaded (the reason, warned once,
    in ``_POLICY_ERRORS[name]``)."""
    if name not in _POLICIES and name not in _POLICY_ERRORS:
        try:
            from chronos_py.policy import load_policy

            _POLICIES[name] = load_policy(name)
        except Exception as exc:  # noqa: BLE001 - no policy runtime / file: said once, go on
            log.warning("CA policy %r unavailable (%s: %s): CA trials are replicated with the naive "
                        "avatar instead", name, type(exc).__name__, exc)
            _POLICY_ERRORS[name] = f"{type(exc).__name__}: {exc}"
    return _POLICIES.get(name)


def _controller(trial: TrialData, notes: list[str]):
    kind = trial.avatar
    if kind == "ca":
        policy = trial.policy or DEFAULT_CA_POLICY
        pol = _load_policy(policy)
        if pol is not None:
            return pol.make_controller(), f"ca ({policy})"
        notes.append(f"trial {trial.index}: CA policy {policy!r} unavailable ({_POLICY_ERRORS[policy]}); "
                     f"replicated with the naive avatar instead")
        return NaiveController(), "naive (CA fallback)"
    if kind == "naive":
        coef = trial.config.get("naive_coefficient")
        return NaiveController(memory=coef), "naive"
    if kind == "fixed":
        w = trial.config.get("fixed_omega")
        if w is None:
            w = float(np.nanmedian(trial.omega_a)) if trial.omega_a is not None else 0.0
        return FixedFrequencyController(float(w)), f"fixed ({float(w):.3f} rad/s)"
    return None, "none"


def coupling_gains(trial: TrialData, c: float, normalization: str = "none",
                   avatar_coupling: float | None = None) -> np.ndarray:
    """Per-edge gains K (n, n) for a replication: humans' rows c x G (G for c = 1 under
    ``normalization``), the avatar's row c_a / (number of nodes it observes)."""
    A = trial.adjacency
    n_h = trial.n_humans
    K = np.zeros_like(A)
    K[:n_h] = coupling_matrix(A, c, normalization, group_size=n_h)[:n_h]
    if trial.has_avatar:
        ca = avatar_coupling if avatar_coupling is not None else (
            trial.avatar_coupling if trial.avatar_coupling is not None else DEFAULT_AVATAR_COUPLING)
        K[-1] = coupling_matrix(A, ca, "degree")[-1]
    return K


def replicate_trial(trial: TrialData, c: float, omega: dict[int, float], jitter_std: float,
                    rng: np.random.Generator, n_replications: int = 5, sim_dt: float = 0.01,
                    normalization: str = "none", window_s: float = DEFAULT_WINDOW_S,
                    lag_s: float = 0.0) -> Replication:
    """Simulate ``n_replications`` groups reproducing ``trial`` (see the module docstring)."""
    notes: list[str] = []
    missing = [p for p in trial.humans if p not in omega]
    if missing:
        raise ValueError(f"trial {trial.index}: no Solo frequency for participants {missing}")
    ctrl, ctrl_name = _controller(trial, notes)
    if trial.has_avatar and ctrl is None:
        raise ValueError(f"trial {trial.index}: unknown avatar kind {trial.avatar!r}")
    # a CA steps at the Delta t it was trained for: simulate the trial at that step, with the
    # jitter rescaled so the phase diffusion (sigma^2 dt per second) is the same
    jit = max(0.0, float(jitter_std)) if np.isfinite(jitter_std) else 0.0
    pol = _POLICIES.get(trial.policy or DEFAULT_CA_POLICY) if trial.avatar == "ca" else None
    pol_dt = pol.dt if pol is not None else None
    if pol_dt and abs(pol_dt - sim_dt) > 1e-12:
        jit *= float(np.sqrt(sim_dt / pol_dt))
        sim_dt = float(pol_dt)
    B = int(n_replications)
    means = np.tile([omega[p] for p in trial.humans], (B, 1))
    freqs = GaussianFrequencies(means, jit, rng)
    K = coupling_gains(trial, c, normalization)
    th0 = trial.theta[0].copy()
    if trial.has_avatar:
        th0[-1] = np.pi / 2
    bad = ~np.isfinite(th0)
    th0[bad] = np.pi / 2
    theta0 = np.tile(th0, (B, 1))
    n_steps = max(1, int(round(trial.duration_s / sim_dt)))
    observes = (trial.adjacency[-1] > 0) if trial.has_avatar else None
    if trial.has_avatar and not observes.any():
        observes = None  # pacemaker: simulate_group then lets the controller see all humans
    delay = int(round(lag_s / sim_dt))
    delays = np.full(trial.n_humans, delay) if delay > 0 else None
    res = simulate_group(K, theta0, freqs, n_steps, sim_dt, controller=ctrl,
                         avatar_observes=observes, delay_steps=delays, store=True)
    th = res.theta  # (S, B, n)
    vals: dict[str, list[float]] = {k: [] for k in ("r_net", "r_tot", "rho_net", "rho_tot")}
    for b in range(B):
        m = order_metrics(th[:, b, :], trial.has_avatar, sim_dt, window_s)
        for k, v in m.to_dict().items():
            vals[k].append(v)
    return Replication(trial.index, trial.condition, paper_metric(trial), vals, ctrl_name, notes)


__all__ = ["Replication", "replicate_trial", "coupling_gains", "DEFAULT_AVATAR_COUPLING"]
