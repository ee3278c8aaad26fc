"""core.planner: the online model fit recovers a delayed group it did not see configured, the
planner's naive limit is exactly the naive avatar, and plans are seeded, spread over steps and
refused without the graph."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from chronos_py.core import graphs
from chronos_py.core.avatars import NaiveController
from chronos_py.core.planner import PlanningController, PlanParams, fit_delayed_kuramoto
from chronos_py.core.simulation import simulate_group

DT = 0.01


class _Freq:
    def __init__(self, means, std, seed):
        self.means, self.std, self.rng = np.asarray(means, float), std, np.random.default_rng(seed)

    def __call__(self, k):
        return self.means + self.std * self.rng.standard_normal(self.means.shape)


class _Recorder:
    """A fixed-frequency avatar that records what it observes (to fit on)."""

    capabilities = frozenset()

    def __init__(self, omega):
        self.omega, self.seen = omega, []

    def reset(self, batch):
        self.omega_a = np.full(batch, self.omega)

    def step(self, theta, observed, dt):
        self.seen.append(theta.copy())
        return self.omega_a


def _group(n=5, gain=0.4, avatar_gain=0.4, tau=0.2):
    A = graphs.with_avatar(graphs.make_graph("ring", n))
    K = gain * A
    K[:n, n] = avatar_gain
    return K, int(round(tau / DT))


def test_fit_recovers_frequencies_coupling_and_the_loop_lag():
    n, gain, c, tau = 5, 0.4, 0.6, 0.2
    K, d = _group(n, gain, c, tau)
    K[n, :n] = 0.0  # a pacemaker: it keeps sweeping past the group instead of locking to it
    means = np.array([[3.6, 4.0, 4.4, 3.8, 4.2]])
    rec = _Recorder(2.5)  # the avatar sweeps relative to the group: the avatar gain is identifiable
    rng = np.random.default_rng(0)
    simulate_group(K, rng.uniform(-np.pi, np.pi, (1, n + 1)), _Freq(means, 0.3, 1), 9000, DT, rec,
                   avatar_observes=np.r_[np.ones(n, bool), False], delay_steps=np.full(n, d))
    H = np.asarray(rec.seen)[::2]  # sampled every 0.02 s
    fit = fit_delayed_kuramoto(H, (K[:n, :n] > 0)[None], 0.02, 20)
    with pytest.raises(StopIteration) as done:
        while True:
            next(fit)
    m = done.value.value
    assert m.lag_s[0] == pytest.approx(tau, abs=0.021)
    assert m.human_gain[0] == pytest.approx(gain, rel=0.15)
    assert m.avatar_gain[0] == pytest.approx(c, rel=0.15)
    np.testing.assert_allclose(m.omega[0], means[0], atol=0.1)
    # the velocity noise per 0.02 s sample: 0.3 rad/s per 0.01 s step, averaged over two
    np.testing.assert_allclose(m.noise_std[0], 0.3 / np.sqrt(2), rtol=0.15)


def test_fit_needs_enough_samples():
    with pytest.raises(ValueError, match="at least"):
        next(fit_delayed_kuramoto(np.zeros((5, 1, 4)), np.ones((1, 3, 3)), 0.02, 10))


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**16), tau=st.sampled_from([0.0, 0.1, 0.25]),
       gain=st.floats(0.1, 1.5))
def test_with_an_unreachable_margin_the_planner_is_exactly_the_naive_avatar(seed, tau, gain):
    n = 4
    K, d = _group(n, gain, gain, tau)
    rng = np.random.default_rng(seed)
    means = rng.uniform(3.0, 5.0, (2, n))
    theta0 = rng.uniform(-np.pi, np.pi, (2, n + 1))
    p = PlanParams(margin=1e9, warmup_s=2.0, plan_every_s=2.0, window_s=8.0, horizon_s=4.0, chunk_steps=50)
    runs = []
    for ctrl in (PlanningController(p), NaiveController()):
        res = simulate_group(K, theta0, _Freq(means, 0.3, seed), 1200, DT, ctrl,
                             delay_steps=np.full(n, d) if d else None, store=True, store_every=10)
        runs.append(res)
        if isinstance(ctrl, PlanningController):
            assert ctrl.plans >= 3 and np.all(ctrl.gate == 0)  # it planned, and chose naive
    np.testing.assert_array_equal(runs[0].omega_a, runs[1].omega_a)
    np.testing.assert_array_equal(runs[0].theta, runs[1].theta)


def _delayed_weak_ring(seed=3, T=75.0, params=PlanParams(warmup_s=20.0, plan_every_s=15.0, window_s=60.0,
                                                         horizon_s=30.0)):
    n = 7
    K, d = _group(n, 0.18, 0.18, 0.2)
    K[n, :n] = 0.18
    rng = np.random.default_rng(seed)
    means = np.array([[4.26, 4.31, 4.67, 4.30, 4.36, 2.94, 4.22]])  # Alderisio group 1's spread
    ctrl = PlanningController(params)
    res = simulate_group(K, np.full((1, n + 1), np.pi / 2), _Freq(means, 0.3, seed), int(T / DT), DT, ctrl,
                         delay_steps=np.full(n, d), store=True, store_every=100)
    return ctrl, res, rng


@pytest.mark.slow  # a long planning run; ./run.sh test-all
def test_the_planner_leads_a_weakly_coupled_late_group_and_is_seeded():
    ctrl, res, _ = _delayed_weak_ring()
    assert ctrl.plans >= 3
    assert ctrl.gate[0] == 1 and ctrl.lead[0] >= 0.6  # humans 0.2 s late: a large lead pays
    assert ctrl.lag_s[0] == pytest.approx(0.2, abs=0.05)
    assert ctrl.predicted_gain[0] > 0
    ctrl2, res2, _ = _delayed_weak_ring()
    np.testing.assert_array_equal(res.theta, res2.theta)  # same seeds, same run


def test_a_plan_is_spread_over_steps_and_adopted_when_complete():
    p = PlanParams(warmup_s=1.0, plan_every_s=100.0, window_s=3.0, horizon_s=2.0, chunk_steps=10, margin=0.0)
    ctrl = PlanningController(p, coupling=_group(3, 0.5, 0.5, 0.1)[0])
    ctrl.reset(1)
    theta = np.zeros((1, 4))
    pending = []
    for k in range(400):
        theta = theta + DT * np.array([[4.0, 4.2, 3.9, 4.1]])
        ctrl.step(theta, np.r_[np.ones(3, bool), False], DT)
        pending.append(ctrl._job is not None)
    # horizon 2 s at 0.02 s = 100 model steps in chunks of 10, after one step per fitted lag (21)
    first = pending.index(True)
    assert first == 100 and sum(pending) == 21 + 10 and ctrl.plans == 1


def test_planning_without_the_graph_says_what_is_missing():
    ctrl = PlanningController(PlanParams(warmup_s=0.5, window_s=2.0, horizon_s=1.0))
    ctrl.reset(1)
    theta = np.zeros((1, 3))
    with pytest.raises(ValueError, match="bind_coupling"):
        for _ in range(200):
            theta = theta + 0.04
            ctrl.step(theta, np.array([True, True, False]), DT)


@pytest.mark.parametrize("bad,match", [({"margin": -1.0}, "margin"), ({"leads": []}, "leads"),
                                       ({"horizon_s": 500.0}, "horizon_s"), ({"speed": 1}, "speed"),
                                       ({"n_samples": 0}, "n_samples")])
def test_bad_plan_params_are_refused_by_name(bad, match):
    with pytest.raises((ValueError, TypeError), match=match):
        PlanParams.from_dict(bad)


def test_the_next_trial_continues_with_the_history_choice_and_schedule():
    p = PlanParams(warmup_s=1.0, plan_every_s=1.0, window_s=3.0, horizon_s=1.0, chunk_steps=100)
    K = _group(3, 0.5, 0.5, 0.1)[0]
    obs = np.r_[np.ones(3, bool), False]

    def run(ctrl, steps, theta):
        for _ in range(steps):
            theta = theta + DT * np.array([[4.0, 4.2, 3.9, 4.1]])
            ctrl.step(theta, obs, DT)
        return theta

    first = PlanningController(p, coupling=K)
    theta = run(first, 300, np.zeros((1, 4)))
    assert first.plans >= 1
    second = PlanningController(p, coupling=K)
    second.continue_from(first)
    assert len(second._hist) == len(first._hist) and second.plans == first.plans
    np.testing.assert_array_equal(second.choice, first.choice)
    run(second, 120, theta)  # 1.2 s: a fresh controller would still be warming up
    assert second.plans > first.plans
    # other people next time: the history starts again
    third = PlanningController(p, coupling=_group(4, 0.5, 0.5, 0.1)[0])
    third.continue_from(second)
    third.step(np.zeros((1, 5)), np.r_[np.ones(4, bool), False], DT)
    assert len(third._hist) == 1


def _finish(gen):
    with pytest.raises(StopIteration) as done:
        while True:
            next(gen)
    return done.value.value


def test_instrumental_variables_survive_phase_noise_that_breaks_least_squares():
    """Estimated phases carry errors that are in both the velocity and the regressors; least
    squares then finds a coupling 10x too strong; with the instruments 2 samples back it is the
    right size (within a factor 2: the instruments cost precision, a bias of 10x is gone)."""
    n, gain, tau = 5, 0.4, 0.2
    K, d = _group(n, gain, gain, tau)
    K[n, :n] = 0.0
    rec = _Recorder(2.5)
    simulate_group(K, np.random.default_rng(0).uniform(-np.pi, np.pi, (1, n + 1)),
                   _Freq(np.array([[3.6, 4.0, 4.4, 3.8, 4.2]]), 0.3, 1), 18000, DT, rec,
                   avatar_observes=np.r_[np.ones(n, bool), False], delay_steps=np.full(n, d))
    H = np.asarray(rec.seen)[::5].copy()  # every 0.05 s
    H[..., :n] += np.random.default_rng(5).normal(0.0, 0.2, H[..., :n].shape)  # the humans' estimates
    adj = (K[:n, :n] > 0)[None]
    ols = _finish(fit_delayed_kuramoto(H, adj, 0.05, 8))
    iv = _finish(fit_delayed_kuramoto(H, adj, 0.05, 8, instrument_lag=2))
    shared = _finish(fit_delayed_kuramoto(H, adj, 0.05, 8, instrument_lag=2, shared_gain=True))
    assert ols.human_gain[0] > 3 * gain
    for g in (iv.human_gain[0], iv.avatar_gain[0], shared.human_gain[0]):
        assert gain / 2 < g < 2 * gain
    assert shared.human_gain[0] == shared.avatar_gain[0]
    # (the lag is not reliably found under noise this large, with or without instruments)


def test_the_model_noise_is_capped_by_max_diffusion():
    cap = 1e-4
    ctrl, _, _ = _delayed_weak_ring(T=40.0, params=PlanParams(warmup_s=20.0, plan_every_s=15.0, window_s=30.0,
                                                              horizon_s=10.0, max_diffusion=cap))
    assert ctrl.plans >= 1
    np.testing.assert_allclose(ctrl.model.noise_std, np.sqrt(cap / 0.02))  # the residual is larger


def test_a_group_larger_than_max_humans_is_not_modelled_and_gets_the_naive_avatar():
    n = 6
    K, _ = _group(n, 0.3, 0.3, 0.0)
    p = PlanParams(max_humans=5, warmup_s=1.0, plan_every_s=1.0, window_s=3.0, horizon_s=1.0)
    means = np.random.default_rng(1).uniform(3.5, 4.5, (1, n))
    a = PlanningController(p)
    ra = simulate_group(K, np.zeros((1, n + 1)), _Freq(means, 0.3, 2), 500, DT, a, store=True)
    rb = simulate_group(K, np.zeros((1, n + 1)), _Freq(means, 0.3, 2), 500, DT, NaiveController(), store=True)
    assert a.plans == 0 and a._job is None
    np.testing.assert_array_equal(ra.omega_a, rb.omega_a)
