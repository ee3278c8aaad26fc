"""research/constant_regimes.py: every constant regime of the lead DQN against a naive twin, on a
tiny budget (run from the repository root: python -m pytest research/tests -q)."""

import numpy as np
import torch
from constant_regimes import BlockNoise, RowRegimes, markdown, regime_table

from chronos_py.policy.lead_dqn import LEADS, N_ACTIONS


def test_row_regimes_are_the_one_hot_of_each_rows_regime():
    q = RowRegimes(torch.tensor([1, 3, 6]))(torch.zeros(3, 18))
    assert q.shape == (3, N_ACTIONS)
    assert q.argmax(dim=1).tolist() == [1, 3, 6] and float(q.sum()) == 3.0


def test_block_noise_repeats_one_draw_per_block():
    z = BlockNoise(3, np.random.default_rng(4)).standard_normal((6, 5))
    assert np.array_equal(z[:2], z[2:4]) and np.array_equal(z[:2], z[4:])
    assert not np.array_equal(z[0], z[1])


def test_table_is_seeded_and_every_lead_changes_the_run():
    a = regime_table(seconds=3.0, reps=2, delays=[0.0, 0.2], seed=3)
    b = regime_table(seconds=3.0, reps=2, delays=[0.0, 0.2], seed=3)
    assert a == b
    assert [(r["group"], r["delay_s"]) for r in a][:2] == [("alderisio_g1", 0.0), ("alderisio_g1", 0.2)]
    assert len(a) == 6 and all(len(r["d"]) == len(LEADS) for r in a)
    assert all(np.isfinite(r["d"]).all() and 0 < r["naive"] <= 1 for r in a)
    # a lead is not the naive avatar: at least one regime differs from its twin in every cell
    assert all(max(abs(x) for x in r["d"]) > 1e-6 for r in a)
    text = markdown(a)
    assert text.count("\n") == 1 + len(a) and "lead 1.5" in text


def test_family_table_draws_the_family_and_is_seeded():
    from constant_regimes import family_table
    a = family_table("far_outlier", groups=3, seconds=2.0, delays=[0.2], seed=5)
    assert a == family_table("far_outlier", groups=3, seconds=2.0, delays=[0.2], seed=5)
    (row,) = a
    assert np.asarray(row["d"]).shape == (len(LEADS), 3) and 0.0 <= row["share"] <= 1.0
    assert np.isclose(row["mean_best"], np.max(row["d"], axis=0).mean())
