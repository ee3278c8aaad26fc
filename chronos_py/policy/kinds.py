"""Policy kinds: the input contract of each TorchScript policy, and its controller.

A *kind* names what the TorchScript module's input and output tensors mean. The package ships
three (``SHIPPED_KINDS``); :func:`register_kind` adds others (the retired kinds of ``research/``
register themselves there, outside the package). :func:`make_controller` gives the
:class:`~chronos_py.core.controller.AvatarController` of each kind.

``ca_dqn_v1`` (the paper's contract, a DQN kind): input (B, 3) = [arg q_a (rad, (-pi, pi]),
1 - |q_a| (in [0, 1]), omega_a (rad/s, the frequency *before* this step's update)], raw (no
scaling), with q_a = mean over the avatar's observed human neighbours j of e^{i(theta_a - theta_j)};
output (B, 11) Q-values for the actions Delta omega = -0.5, -0.4, ..., 0.5 (rad/s) in that order;
the avatar applies ``omega_a <- clip(omega_a + ACTIONS[argmax Q], *omega_bounds)``.

``ca_plan_v1`` (model-predictive, a law kind; :mod:`chronos_py.core.planner`): input (B, 5)
[arg q_a, 1 - |q_a|, omega_hat, delta, g] -> (B, 1) omega_a = omega_hat + g * gain * wrap(delta -
arg q_a), where delta is the lead a plan chose (0 while naive) and g is 1 while a lead is chosen,
0 (the naive avatar) otherwise. The plans come from a delayed Kuramoto model of the group fitted
online and simulated forward; the avatar needs the coupling matrix (the interaction graph and its
own gains), which the simulator and the server give it. Parameters in the metadata field
``plan_params`` (:class:`chronos_py.core.planner.PlanParams`). No ``actions``.

``ca_dqn_lead_v1`` (the default CA; :mod:`chronos_py.policy.lead_dqn`): input (B, 18) features,
output (B, 7) Q-values for its regimes (naive, or a lead of 0-1.5 rad), chosen every decision_s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from chronos_py.core.avatars import CAController
from chronos_py.core.controller import AvatarController

KIND_PAPER = "ca_dqn_v1"
KIND_PLAN = "ca_plan_v1"
KIND_DQN_LEAD = "ca_dqn_lead_v1"
#: the kinds the package itself reads and writes
SHIPPED_KINDS: tuple[str, ...] = (KIND_PAPER, KIND_PLAN, KIND_DQN_LEAD)


def _dqn_lead():
    from . import lead_dqn

    return lead_dqn


@dataclass(frozen=True)
class KindSpec:
    """A kind added with :func:`register_kind`.

    ``input_dim(contract)`` the module's input width from the metadata's ``input_contract``;
    ``output_dim`` its outputs per state; ``fields`` the metadata fields it needs on top of the
    common ones; ``validate(meta)`` raises ValueError on inconsistent kind-specific metadata;
    ``make_controller(module, actions, bounds, contract, initial_omega, meta)`` the controller
    (``module`` a numpy callable (B, input_dim) -> (B, output_dim)); ``actions``: the metadata
    carries the 11 ``ACTIONS`` (a DQN kind); ``law_gain(meta)``: a law kind, whose module must
    compute omega_hat + (g *) gain * wrap(delta - arg q_a) with this gain (``gated``: g is its
    fifth input)."""

    kind: str
    contract: str
    input_dim: Callable[[dict], int]
    output_dim: int
    make_controller: Callable[..., AvatarController]
    fields: tuple[str, ...] = ()
    validate: Callable[[dict], None] | None = None
    actions: bool = False
    law_gain: Callable[[dict], float] | None = None
    gated: bool = False


_REGISTERED: dict[str, KindSpec] = {}


def register_kind(spec: KindSpec) -> None:
    """Make :func:`chronos_py.policy.load_policy` read files of ``spec.kind`` (a shipped kind
    cannot be replaced)."""
    if spec.kind in SHIPPED_KINDS:
        raise ValueError(f"{spec.kind!r} is a shipped kind")
    _REGISTERED[spec.kind] = spec


def registered(kind: str) -> KindSpec | None:
    """The spec of a registered (not shipped) kind, else None."""
    return _REGISTERED.get(kind)


def known_kinds() -> tuple[str, ...]:
    return SHIPPED_KINDS + tuple(_REGISTERED)


def unknown_kind(kind: str) -> ValueError:
    return ValueError(f"unknown policy kind {kind!r} (known: {', '.join(known_kinds())})")


def is_law_kind(kind: str) -> bool:
    """The module gives frequencies omega_a (B, 1), not Q-values."""
    spec = _REGISTERED.get(kind)
    return kind == KIND_PLAN or (spec is not None and spec.law_gain is not None)


def is_gated_law(kind: str) -> bool:
    spec = _REGISTERED.get(kind)
    return kind == KIND_PLAN or (spec is not None and spec.gated)


def has_discrete_actions(kind: str) -> bool:
    """The metadata's ``actions`` are the 11 ACTIONS (the DQN kinds)."""
    spec = _REGISTERED.get(kind)
    return kind == KIND_PAPER or (spec is not None and spec.actions)


