"""A ca_dqn_lead_v1 policy (real TorchScript file) hosted by the coordinator over real Zenoh: the
regime and lag estimate it reached in one trial are where the next trial with that policy starts;
its input is recorded."""

import math

import numpy as np
import pytest

import torch

from chronos_py.policy.export import build_metadata, save_policy
from chronos_py.policy.kinds import KIND_DQN_LEAD
from chronos_py.policy.lead_dqn import LeadDQNParams
from chronos_py.server import AvatarSpec, Coordinator, TrialSpec
from chronos_py.server.avatar import AvatarHost
from chronos_py.policy.runtime import load_policy

from server_helpers import ScriptedClient, router_config, run_clients, wait_for

PARAMS = LeadDQNParams(decision_s=0.2, estimator=dict(dither=0.2, dither_period_s=0.5,
                                                     response_time_s=0.5, warmup_s=0.2))
LEAD_REGIME = 4  # lead 0.9 rad


class _Lead(torch.nn.Module):
    """Q-values that always choose the regime LEAD_REGIME."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        q = torch.zeros(x.shape[0], 7)
        q[:, 4] = 1.0
        return q


def _policy(tmp_path):
    meta = build_metadata(kind=KIND_DQN_LEAD, dt=0.01, omega_bounds=(-15.0, 15.0), normalization="none",
                          training_config={"algorithm": "dqn_lead"}, seed=0, name="lead",
                          lead_dqn_params=PARAMS.to_dict())
    path, _ = save_policy(_Lead(), tmp_path / "lead.pt", meta)
    return path


def test_avatar_host_records_the_lead_input(tmp_path):
    pol = load_policy(_policy(tmp_path))
    ctrl = pol.make_controller()
    host = AvatarHost(AvatarSpec(kind="ca", policy="lead", coupling=0.5), 0.025, 3,
                      controller=ctrl, policy_dt=pol.dt)
    ctrl.bind_coupling(host.coupling_matrix(np.ones((3, 3)) - np.eye(3), np.ones(3, bool)))
    theta = np.array([0.0, 0.2, -0.1])
    for _ in range(40):
        theta = theta + 0.025 * 4.0
        st = host.step(theta, np.ones(3, bool), np.ones(3), np.ones(3), np.ones(3, bool))
    assert st.action is None and st.xi is not None and len(st.xi) == 18
    assert 5.0 * st.xi[3] == pytest.approx(4.0, abs=0.2)  # omega_hat / 5: the humans' frequency
    assert st.xi[11 + LEAD_REGIME] == 1.0 and ctrl.action[0] == LEAD_REGIME


@pytest.mark.integration
def test_lead_carries_over_between_trials(port, tmp_path):
    path = str(_policy(tmp_path))
    with Coordinator(session="t", zenoh_config=router_config(port)) as coord:
        coord.preload_policy(path)
        clients = [ScriptedClient(port, p) for p in (1, 2, 3)]
        try:
            for c in clients:
                c.join()
            assert wait_for(lambda: coord.present() == {1, 2, 3})
            spec = AvatarSpec(kind="ca", policy=path, coupling=0.3)
            coord.apply_trial(TrialSpec(participants=(1, 2, 3), graph="ring", trial_index=0, avatar=spec))
            coord.set_state("trial", 0)
            run_clients(clients, 1.5, lambda pid, t: 3.0 * math.cos(2 * math.pi * 0.7 * t + 0.8 * pid))
            first = coord.policies.lead_memory[path]
            # it led and demodulated the humans' response to its dither (they do not respond: the
            # scripted hands move on their own, so no lag passes the noise floor)
            assert first.action[0] == LEAD_REGIME and abs(first._s.X) > 0
            t_first = first._s.t
            coord.apply_trial(TrialSpec(participants=(1, 2, 3), graph="ring", trial_index=1, avatar=spec))
            second = coord.policies.lead_memory[path]
            assert second is not first
            assert second.action[0] == LEAD_REGIME and abs(second._s.X) > 0
            assert second._s.t >= t_first > 1.0  # the dither and the estimate continue (not t = 0)
        finally:
            for c in clients:
                c.close()


@pytest.mark.integration
def test_a_plan_policy_is_told_the_trial_graph_and_plans_on_the_server(port, tmp_path):
    from chronos_py.core.planner import PlanParams
    from chronos_py.policy.export import lead_law_module
    from chronos_py.policy.kinds import KIND_PLAN

    params = PlanParams(warmup_s=0.4, plan_every_s=0.4, window_s=1.0, horizon_s=0.5, max_lag_s=0.2)
    meta = build_metadata(kind=KIND_PLAN, dt=0.01, omega_bounds=(-15.0, 15.0), normalization="none",
                          training_config={"algorithm": "plan"}, seed=0, name="plan",
                          plan_params=params.to_dict())
    path, _ = save_policy(lead_law_module(KIND_PLAN, params.gain), tmp_path / "plan.pt", meta)
    path = str(path)
    with Coordinator(session="t", zenoh_config=router_config(port)) as coord:
        coord.preload_policy(path)
        clients = [ScriptedClient(port, p) for p in (1, 2, 3, 4)]
        try:
            for c in clients:
                c.join()
            assert wait_for(lambda: coord.present() == {1, 2, 3, 4})
            spec = AvatarSpec(kind="ca", policy=path, coupling=0.3)
            coord.apply_trial(TrialSpec(participants=(1, 2, 3, 4), graph="path", trial_index=0, avatar=spec))
            coord.set_state("trial", 0)
            run_clients(clients, 1.5, lambda pid, t: 3.0 * math.cos(2 * math.pi * 0.7 * t + 0.8 * pid))
            ctrl = coord.policies.lead_memory[path]
            K = ctrl._K
            # the path 1-2-3-4 among the humans, then the avatar's own gain to each of them
            np.testing.assert_array_equal(K[:4, :4], [[0, 1, 0, 0], [1, 0, 1, 0], [0, 1, 0, 1], [0, 0, 1, 0]])
            np.testing.assert_allclose(K[4, :4], 0.3 / 4)  # the default normalization: by degree
            assert ctrl.plans >= 1 and ctrl.model is not None
        finally:
            for c in clients:
                c.close()
