"""Policy kinds: the input contract of each TorchScript policy, and its controller.

A *kind* names what the TorchScript module's input and output tensors mean. A DQN kind
(``DQN_KINDS``) maps a float32 tensor (B, input_dim) to (B, 11) Q-values for the actions
Delta omega = -0.5, -0.4, ..., 0.5 (rad/s) in that order; the avatar applies
``omega_a <- clip(omega_a + ACTIONS[argmax Q], *omega_bounds)``. A law kind (``LAW_KINDS``) maps
it to (B, 1) frequencies omega_a (rad/s). :func:`make_controller` gives the
:class:`~chronos_py.core.controller.AvatarController` of each kind.

``ca_dqn_v1`` (the paper's contract): input (B, 3) = [arg q_a (rad, (-pi, pi]), 1 - |q_a| (in [0, 1]),
omega_a (rad/s, the frequency *before* this step's update)], raw (no scaling), with
q_a = mean over the avatar's observed human neighbours j of e^{i(theta_a - theta_j)}.

``ca_dqn_hist_v1`` (delay-robust): input (B, 3 * H) = the ``ca_dqn_v1`` state of the
current step followed by the states of the H - 1 previous *decision points*, spaced
``history_stride`` steps apart (oldest last): [xi(k), xi(k - s), ..., xi(k - (H-1) s)]. Before enough
steps have passed the missing entries repeat the oldest available state. ``H`` and ``s`` are in
the metadata (``input_contract.history_length``, ``input_contract.history_stride``).

``ca_lead_v1`` (delay-compensating; :mod:`chronos_py.core.lead`): input (B, 4) =
[arg q_a (rad), 1 - |q_a|, omega_hat (rad/s, the naive avatar's estimate of the observed humans'
frequency), delta (rad, the lead the avatar wants on the group, dither included)]; output (B, 1) =
omega_a (rad/s, before the omega bounds). The lead follows the loop lag the avatar measures from
the humans' response to a small phase dither, with the parameters in the metadata field ``lead_params``
(:class:`chronos_py.core.lead.LeadParams`); the module holds the tracking law
omega_a = omega_hat + gain * wrap(delta - arg q_a) with the same ``gain``. No ``actions``.

``ca_lead_sync_v1`` (delay-compensating with a synchrony gate): input (B, 5) = the
``ca_lead_v1`` input followed by g (in [0, 1], the synchrony gate: 1 in a poorly synchronized group,
0 in one whose observed humans' averaged order parameter is above ``sync_low + sync_width``);
output (B, 1) = omega_a = omega_hat + g * gain * wrap(delta - arg q_a). ``lead_params.sync_gate``
is 1 (and 0 for ``ca_lead_v1``); with g = 0 the avatar is exactly the naive avatar.

``ca_plan_v1`` (model-predictive; :mod:`chronos_py.core.planner`): the input and module
of ``ca_lead_sync_v1`` - (B, 5) [arg q_a, 1 - |q_a|, omega_hat, delta, g] -> omega_a = omega_hat
+ g * gain * wrap(delta - arg q_a) - where delta is the lead a plan chose (0 while naive) and g is
1 while a lead is chosen, 0 (the naive avatar) otherwise. The plans come from a delayed Kuramoto
model of the group fitted online and simulated forward; the avatar needs the coupling matrix (the
interaction graph and its own gains), which the simulator and the server give it. Parameters in
the metadata field ``plan_params`` (:class:`chronos_py.core.planner.PlanParams`). No ``actions``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from chronos_py.core.avatars import (ACTIONS, OMEGA_BOUNDS, CAController, QFunction, apply_action,
                                     ca_observation, greedy_actions)
from chronos_py.core.controller import AvatarController, Capability

KIND_PAPER = "ca_dqn_v1"
KIND_HISTORY = "ca_dqn_hist_v1"
KIND_LEAD = "ca_lead_v1"
KIND_LEAD_SYNC = "ca_lead_sync_v1"
KIND_PLAN = "ca_plan_v1"
KIND_DQN_LEAD = "ca_dqn_lead_v1"
KINDS: tuple[str, ...] = (KIND_PAPER, KIND_HISTORY, KIND_LEAD, KIND_LEAD_SYNC, KIND_PLAN, KIND_DQN_LEAD)
#: the kinds whose module is a tracking law driven by chronos_py.core.lead (metadata lead_params)
LEAD_KINDS: tuple[str, ...] = (KIND_LEAD, KIND_LEAD_SYNC)
DQN_KINDS: tuple[str, ...] = (KIND_PAPER, KIND_HISTORY)
#: the kinds whose module is the tracking law omega_hat + (g *) gain * wrap(delta - arg q_a)
LAW_KINDS: tuple[str, ...] = LEAD_KINDS + (KIND_PLAN,)
#: the law kinds whose module takes the gate g as a fifth input
GATED_KINDS: tuple[str, ...] = (KIND_LEAD_SYNC, KIND_PLAN)

def _dqn_lead():
    from . import lead_dqn

    return lead_dqn


INPUT_CONTRACTS: dict[str, str] = {
    KIND_DQN_LEAD: _dqn_lead().INPUT_CONTRACT,
    KIND_PAPER: "float32 (B, 3) = [arg q_a (rad), 1 - |q_a|, omega_a (rad/s)], raw; "
                "q_a = mean_j exp(i(theta_a - theta_j)) over the avatar's observed humans; "
                "output (B, 11) Q-values for actions in order",
    KIND_HISTORY: "float32 (B, 3*H) = [xi(k), xi(k-s), ..., xi(k-(H-1)s)], each xi as ca_dqn_v1, "
                  "missing history repeats the oldest available; output (B, 11) Q-values",
    KIND_LEAD: "float32 (B, 4) = [arg q_a (rad), 1 - |q_a|, omega_hat (rad/s), delta (rad)]; "
               "output (B, 1) omega_a (rad/s); lead from the measured loop lag (lead_params)",
    KIND_LEAD_SYNC: "float32 (B, 5) = [arg q_a (rad), 1 - |q_a|, omega_hat (rad/s), delta (rad), "
                    "g (synchrony gate, 0..1)]; output (B, 1) omega_a = omega_hat + g * gain * "
                    "wrap(delta - arg q_a) (rad/s); lead and gate from lead_params",
    KIND_PLAN: "float32 (B, 5) = [arg q_a (rad), 1 - |q_a|, omega_hat (rad/s), delta (rad), "
               "g (1 while a planned lead is chosen, else 0)]; output (B, 1) omega_a = omega_hat + "
               "g * gain * wrap(delta - arg q_a) (rad/s); plans from an online model (plan_params)",
}


def output_dim(kind: str) -> int:
    """Number of outputs per state of a policy of ``kind``: 11 Q-values, or 1 frequency."""
    if kind in DQN_KINDS:
        return 11
    if kind in LAW_KINDS:
        return 1
    if kind == KIND_DQN_LEAD:
        return _dqn_lead().N_ACTIONS
    raise ValueError(f"unknown policy kind {kind!r} (known: {', '.join(KINDS)})")


def input_dim(kind: str, contract: dict | None = None) -> int:
    """Number of input features of a policy of ``kind`` (``contract``: its metadata input_contract)."""
    if kind == KIND_PAPER:
        return 3
    if kind == KIND_HISTORY:
        return 3 * int((contract or {}).get("history_length", 0))
    if kind == KIND_LEAD:
        return 4
    if kind in GATED_KINDS:
        return 5
    if kind == KIND_DQN_LEAD:
        return _dqn_lead().N_FEATURES
    raise ValueError(f"unknown policy kind {kind!r} (known: {', '.join(KINDS)})")


class HistoryFeatures:
    """Ring buffer of past ca_dqn_v1 states, batched; builds the ca_dqn_hist_v1 input (B, 3 H)."""

    def __init__(self, history_length: int, history_stride: int):
        if history_length < 1 or history_stride < 1:
            raise ValueError("history_length and history_stride must be >= 1")
        self.H, self.s = int(history_length), int(history_stride)
        self.buf: np.ndarray | None = None  # (L, B, 3), L = (H - 1) s + 1, newest at index `pos`
        self.count = 0
        self.pos = 0

    def reset(self, batch: int) -> None:
        self.buf = np.zeros(((self.H - 1) * self.s + 1, batch, 3), np.float32)
        self.count = 0
        self.pos = 0

    def push(self, xi: np.ndarray) -> np.ndarray:
        """Store xi (B, 3) as the newest state and return the features (B, 3 H) float32."""
        L = self.buf.shape[0]
        self.pos = (self.pos + 1) % L
        self.buf[self.pos] = xi
        self.count = min(self.count + 1, L)
        lags = np.minimum(np.arange(self.H) * self.s, self.count - 1)
        rows = self.buf[(self.pos - lags) % L]  # (H, B, 3)
        return np.ascontiguousarray(rows.transpose(1, 0, 2).reshape(rows.shape[1], -1))


@dataclass
class HistoryCAController:
    """A CA on the ca_dqn_hist_v1 contract, an :class:`AvatarController` like :class:`CAController`
    (one observation mask (n,) for the batch: no ``ROW_MASKS``)."""

    capabilities = frozenset({Capability.FEATURES, Capability.Q_VALUES})
    q_function: QFunction
    history_length: int
    history_stride: int
    actions: np.ndarray = field(default_factory=lambda: ACTIONS.copy())
    bounds: tuple[float, float] = OMEGA_BOUNDS
    initial_omega: float = 0.0
    omega_a: np.ndarray = field(default_factory=lambda: np.zeros(1))
    last_action: np.ndarray | None = None
    last_q: np.ndarray | None = None
    last_xi: np.ndarray | None = None

    def __post_init__(self) -> None:
        self._hist = HistoryFeatures(self.history_length, self.history_stride)

    def reset(self, batch: int) -> None:
        self.omega_a = np.full(batch, float(self.initial_omega))
        self.last_action = self.last_q = self.last_xi = None
        self._hist.reset(batch)

    def step(self, theta: np.ndarray, observed: np.ndarray, dt: float) -> np.ndarray:
        others = theta[:, :-1]
        obs = np.asarray(observed, dtype=bool)[: others.shape[1]]
        xi = ca_observation(theta[:, -1], others, obs, self.omega_a)
        feats = self._hist.push(xi)
        q = np.asarray(self.q_function(feats))
        a = greedy_actions(q)
        if not obs.any():
            a = np.full(len(a), int(np.argmin(np.abs(self.actions))))
        self.omega_a = apply_action(self.omega_a, self.actions[a], self.bounds)
        self.last_action, self.last_q, self.last_xi = a, q, feats
        return self.omega_a


def make_controller(kind: str, module, actions: np.ndarray,
                    bounds: tuple[float, float], contract: dict | None = None,
                    initial_omega: float = 0.0, lead_params: dict | None = None,
                    plan_params: dict | None = None,
                    lead_dqn_params: dict | None = None) -> AvatarController:
    """The avatar controller for a policy of ``kind``.

    ``module`` is the policy's module as a numpy callable (B, input_dim) -> (B, output_dim): the
    Q-values of a DQN kind (and of ``ca_dqn_lead_v1``), the frequency omega_a (rad/s) of a law
    kind."""
    if kind == KIND_DQN_LEAD:
        m = _dqn_lead()
        return m.LeadDQNController(m.LeadDQNParams.from_dict(lead_dqn_params or {}), module,
                                   bounds=bounds, initial_omega=initial_omega)
    if kind == KIND_PLAN:
        from chronos_py.core.planner import PlanningController, PlanParams

        return PlanningController(PlanParams.from_dict(plan_params or {}), bounds=bounds,
                                  initial_omega=initial_omega,
                                  law=lambda x: np.asarray(module(x), float)[:, 0])
    if kind in LEAD_KINDS:
        from chronos_py.core.lead import LeadParams, LeadSeekingController

        return LeadSeekingController(LeadParams.from_dict(lead_params or {}), bounds=bounds,
                                     initial_omega=initial_omega,
                                     law=lambda x: np.asarray(module(x), float)[:, 0])
    if kind == KIND_PAPER:
        return CAController(module, actions=np.asarray(actions, float).copy(), bounds=bounds,
                            initial_omega=initial_omega)
    if kind == KIND_HISTORY:
        c = contract or {}
        return HistoryCAController(module, int(c["history_length"]), int(c["history_stride"]),
                                   actions=np.asarray(actions, float).copy(), bounds=bounds,
                                   initial_omega=initial_omega)
    raise ValueError(f"unknown policy kind {kind!r} (known: {', '.join(KINDS)})")
