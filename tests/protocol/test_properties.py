"""Hypothesis properties of the schedule and the Solo frequency estimate."""

import numpy as np
from hypothesis import given, settings, strategies as st

from chronos_py.core.angles import wrap
from chronos_py.protocol.schedule import make_schedule
from chronos_py.protocol.solo import choose_replaced, mean_frequency
from chronos_py.protocol.spec import load_protocol

FIVE = load_protocol("five_conditions.yaml")


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32))
def test_any_seed_gives_the_right_counts_and_solo_first(seed):
    s = make_schedule(FIVE, seed)
    assert [t.condition for t in s.trials[:5]] == ["Solo"] * 5
    assert s.counts() == {"Solo": 5, "P": 5, "CA": 5, "NA": 5, "CA-RC": 5, "CA-RF": 5}
    assert [t.index for t in s.trials] == list(range(30))
    assert make_schedule(FIVE, seed) == s
    for c in ("P", "CA"):  # repetitions numbered 0..4 within the block
        assert sorted(t.repetition for t in s.trials if t.condition == c) == list(range(5))


@settings(max_examples=100, deadline=None)
@given(st.floats(-60, 60), st.floats(-np.pi, np.pi), st.integers(10, 400))
def test_mean_frequency_is_exact_on_a_linear_phase(omega, phi, n):
    t_ns = np.arange(n, dtype=np.int64) * 25_000_000 + 7
    theta = wrap(omega * (t_ns - t_ns[0]) / 1e9 + phi)
    assert abs(mean_frequency(theta, t_ns)[0] - omega) < 1e-6 * max(1, abs(omega))


@given(st.dictionaries(st.integers(1, 50), st.floats(0.5, 10), min_size=1, max_size=10))
def test_choice_is_closest_and_farthest(freqs):
    mean = np.mean(list(freqs.values()))
    c, m = choose_replaced(freqs, "closest")
    f, _ = choose_replaced(freqs, "farthest")
    assert abs(m - mean) < 1e-9
    d = {p: abs(w - mean) for p, w in freqs.items()}
    assert d[c] == min(d.values()) and d[f] == max(d.values())
