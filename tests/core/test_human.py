import numpy as np
import pytest

from chronos_py.core import graphs, human, kuramoto, simulation


def test_delay_line_reads_past_samples():
    line = human.DelayLine(2, capacity=5)
    for k in range(8):
        line.push(np.array([k, 10 * k]))
    assert line.read(0).tolist() == [7, 70]
    assert line.read(np.array([2, 4])).tolist() == [5, 30]
    assert line.read(99).tolist() == [3, 30]  # clipped to the oldest stored


def test_delay_schedule_jitter_is_seeded_and_bounded():
    p = human.ReactionDelayParams(mean_s=0.2, jitter_s=0.05, max_s=0.3)
    a = human.delay_schedule(p, 3, 4, 0.01, np.random.default_rng(1))
    b = human.delay_schedule(p, 3, 4, 0.01, np.random.default_rng(1))
    da, db = np.array([a(k) for k in range(500)]), np.array([b(k) for k in range(500)])
    assert np.array_equal(da, db)
    assert da.min() >= 0 and da.max() <= 30 and abs(da.mean() - 20) < 1
    with pytest.raises(ValueError):
        human.delay_schedule(human.ReactionDelayParams(mean_s=-0.1), 1, 2, 0.01)


def test_limited_attention_masks_only_existing_edges():
    A = graphs.complete(5)
    att = human.LimitedAttention(n_attended=2, switch_every_steps=10, batch=3,
                                 rng=np.random.default_rng(0))
    m0 = att(0, A)
    assert m0.shape == (3, 5, 5)
    assert np.all(m0.sum(axis=-1) == 2) and np.all(m0 <= A)
    assert np.array_equal(att(5, A), m0)  # held between switches
    ring = graphs.ring(5)
    att2 = human.LimitedAttention(n_attended=4, switch_every_steps=1, batch=1)
    assert np.array_equal(att2(0, ring)[0], ring)  # fewer neighbours than slots: all attended


def test_jittered_delays_in_simulation_reduce_sync():
    K = kuramoto.coupling_matrix(graphs.ring(5), 1.25, "none")
    om = np.array([[3.8, 4.0, 4.2, 3.9, 4.1]])
    f = lambda k: om  # noqa: E731
    th0 = np.full((1, 5), np.pi / 2)
    base = simulation.simulate_group(K, th0, f, 3000, 0.01)
    sched = human.delay_schedule(human.ReactionDelayParams(0.4, 0.05), 1, 5, 0.01)
    late = simulation.simulate_group(K, th0, f, 3000, 0.01, delay_steps=sched)
    assert late.mean_r_net[0] < base.mean_r_net[0]