INPUT_CONTRACTS: dict[str, str] = {
    KIND_DQN_LEAD: _dqn_lead().INPUT_CONTRACT,
    KIND_PAPER: "float32 (B, 3) = [arg q_a (rad), 1 - |q_a|, omega_a (rad/s)], raw; "
                "q_a = mean_j exp(i(theta_a - theta_j)) over the avatar's observed humans; "
                "output (B, 11) Q-values for actions in order",
    KIND_PLAN: "float32 (B, 5) = [arg q_a (rad), 1 - |q_a|, omega_hat (rad/s), delta (rad), "
               "g (1 while a planned lead is chosen, else 0)]; output (B, 1) omega_a = omega_hat + "
               "g * gain * wrap(delta - arg q_a) (rad/s); plans from an online model (plan_params)",
}


def input_contract(kind: str) -> str:
    spec = _REGISTERED.get(kind)
    if spec is not None:
        return spec.contract
    if kind not in INPUT_CONTRACTS:
        raise unknown_kind(kind)
    return INPUT_CONTRACTS[kind]


def output_dim(kind: str) -> int:
    """Number of outputs per state of a policy of ``kind``: 11 Q-values, 1 frequency, or the
    lead kind's 7 Q-values."""
    if kind == KIND_PAPER:
        return 11
    if kind == KIND_PLAN:
        return 1
    if kind == KIND_DQN_LEAD:
        return _dqn_lead().N_ACTIONS
    spec = _REGISTERED.get(kind)
    if spec is None:
        raise unknown_kind(kind)
    return spec.output_dim


def input_dim(kind: str, contract: dict | None = None) -> int:
    """Number of input features of a policy of ``kind`` (``contract``: its metadata input_contract)."""
    if kind == KIND_PAPER:
        return 3
    if kind == KIND_PLAN:
        return 5
    if kind == KIND_DQN_LEAD:
        return _dqn_lead().N_FEATURES
    spec = _REGISTERED.get(kind)
    if spec is None:
        raise unknown_kind(kind)
    return int(spec.input_dim(contract or {}))


def make_controller(kind: str, module, actions: np.ndarray,
                    bounds: tuple[float, float], contract: dict | None = None,
                    initial_omega: float = 0.0, metadata: dict | None = None) -> AvatarController:
    """The avatar controller for a policy of ``kind``.

    ``module`` is the policy's module as a numpy callable (B, input_dim) -> (B, output_dim): the
    Q-values of a DQN kind (and of ``ca_dqn_lead_v1``), the frequency omega_a (rad/s) of a law
    kind. ``metadata``: the policy's, for the kind's parameters."""
    meta = metadata or {}
    if kind == KIND_DQN_LEAD:
        m = _dqn_lead()
        return m.LeadDQNController(m.LeadDQNParams.from_dict(meta.get("lead_dqn_params") or {}),
                                   module, bounds=bounds, initial_omega=initial_omega)
    if kind == KIND_PLAN:
        from chronos_py.core.planner import PlanningController, PlanParams

        return PlanningController(PlanParams.from_dict(meta.get("plan_params") or {}), bounds=bounds,
                                  initial_omega=initial_omega,
                                  law=lambda x: np.asarray(module(x), float)[:, 0])
    if kind == KIND_PAPER:
        return CAController(module, actions=np.asarray(actions, float).copy(), bounds=bounds,
                            initial_omega=initial_omega)
    spec = _REGISTERED.get(kind)
    if spec is None:
        raise unknown_kind(kind)
    return spec.make_controller(module, actions, bounds, contract or {}, initial_omega, meta)
