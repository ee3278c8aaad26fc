"""The retired policy kinds, registered with the package's runtime: ``ca_dqn_hist_v1`` (the history
DQN), ``ca_lead_v1`` (the lead law) and ``ca_lead_sync_v1`` (the gated lead law). The package
ships only ``ca_dqn_v1``, ``ca_plan_v1`` and ``ca_dqn_lead_v1``; importing this module makes
``chronos_py.policy.load_policy`` read the files of ``research/policies/`` as well:

    import sys; sys.path.insert(0, "research")
    import retired_kinds  # noqa: F401 - registers the kinds
    load_policy("research/policies/ca_lead_obs.pt")

Contracts (the metadata's ``input_contract``; their model cards are in
docs/notes/policies-retired.md):

* ``ca_dqn_hist_v1``: input (B, 3 H) = the ``ca_dqn_v1`` state now, then ``s``, ``2s``, ...,
  ``(H - 1) s`` steps ago (``history_length`` H, ``history_stride`` s); before enough steps have
  passed the missing entries repeat the oldest state available; output (B, 11) Q-values.
* ``ca_lead_v1``: input (B, 4) = [arg q_a, 1 - |q_a|, omega_hat, delta]; output (B, 1) omega_a =
  omega_hat + gain * wrap(delta - arg q_a); the lead follows the loop lag the avatar measures
  (``chronos_py.core.lead``, metadata ``lead_params``, ``sync_gate`` 0).
* ``ca_lead_sync_v1``: that input followed by the synchrony gate g in [0, 1]; omega_a = omega_hat
  + g * gain * wrap(delta - arg q_a); ``lead_params.sync_gate`` 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chronos_py.core.avatars import CAController
from chronos_py.core.controller import Capability
from chronos_py.core.lead import LeadParams, LeadSeekingController
from chronos_py.policy.env import KIND_HISTORY, HistoryFeatures
from chronos_py.policy.kinds import KindSpec, register_kind, registered

KIND_LEAD = "ca_lead_v1"
KIND_LEAD_SYNC = "ca_lead_sync_v1"


@dataclass
class HistoryCAController(CAController):
    """A CA on the ca_dqn_hist_v1 contract: ``CAController`` whose Q function sees the history of
    states (one observation mask (n,) for the batch: no ``ROW_MASKS``)."""

    capabilities = frozenset({Capability.FEATURES, Capability.Q_VALUES})
    history_length: int = 1
    history_stride: int = 1

    def __post_init__(self) -> None:
        self._hist = HistoryFeatures(self.history_length, self.history_stride)

    def reset(self, batch: int) -> None:
        super().reset(batch)
        self._hist.reset(batch)

    def q_input(self, xi: np.ndarray) -> np.ndarray:
        return self._hist.push(xi)


def _history_controller(module, actions, bounds, contract, initial_omega, meta):
    return HistoryCAController(module, actions=np.asarray(actions, float).copy(), bounds=bounds,
                               initial_omega=initial_omega, history_length=int(contract["history_length"]),
                               history_stride=int(contract["history_stride"]))


def _lead_params(meta: dict) -> LeadParams:
    try:
        return LeadParams.from_dict(meta["lead_params"]).validate()
    except (TypeError, ValueError, AttributeError) as exc:
        raise ValueError(f"lead_params invalid: {exc}") from None


def _validate_lead(kind: str):
    def check(meta: dict) -> None:
        params = _lead_params(meta)
        gated = bool(np.all(np.asarray(params.sync_gate) > 0))
        if gated != (kind == KIND_LEAD_SYNC):
            raise ValueError(f"lead_params.sync_gate = {params.sync_gate} does not fit kind {kind!r} "
                             f"(1 for {KIND_LEAD_SYNC}, 0 otherwise)")
    return check


def _lead_controller(module, actions, bounds, contract, initial_omega, meta):
    return LeadSeekingController(_lead_params(meta), bounds=bounds, initial_omega=initial_omega,
                                 law=lambda x: np.asarray(module(x), float)[:, 0])


def _lead_gain(meta: dict) -> float:
    return float(np.mean(_lead_params(meta).gain))


SPECS = (
    KindSpec(KIND_HISTORY,
             "float32 (B, 3*H) = [xi(k), xi(k-s), ..., xi(k-(H-1)s)], each xi as ca_dqn_v1, "
             "missing history repeats the oldest available; output (B, 11) Q-values",
             input_dim=lambda c: 3 * int(c.get("history_length", 0)), output_dim=11,
             make_controller=_history_controller, fields=("actions",), actions=True),
    KindSpec(KIND_LEAD,
             "float32 (B, 4) = [arg q_a (rad), 1 - |q_a|, omega_hat (rad/s), delta (rad)]; "
             "output (B, 1) omega_a (rad/s); lead from the measured loop lag (lead_params)",
             input_dim=lambda c: 4, output_dim=1, make_controller=_lead_controller,
             fields=("lead_params",), validate=_validate_lead(KIND_LEAD), law_gain=_lead_gain),
    KindSpec(KIND_LEAD_SYNC,
             "float32 (B, 5) = [arg q_a (rad), 1 - |q_a|, omega_hat (rad/s), delta (rad), "
             "g (synchrony gate, 0..1)]; output (B, 1) omega_a = omega_hat + g * gain * "
             "wrap(delta - arg q_a) (rad/s); lead and gate from lead_params",
             input_dim=lambda c: 5, output_dim=1, make_controller=_lead_controller,
             fields=("lead_params",), validate=_validate_lead(KIND_LEAD_SYNC), law_gain=_lead_gain,
             gated=True),
)

for _spec in SPECS:
    if registered(_spec.kind) is None:
        register_kind(_spec)
