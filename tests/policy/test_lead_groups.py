"""The training groups of the lead and plan trainers (``chronos_py.policy.lead_trainer``: the
planner's groups, and the search space of research/cem_lead.py) and their config."""

import numpy as np
import pytest

from chronos_py.policy.lead_trainer import LeadTrainConfig


def test_trainer_config_errors_name_the_field():
    with pytest.raises(ValueError, match="unknown LeadTrainConfig field"):
        LeadTrainConfig.from_dict({"algorithm": "cem_lead", "generatons": 3})
    with pytest.raises(ValueError, match="coupling"):
        LeadTrainConfig.from_dict({"algorithm": "cem_lead", "coupling": [2.0, 1.0]})
    with pytest.raises(ValueError, match="search must be distinct names"):
        LeadTrainConfig.from_dict({"algorithm": "cem_lead", "search": ["gain", "gian"]})
    with pytest.raises(ValueError, match="observation must be one of"):
        LeadTrainConfig.from_dict({"algorithm": "cem_lead", "observation": "noisy"})
    with pytest.raises(ValueError, match="fixed values must be numbers"):
        LeadTrainConfig.from_dict({"algorithm": "cem_lead", "fixed": {"coupling_scale": "1.0e9"}})
    with pytest.raises(ValueError, match="fixed has unknown"):
        LeadTrainConfig.from_dict({"algorithm": "cem_lead", "fixed": {"kapa": 1.0}})
    with pytest.raises(ValueError, match="motor_noise_std"):
        LeadTrainConfig.from_dict({"algorithm": "cem_lead", "motor_noise_std": [0.1]})


def test_estimated_observation_groups_draw_the_true_groups_first():
    """A "true"-observation config draws exactly the groups the estimated one draws before its
    observation model."""
    from chronos_py.policy.lead_trainer import draw_groups

    g_true = draw_groups(LeadTrainConfig(), 5, 4, np.random.default_rng(3))
    g_est = draw_groups(LeadTrainConfig(observation="estimated"), 5, 4, np.random.default_rng(3))
    assert g_true.amp_pos is None and g_est.amp_pos.shape == (4, 5) and g_est.motor_noise.shape == (4,)
    np.testing.assert_array_equal(g_true.K, g_est.K)
    np.testing.assert_array_equal(g_true.theta0, g_est.theta0)


def test_chronos_train_refuses_the_retired_cem_lead_algorithm(tmp_path):
    from chronos_py.cli.train import load_config

    cfg = tmp_path / "lead.yaml"
    cfg.write_text("algorithm: cem_lead\n")
    with pytest.raises(ValueError, match="research/cem_lead.py"):
        load_config(cfg)


def test_training_groups_share_a_delay_with_individual_spread():
    from chronos_py.policy.lead_trainer import draw_groups

    cfg = LeadTrainConfig(delay_seconds=[0.0, 0.3], delay_spread_s=0.05)
    g = draw_groups(cfg, 7, 50, np.random.default_rng(0))
    spread = g.delay_steps.max(axis=1) - g.delay_steps.min(axis=1)
    assert spread.max() <= 11 and g.delay_steps.max() <= 35 and g.delay_steps.min() >= 0
    assert np.ptp(g.delay_steps.mean(axis=1)) > 15  # the groups' delays cover the range
    indep = draw_groups(LeadTrainConfig(delay_spread_s=None), 7, 50, np.random.default_rng(0))
    assert (indep.delay_steps.max(axis=1) - indep.delay_steps.min(axis=1)).mean() > 15


def test_outlier_groups_replace_one_member_and_keep_the_other_draws():
    from chronos_py.policy.lead_trainer import draw_groups

    plain = draw_groups(LeadTrainConfig(), 7, 200, np.random.default_rng(5))
    out = draw_groups(LeadTrainConfig(outlier_probability=0.5, outlier_offset=[1.0, 3.0]), 7, 200,
                      np.random.default_rng(5))
    np.testing.assert_array_equal(plain.K, out.K)
    np.testing.assert_array_equal(plain.delay_steps, out.delay_steps)
    changed = (plain.means != out.means).sum(axis=1)
    assert set(changed.tolist()) <= {0, 1} and 70 < changed.sum() < 130  # one member in about half
    assert np.all(out.means[plain.means != out.means] >= 0.5)  # a slow person, never a reversed one
    with pytest.raises(ValueError, match="outlier_probability"):
        LeadTrainConfig.from_dict({"algorithm": "cem_lead", "outlier_probability": 1.5})


def test_outlier_groups_can_be_a_tight_cluster_and_one_who_differs():
    from chronos_py.policy.lead_trainer import draw_groups

    cfg = LeadTrainConfig(outlier_probability=1.0, outlier_offset=[2.0, 2.5], outlier_cluster_spread=[0.1, 0.2],
                          omega_spread=[2.0, 3.0])
    g = draw_groups(cfg, 7, 50, np.random.default_rng(8))
    srt = np.sort(g.means, axis=1)
    gaps = np.diff(srt, axis=1)
    cluster_width = np.where(gaps[:, 0] > gaps[:, -1], srt[:, -1] - srt[:, 1], srt[:, -2] - srt[:, 0])
    assert np.all(cluster_width <= 0.4 + 1e-9)  # six within 2 x 0.2 rad/s
    assert np.all(np.maximum(gaps[:, 0], gaps[:, -1]) >= 2.0 - 0.2 - 1e-9)  # and one 2-2.5 from the centre
