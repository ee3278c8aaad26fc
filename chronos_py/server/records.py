"""The coordinator's own records (``chronos_py.wire.records``), built from what the tick holds."""

from __future__ import annotations

import math

import numpy as np

from chronos_py.core.phase_estimation import PhaseEstimatorState
from chronos_py.wire.records import AvatarState, PhaseEstimates, SlotAssignment, TickStats, TrialConfig

from .avatar import AvatarSetup, AvatarStep
from .clock import TickPacer
from .trial import Routing, TrialSpec


def trial_config(spec: TrialSpec, routing: Routing, avatar: AvatarSetup, now: int) -> TrialConfig:
    av = spec.avatar
    return TrialConfig(trial_index=spec.trial_index, server_time_ns=now, condition=spec.condition,
                       graph=spec.graph, directed=spec.directed, participants=list(spec.participants),
                       adjacency=[[int(v) for v in row] for row in spec.matrix()],
                       avatar=av.kind if av else "none", avatar_attach=list(routing.avatar_attach),
                       avatar_observes=list(routing.avatar_observes), replaced=routing.replaced,
                       policy=avatar.policy, policy_dt=avatar.policy_dt, substeps=avatar.substeps,
                       coupling=av.coupling if av else None,
                       coupling_normalization=av.coupling_normalization if av else None,
                       naive_coefficient=av.naive_coefficient if av else None,
                       fixed_omega=av.fixed_omega if av else None, slot_seed=spec.slot_seed)


def slot_assignment(routing: Routing, now: int) -> SlotAssignment:
    slots = {str(v): {str(i + 1): ident for i, ident in enumerate(routing.identity_strings(v))}
             for v in routing.slots}
    return SlotAssignment(trial_index=routing.spec.trial_index, server_time_ns=now,
                          slot_seed=routing.spec.slot_seed, slots=slots)


def phase_estimates(k: int, now: int, state: str, trial_index: int | None, pids: list[int], x: np.ndarray,
                    est: PhaseEstimatorState, fresh: np.ndarray, r_net: float, r_tot: float) -> PhaseEstimates:
    """Every row's position and estimates at tick ``k`` (built without validation: the arrays are
    the tick's own); an undefined (NaN) order parameter is recorded as null."""
    return PhaseEstimates.model_construct(
        v=1, tick=k, server_time_ns=now, trial_index=trial_index, state=state, participants=list(pids),
        x=x.tolist(), theta=est.theta.tolist(), amp_pos=est.amp_p_pos.tolist(),
        amp_neg=est.amp_p_neg.tolist(), fresh=fresh.tolist(),
        r_net=None if math.isnan(r_net) else r_net, r_tot=None if math.isnan(r_tot) else r_tot)


def avatar_state(k: int, now: int, kind: str, shown: AvatarStep) -> AvatarState:
    """The avatar as tick ``k``'s views showed it."""
    return AvatarState(tick=k, server_time_ns=now, kind=kind, theta=shown.theta, omega=shown.omega, x=shown.x,
                       amp_pos=shown.amp_pos, amp_neg=shown.amp_neg, substeps=shown.substeps,
                       action=shown.action, delta_omega=shown.delta_omega, q_values=shown.q_values, xi=shown.xi)


def tick_stats(now: int, tick: int, pacer: TickPacer | None, processing_ns, last: int,
               rejected_total: int) -> TickStats:
    """The pacing of the ``last`` ticks: their lateness and processing times (ns)."""
    lateness = list(pacer.lateness)[-last:] if pacer else []
    processing = list(processing_ns)[-last:]
    return TickStats(server_time_ns=now, tick=tick, missed_deadlines=pacer.missed if pacer else 0,
                     late_p99_ns=int(np.percentile(lateness, 99)) if lateness else 0,
                     processing_p99_ns=int(np.percentile(processing, 99)) if processing else 0,
                     rejected_total=rejected_total)
