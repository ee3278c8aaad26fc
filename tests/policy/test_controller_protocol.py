"""One avatar interface: every controller the package makes is a core.avatars.AvatarController and
declares its optional capabilities; the hosts (simulate_group, MultiController, the estimated
observation) act on the declaration, not on the methods' presence."""

import numpy as np
import pytest

from chronos_py.core import graphs
from chronos_py.core.avatars import (CAPABILITIES, AvatarController, FixedFrequencyController,
                                     NaiveController, has_capability)
from chronos_py.core.observation import EstimatedObservation
from chronos_py.core.simulation import simulate_group
from chronos_py.policy import load_policy
from chronos_py.studies.common import MultiController


@pytest.mark.parametrize("name", ["ca_dqn_lead.pt", "ca_plan_obs.pt", "ca_lead_obs.pt", "ca_dqn.pt",
                                  "ca_dqn_delay.pt", "ca_dqn_paper.pt"])
def test_every_shipped_policy_makes_an_avatar_controller_with_declared_capabilities(name):
    ctrl = load_policy(name).make_controller()
    assert isinstance(ctrl, AvatarController)
    assert ctrl.capabilities <= CAPABILITIES
    for cap in ctrl.capabilities:
        assert callable(getattr(ctrl, cap))  # a declared capability is a method it has


def test_plain_avatars_declare_nothing_and_unknown_capabilities_are_refused():
    for ctrl in (NaiveController(), FixedFrequencyController(4.0)):
        assert isinstance(ctrl, AvatarController) and ctrl.capabilities == frozenset()
    with pytest.raises(ValueError, match="unknown controller capability"):
        has_capability(NaiveController(), "bind_couplings")


class _Undeclared(NaiveController):
    """Has a bind_coupling method but does not declare it: nobody calls it."""

    def bind_coupling(self, K):
        raise AssertionError("called without being declared")


def test_hosts_bind_only_declared_controllers():
    K = 0.2 * graphs.with_avatar(graphs.ring(4))
    simulate_group(K, np.zeros((2, 5)), lambda k: np.full((2, 4), 4.0), 3, 0.01, _Undeclared())
    lead = load_policy("ca_dqn_lead.pt").make_controller()
    multi = MultiController([(lead, 1), (_Undeclared(), 1)])
    assert has_capability(multi, "bind_coupling")
    simulate_group(K, np.zeros((2, 5)), lambda k: np.full((2, 4), 4.0), 3, 0.01, multi)
    assert lead._K is not None  # the declared part was told the coupling
    wrapped = EstimatedObservation(load_policy("ca_dqn_lead.pt").make_controller(), np.ones((1, 4)),
                                   np.ones((1, 4)), 0.0, np.random.default_rng(0))
    assert wrapped.capabilities == frozenset({"bind_coupling"})
    assert EstimatedObservation(NaiveController(), np.ones((1, 4)), np.ones((1, 4)), 0.0,
                                np.random.default_rng(0)).capabilities == frozenset()
