import math

import numpy as np
import pytest

from chronos_py.clients.synth_model import HumanParams, SyntheticHuman, default_humans, humans_from_profile
from chronos_py.wire import BallSlot, View

DT_NS = 25_000_000


def view(tick, balls, state="trial", trial=0, instruction="move"):
    return View(participant=1, tick=tick, server_time_ns=tick * DT_NS, state=state, trial_index=trial,
                balls=[BallSlot(slot=s, x=x) for s, x in balls], instruction=instruction)


def test_waits_still_then_moves_with_asymmetric_amplitudes():
    h = SyntheticHuman(1, HumanParams(omega_mean=4.0, theta0=0.0, amplitude_pos=3.0, amplitude_neg=2.0),
                       np.random.default_rng(0))
    xs = [h.step(k * DT_NS) for k in range(10)]
    assert np.allclose(xs, 3.0)  # waiting: still at theta0
    xs = []
    for k in range(10, 400):
        h.observe(view(k, []), k * DT_NS)
        xs.append(h.step(k * DT_NS))
    assert max(xs) == pytest.approx(3.0, abs=0.02) and min(xs) == pytest.approx(-2.0, abs=0.02)


def test_rest_instruction_holds_still():
    h = SyntheticHuman(1, HumanParams(), np.random.default_rng(0))
    for k in range(20):
        h.observe(view(k, [(1, 1.0)], instruction="rest"), k * DT_NS)
        assert h.step(k * DT_NS) == 0.0


def test_locks_to_a_seen_ball_after_reaction_delay():
    """A human (omega 4) seeing one ball at omega 4.3 locks to it with a phase lag; a human with
    a reaction delay perceives it later (the delay line)."""
    for delay in (0.0, 0.2):
        p = HumanParams(omega_mean=4.0, coupling=2.0, normalization="degree", theta0=0.0,
                        amplitude_pos=3.0, amplitude_neg=3.0, reaction_delay_s=delay)
        h = SyntheticHuman(1, p, np.random.default_rng(1))
        diffs = []
        for k in range(1600):
            t = k * DT_NS
            theta_b = 4.3 * k * 0.025 + 1.0
            h.observe(view(k, [(1, 3.0 * math.cos(theta_b))]), t)
            h.step(t)
            diffs.append(np.angle(np.exp(1j * (theta_b - h.theta))))
        d = np.array(diffs[-400:])
        assert np.std(d) < 0.1  # locked
        expected = math.asin(0.3 / 2.0) + 4.3 * delay  # static lag + what the delay costs
        assert np.mean(d) == pytest.approx(expected, abs=0.15)


def test_seeded_profiles():
    from chronos_py.profiles import load_profile
    prof = load_profile("synthetic_trio")
    a = humans_from_profile(prof, [1, 2, 3, 4], seed=5)
    b = humans_from_profile(prof, [1, 2, 3, 4], seed=5)
    assert a == b and a[4].omega_mean == a[1].omega_mean  # pid 4 wraps to human 0
    assert a[2].reaction_delay_s == 0.2
    assert default_humans([1, 2], 0) == default_humans([1, 2], 0)


def test_batched_group_equals_individual_humans():
    from chronos_py.clients.synth_model import SynthGroup
    params = {p: HumanParams(omega_mean=3.8 + 0.2 * p, jitter_std=0.3, coupling=1.5, theta0=0.3 * p,
                             reaction_delay_s=0.05 * p, reaction_delay_jitter_s=0.01, motor_noise_std=0.05)
              for p in (1, 2, 3)}
    group = SynthGroup(params, {p: np.random.default_rng([9, p]) for p in params})
    solo = {p: SyntheticHuman(p, params[p], np.random.default_rng([9, p])) for p in params}
    for k in range(300):
        t = k * DT_NS
        trial = 0 if k < 150 else 1
        for p in params:
            v = View(participant=p, tick=k, server_time_ns=t, state="trial", trial_index=trial,
                     balls=[BallSlot(slot=s, x=2.5 * math.cos(0.11 * k + s + p)) for s in (1, 2)])
            group.observe(p, v, t)
            solo[p].observe(v, t)
        xs = group.step(t)
        for p in params:
            assert xs[p] == pytest.approx(solo[p].step(t), abs=1e-12)
