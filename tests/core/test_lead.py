"""The delay-compensating avatar (core.lead): naive limit, lead locking, lag estimate, lead."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from chronos_py.core import graphs
from chronos_py.core.angles import wrap
from chronos_py.core.avatars import NaiveController
from chronos_py.core.lead import LeadParams, LeadSeekingController
from chronos_py.core.simulation import simulate_group

NAIVE_LIKE = dict(gain=0.0, dither=0.0, lead0=0.0)


# gain and dither off, or the synchrony gate closed (r_bar always above sync_low + sync_width,
# g = 0) whatever the gain, lead and dither: both are the naive avatar, bit for bit
NAIVE_LIMITS = {"no tracking": LeadParams(**NAIVE_LIKE),
                "closed gate": LeadParams(gain=8.0, dither=0.3, lead0=1.0, sync_gate=1.0, sync_low=-0.5,
                                          sync_width=0.1)}


@pytest.mark.parametrize("limit", list(NAIVE_LIMITS))
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 6))
def test_naive_limits_are_the_naive_avatar(limit, seed, n):
    rng = np.random.default_rng(seed)
    lead = LeadSeekingController(NAIVE_LIMITS[limit])
    naive = NaiveController()
    lead.reset(3)
    naive.reset(3)
    theta = rng.uniform(-np.pi, np.pi, (3, n + 1))
    observed = np.r_[np.ones(n, bool), False]
    for _ in range(50):
        theta = wrap(theta + 0.01 * rng.uniform(2, 6, theta.shape))
        np.testing.assert_array_equal(lead.step(theta, observed, 0.01), naive.step(theta, observed, 0.01))
    assert lead.gate.tolist() == [0.0 if limit == "closed gate" else 1.0] * 3


@pytest.mark.parametrize("delta", [0.0, 0.5, 1.2])
def test_locks_at_the_requested_lead_on_a_free_oscillator(delta):
    """One uncoupled human at 4 rad/s: the avatar settles delta ahead of it (arg q_a -> delta)."""
    ctrl = LeadSeekingController(LeadParams(gain=3.0, dither=0.0, lead0=delta))
    ctrl.reset(1)
    th_h, th_a, dt = 0.0, 2.0, 0.01
    for _ in range(3000):
        w = ctrl.step(np.array([[th_h, th_a]]), np.array([True, False]), dt)[0]
        th_h = float(wrap(th_h + 4.0 * dt))
        th_a = float(wrap(th_a + w * dt))
    assert abs(float(wrap(th_a - th_h - delta))) < 0.05


@pytest.mark.parametrize("tau_s", [0.0, 0.1, 0.25])
def test_lag_estimate_recovers_the_humans_reaction_delay(tau_s):
    """Open loop: humans whose velocity follows the avatar's relative phase tau_s late (plus
    noise) - the demodulated response gives L = tau_s and G = their response gain."""
    rng = np.random.default_rng(1)
    p = LeadParams(gain=4.0, dither=0.2, dither_period_s=2.0, response_time_s=20.0, kappa=0.0)
    ctrl = LeadSeekingController(p)
    ctrl.reset(1)
    dt, n, G = 0.01, 4, 0.5
    lag = int(round(tau_s / dt))
    hum = np.zeros(n)
    th_a = 0.0
    xs = [0.0] * (lag + 1)
    for k in range(6000):
        x = float(wrap(th_a - np.angle(np.exp(1j * hum).mean())))
        xs.append(x)
        omega = ctrl.step(np.r_[hum, th_a][None], np.r_[np.ones(n, bool), False], dt)[0]
        th_a = float(wrap(th_a + omega * dt))
        # each human: 4 rad/s + G * (avatar's relative phase tau_s ago) + white velocity noise
        hum = wrap(hum + dt * (4.0 + G * xs[-1 - lag] + 0.3 * rng.standard_normal(n)))
    assert ctrl.lag_s[0] == pytest.approx(tau_s, abs=0.03)
    assert ctrl.response_gain[0] == pytest.approx(G, rel=0.25)


@pytest.mark.slow  # 150 s of simulated group; the estimator's own tests above stay fast
def test_seeks_a_lead_when_the_humans_react_late():
    """Five weakly coupled humans who see everything 0.3 s late: the lead grows from 0 and the
    group ends more coherent than with the naive avatar (same noise)."""
    n, dt, steps = 5, 0.01, 15_000
    K = 0.25 * graphs.with_avatar(graphs.ring(n))
    means = np.array([4.2, 4.4, 4.6, 4.3, 3.3])

    def run(ctrl, seed=3):
        rng = np.random.default_rng(seed)
        freq = lambda k: means[None] + 0.3 * rng.standard_normal((4, n))  # noqa: E731
        res = simulate_group(K, np.full((4, n + 1), np.pi / 2), freq, steps, dt, ctrl,
                             delay_steps=np.full(n, 30))
        return res.mean_r_net.mean()

    seeker = LeadSeekingController(LeadParams(lead0=0.0, kappa=1.0, coupling_scale=1.0))
    r_seek = run(seeker)
    r_naive = run(NaiveController())
    assert 0.15 < seeker.lag_s.mean() < 0.6  # the estimate is noisy in a group of five
    assert seeker.lead.mean() > 0.6  # ~ omega * L
    assert r_seek > r_naive + 0.02


def test_per_row_parameters():
    p = LeadParams(gain=np.array([0.0, 2.0]), dither=0.0, lead0=np.array([0.0, 5.0]))
    ctrl = LeadSeekingController(p)
    assert ctrl.lead.tolist() == [0.0, p.lead_max]  # lead0 clipped to lead_max


@settings(max_examples=30, deadline=None)
@given(st.fixed_dictionaries({"gain": st.floats(0, 20), "dither": st.floats(0, 1),
                              "dither_period_s": st.floats(0.1, 20), "kappa": st.floats(0, 3),
                              "coupling_scale": st.floats(0.01, 100), "lead0": st.floats(0, 1.6)}))
def test_params_round_trip(d):
    p = LeadParams(**d).validate()
    assert LeadParams.from_dict(p.to_dict()) == p


@pytest.mark.parametrize("bad", [{"gain": -1.0}, {"dither_period_s": 0.0}, {"dither": float("nan")},
                                 {"lead_min": 1.0, "lead_max": 0.0}])
def test_invalid_params_are_rejected(bad):
    with pytest.raises(ValueError):
        LeadParams(**bad).validate()
    with pytest.raises(ValueError, match="unknown"):
        LeadParams.from_dict({"gian": 1.0})


def test_continue_from_carries_the_estimate_across_resets():
    rng = np.random.default_rng(0)
    a = LeadSeekingController(LeadParams(warmup_s=0.5, response_time_s=2.0))
    a.reset(1)
    theta = rng.uniform(-np.pi, np.pi, (1, 4))
    for _ in range(300):
        theta = wrap(theta + 0.01 * np.array([[4.0, 4.2, 3.9, 4.1]]))
        a.step(theta, np.array([True, True, True, False]), 0.01)
    b = LeadSeekingController(LeadParams(warmup_s=0.5, response_time_s=2.0))
    b.continue_from(a)
    b.reset(1)  # what the server's avatar host does with a new controller
    assert b.t == pytest.approx(a.t) and b.lead.tolist() == a.lead.tolist()
    assert b._X.tolist() == a._X.tolist() and b._X is not a._X


def _open_loop(params, phase_noise, seed=2, steps=8000, trace_after_s=30.0):
    """Humans respond to the avatar's relative phase with gain 0.25, 0.2 s late; the avatar sees
    their phases with white noise ``phase_noise`` (rad) added. Returns the controller and its lag
    estimate (s) at every step from ``trace_after_s`` on."""
    rng = np.random.default_rng(seed)
    ctrl = LeadSeekingController(params)
    ctrl.reset(1)
    dt, n, G, lag = 0.01, 5, 0.25, 20
    hum, th_a, xs, trace = np.zeros(n), 0.0, [0.0] * (lag + 1), []
    for k in range(steps):
        seen = wrap(hum + phase_noise * rng.standard_normal(n))
        xs.append(float(wrap(th_a - np.angle(np.exp(1j * hum).mean()))))
        omega = ctrl.step(np.r_[seen, th_a][None], np.r_[np.ones(n, bool), False], dt)[0]
        th_a = float(wrap(th_a + omega * dt))
        hum = wrap(hum + dt * (4.0 + G * xs[-1 - lag] + 0.3 * rng.standard_normal(n)))
        if k * dt >= trace_after_s:
            trace.append(float(ctrl.lag_s[0]))
    return ctrl, np.array(trace)


def _open_loop_gain(params, phase_noise):
    """(G, L) the avatar estimates in :func:`_open_loop`."""
    ctrl, _ = _open_loop(params, phase_noise)
    return float(ctrl.response_gain[0]), float(ctrl.lag_s[0])


@pytest.mark.slow  # two simulated 80 s closed loops; ./run.sh test-all
def test_noise_floor_keeps_the_response_gain_honest_under_observation_noise():
    """With an adaptive dither, observation noise inflates G (and so shrinks the dither and the
    signal); the noise floor keeps G near the truth and the lag estimate less wrong."""
    base = dict(gain=4.0, dither=0.15, dither_response=0.02, dither_period_s=1.5,
                response_time_s=20.0, kappa=0.0)
    g_plain, lag_plain = _open_loop_gain(LeadParams(**base), phase_noise=0.1)
    g_floor, lag_floor = _open_loop_gain(LeadParams(**base, min_snr=2.0, dither_min=0.15), phase_noise=0.1)
    assert g_plain > 1.3 * 0.25
    assert g_floor == pytest.approx(0.25, rel=0.25)
    assert lag_plain < 0.05 < lag_floor  # true lag 0.2 s: still short with the floor, not lost


def _lag_trace(params, phase_noise):
    """The lag estimate of :func:`_open_loop` (true lag 0.2 s) at every step after 30 s."""
    return _open_loop(params, phase_noise, seed=4, steps=9000)[1]


@pytest.mark.slow  # four simulated 90 s closed loops; ./run.sh test-all
def test_hold_implausible_keeps_the_lag_when_noise_gives_no_lag():
    """Under observation noise the demodulated response phase sometimes lands where no lag can put
    it. Read as L = 0 (the first policies' law) the estimate keeps dropping to 0 and pulls the lead
    down with it; held, it never does. With little noise both read the same lag."""
    base = dict(gain=4.0, dither=0.15, dither_response=0.02, dither_period_s=1.5,
                response_time_s=10.0, kappa=0.0, min_snr=1.0, dither_min=0.15)
    zero = _lag_trace(LeadParams(**base), phase_noise=0.2)
    hold = _lag_trace(LeadParams(**base, hold_implausible=1.0), phase_noise=0.2)
    assert (zero == 0).mean() > 0.1 and (hold == 0).mean() == 0.0
    assert 0.15 < np.median(hold) < 0.4  # true loop lag 0.2 s (noise biases it up)
    quiet_zero = _lag_trace(LeadParams(**base), phase_noise=0.1)
    quiet_hold = _lag_trace(LeadParams(**base, hold_implausible=1.0), phase_noise=0.1)
    assert abs(np.median(quiet_zero) - np.median(quiet_hold)) < 0.01
    assert np.median(quiet_hold) == pytest.approx(0.2, abs=0.06)


def test_an_open_synchrony_gate_is_the_ungated_law():
    """g = 1 (r_bar always below sync_low): the same frequencies and lead as without the gate."""
    rng = np.random.default_rng(4)
    base = dict(gain=5.0, dither=0.2, dither_period_s=1.0, response_time_s=2.0, warmup_s=0.5)
    gated = LeadSeekingController(LeadParams(**base, sync_gate=1.0, sync_low=1.5))
    plain = LeadSeekingController(LeadParams(**base))
    gated.reset(2)
    plain.reset(2)
    theta = rng.uniform(-np.pi, np.pi, (2, 5))
    obs = np.r_[np.ones(4, bool), False]
    for _ in range(400):
        theta = wrap(theta + 0.01 * rng.uniform(3, 5, theta.shape))
        np.testing.assert_array_equal(gated.step(theta, obs, 0.01), plain.step(theta, obs, 0.01))
    np.testing.assert_array_equal(gated.lead, plain.lead)
    assert gated.gate.tolist() == [1.0, 1.0]


def test_the_gate_follows_the_averaged_order_parameter():
    """r_bar is the observed humans' |mean e^{i theta}| averaged over sync_time_s; g is linear
    between sync_low (1) and sync_low + sync_width (0)."""
    p = LeadParams(sync_gate=1.0, sync_low=0.4, sync_width=0.4, sync_time_s=0.5)
    c = LeadSeekingController(p)
    c.reset(2)
    # row 0: three humans in phase (r = 1); row 1: spread over 2 pi / 3 (r = 0); the avatar unobserved
    theta = np.array([[0.3, 0.3, 0.3, 2.0], [0.0, 2 * np.pi / 3, -2 * np.pi / 3, 2.0]])
    obs = np.array([True, True, True, False])
    for _ in range(300):
        theta = wrap(theta + 0.04)
        c.step(theta, obs, 0.01)
    np.testing.assert_allclose(c.sync, [1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(c.gate, [0.0, 1.0])
    # half-synchronized: r = |1 + 1 + e^{i pi}| / 3 = 1/3 -> r_bar relaxes there with time constant 0.5 s
    theta = np.array([[0.0, 0.0, np.pi, 2.0]] * 2)
    for _ in range(50):  # 0.5 s: one time constant
        theta = wrap(theta + 0.04)
        c.step(theta, obs, 0.01)
    want0 = 1 / 3 + (1 - 1 / 3) * (1 - 0.01 / 0.5) ** 50
    assert c.sync[0] == pytest.approx(want0, abs=1e-9)
    assert c.gate[0] == pytest.approx(np.clip((0.8 - want0) / 0.4, 0, 1), abs=1e-9)
