"""Batching machinery of the studies: one batch equals separate runs; common random numbers."""

import json

import numpy as np
import pytest

from chronos_py.core.avatars import CAController, FixedFrequencyController, NaiveController, mlp_q_function
from chronos_py.core.simulation import simulate_group
from chronos_py.profiles import load_profile
from chronos_py.studies.common import (Avatar, MultiController, RowFixedController, SharedNoiseFrequencies,
                                       pct, reference_avatar)
from chronos_py.studies.runner import best_fixed, ca_conditions, fixed_condition, run_group


def _q(seed=0):
    rng = np.random.default_rng(seed)
    return mlp_q_function([(rng.normal(size=(16, 3)), rng.normal(size=16)),
                           (rng.normal(size=(11, 16)), rng.normal(size=11))])


def test_shared_noise_is_common_across_rows_of_a_rep():
    mean = np.zeros((6, 3))
    rep = np.array([0, 1, 2, 0, 1, 2])
    src = SharedNoiseFrequencies(mean, 0.5, rep, 3, np.random.default_rng(1))
    w = src(0)
    np.testing.assert_array_equal(w[:3], w[3:])
    again = SharedNoiseFrequencies(mean[:3], 0.5, rep[:3], 3, np.random.default_rng(1))
    np.testing.assert_array_equal(again(0), w[:3])
    assert np.std(w) > 0.1


def test_multicontroller_batch_equals_separate_runs():
    prof = load_profile("alderisio2017_group1")
    K = prof.coupling_matrix(avatar=True)
    obs = np.r_[np.ones(7, bool), False]
    means = np.tile(prof.frequencies.means, (5, 1))
    th0 = prof.initial_theta(np.random.default_rng(0), 5, avatar=True)
    multi = MultiController([(CAController(_q()), 2), (NaiveController(), 1), (RowFixedController([3.5, 4.5]), 2)])
    both = simulate_group(K, th0, SharedNoiseFrequencies(means, 0.0, np.zeros(5, int), 1,
                                                         np.random.default_rng(0)), 400, 0.01, multi,
                          avatar_observes=obs)
    parts = [(CAController(_q()), slice(0, 2)), (NaiveController(), slice(2, 3)),
             (FixedFrequencyController(3.5), slice(3, 4)), (FixedFrequencyController(4.5), slice(4, 5))]
    for ctrl, sl in parts:
        one = simulate_group(K, th0[sl], lambda k, sl=sl: means[sl], 400, 0.01, ctrl, avatar_observes=obs)
        np.testing.assert_allclose(both.mean_r_net[sl], one.mean_r_net, atol=1e-12)


def test_run_group_shapes_best_fixed_and_a_good_pacer_helps():
    prof = load_profile("alderisio2017_group2")
    ca = Avatar("ca", lambda: CAController(_q()))
    run = run_group(prof, ca_conditions([ca]) + [fixed_condition([0.0, 3.25, 9.0])], reps=3, T=20.0,
                    seed=5, store_every=10, window_s=2.0, progress=False)
    fx = run.conditions["fixed"]
    assert fx.r_net.shape == (3, 3) and run.baseline.r_net.shape == (1, 3)
    assert run.conditions["ca"].rho_net.shape == (1, 3)
    assert fx.theta.shape == (201, 3, 3, 8)
    i, w = best_fixed(fx)
    assert w == 3.25  # the group's mean frequency is about 3.25 rad/s: the best of the three
    assert fx.r_net[i].mean() > run.baseline.r_net.mean()  # a pacer at the group mean helps
    assert pct(2.0, 1.0) == 100.0


def test_reference_weights_loader(tmp_path):
    rng = np.random.default_rng(0)
    d = {}
    for k, (o, i) in enumerate([(8, 3), (4, 8), (11, 4)], start=1):
        d[f"l{k}.weight"] = rng.normal(size=(o, i)).tolist()
        d[f"l{k}.bias"] = rng.normal(size=o).tolist()
    f = tmp_path / "w.json"
    f.write_text(json.dumps(d))
    av = reference_avatar(f)
    c = av.make()
    c.reset(2)
    w = c.step(np.zeros((2, 4)), np.r_[np.ones(3, bool), False], 0.01)
    assert w.shape == (2,)
    del d["l3.bias"]
    f.write_text(json.dumps(d))
    with pytest.raises(ValueError, match="l1..l3"):
        reference_avatar(f)


def test_all_delays_in_one_batch_equal_separate_runs():
    from chronos_py.studies.runner import run_group_delays

    prof = load_profile("calabrese2022")
    mk = lambda: ca_conditions([Avatar("ca", lambda: CAController(_q(1)))]) + [fixed_condition([3.0, 6.0])]  # noqa: E731
    runs = run_group_delays(prof, mk(), 2, 3.0, 9, [0.0, 0.05, 0.2], progress=False)
    for tau in (0.0, 0.05, 0.2):
        one = run_group(prof, mk(), 2, 3.0, 9, delay_s=tau, progress=False)
        np.testing.assert_allclose(runs[tau].baseline.r_net, one.baseline.r_net, atol=1e-6)
        for lab in ("ca", "fixed"):
            np.testing.assert_allclose(runs[tau].conditions[lab].r_net, one.conditions[lab].r_net, atol=1e-6)
    assert not np.allclose(runs[0.0].baseline.r_net, runs[0.2].baseline.r_net)


def test_estimated_observation_changes_what_avatars_see_not_the_fixed_sweep():
    """--observation estimated: the naive and CA avatars see Algorithm 1's estimates (their result
    changes), two identical avatars see the same noise (common random numbers), and the fixed
    frequencies, which observe nothing, are unchanged."""
    from chronos_py.studies.common import naive_avatar
    from chronos_py.studies.runner import EstimatedObservationSpec, run_group_delays

    prof = load_profile("alderisio2017_group1")

    def mk():
        return (ca_conditions([naive_avatar(), Avatar("naive2", naive_avatar().make, kind="naive")])
                + [fixed_condition([4.0])])

    true = run_group_delays(prof, mk(), 2, 4.0, 9, [0.2], progress=False)
    est = run_group_delays(prof, mk(), 2, 4.0, 9, [0.2], progress=False,
                           observation=EstimatedObservationSpec.from_profile("synthetic_delayed"))
    t, e = true[0.2].conditions, est[0.2].conditions
    np.testing.assert_array_equal(t["fixed"].r_net, e["fixed"].r_net)
    assert not np.allclose(t["naive"].r_net, e["naive"].r_net)
    np.testing.assert_array_equal(e["naive"].r_net, e["naive2"].r_net)
