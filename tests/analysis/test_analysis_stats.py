"""Statistics against known cases and scipy."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy import stats

from chronos_py.analysis.stats import (bonferroni, one_way_anova, wilcoxon_signed_rank,
                                       z_test_answers)


def test_wilcoxon_five_positive_gives_one_over_32():
    r = wilcoxon_signed_rank([0.61, 0.72, 0.55, 0.80, 0.66], [0.50, 0.52, 0.51, 0.60, 0.49])
    assert r.pvalue == pytest.approx(0.03125, abs=1e-12)
    assert r.statistic == 15.0 and r.n == 5 and r.method == "exact"


def test_wilcoxon_all_negative_one_sided_greater_is_one():
    r = wilcoxon_signed_rank([-1, -2, -3, -4, -5])
    assert r.pvalue == pytest.approx(1.0)
    assert wilcoxon_signed_rank([-1, -2, -3, -4, -5], alternative="less").pvalue == pytest.approx(1 / 32)


def test_wilcoxon_zeros_dropped_and_no_data():
    r = wilcoxon_signed_rank([0.0, 0.0, 1.0, 2.0])
    assert r.n == 2 and r.n_zero == 2 and r.pvalue == pytest.approx(0.25)
    assert wilcoxon_signed_rank([0.0, 0.0]).pvalue == 1.0


def test_wilcoxon_bad_input():
    with pytest.raises(ValueError, match="length"):
        wilcoxon_signed_rank([1, 2], [1])
    with pytest.raises(ValueError, match="non-finite"):
        wilcoxon_signed_rank([1, np.nan])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(-6, 6).filter(lambda v: v != 0), min_size=1, max_size=12),
       st.sampled_from(["greater", "less", "two-sided"]))
def test_wilcoxon_exact_matches_scipy_without_ties(vals, alt):
    # distinct magnitudes -> no ties -> scipy's exact distribution applies
    d = np.array([v * (1 + 0.01 * k) for k, v in enumerate(vals)])
    ours = wilcoxon_signed_rank(d, alternative=alt).pvalue
    ref = stats.wilcoxon(d, alternative=alt, method="exact").pvalue
    assert ours == pytest.approx(ref, rel=1e-9, abs=1e-12)


def test_wilcoxon_ties_exact_by_enumeration():
    d = np.array([1.0, 1.0, 2.0, -1.0])  # |d| ranks: 2, 2, 4, 2 (midranks)
    from itertools import product
    ranks = np.array([2.0, 2.0, 4.0, 2.0])
    w_obs = 2 + 2 + 4
    ws = [sum(r for r, s in zip(ranks, signs) if s) for signs in product([0, 1], repeat=4)]
    expected = np.mean([w >= w_obs for w in ws])
    assert wilcoxon_signed_rank(d).pvalue == pytest.approx(expected)


def test_z_test_known_case():
    # 11 of 25 correct at chance 0.2: z = (11 - 5) / sqrt(25 * 0.16) = 3
    r = z_test_answers([True] * 11 + [False] * 14, 0.2)
    assert r.z == pytest.approx(3.0)
    assert r.pvalue == pytest.approx(stats.norm.sf(3.0))
    assert r.pvalue_two_sided == pytest.approx(2 * stats.norm.sf(3.0))
    assert r.proportion == pytest.approx(0.44)


def test_z_test_mixed_chance_levels():
    correct = [True, False, True, False]
    chance = [0.25, 0.25, 0.5, 0.5]
    r = z_test_answers(correct, chance)
    assert r.z == pytest.approx((2 - 1.5) / np.sqrt(2 * 0.1875 + 2 * 0.25))
    with pytest.raises(ValueError, match="chance"):
        z_test_answers([True], [1.0])


def test_anova_matches_scipy_and_bonferroni():
    a, b = [0.5, 0.6, 0.55, 0.7, 0.65], [0.8, 0.85, 0.9, 0.75, 0.82, 0.88]
    r = one_way_anova(a, b, m_tests=5)
    ref = stats.f_oneway(a, b)
    assert r.f == pytest.approx(ref.statistic)
    assert r.pvalue == pytest.approx(ref.pvalue)
    assert r.pvalue_bonferroni == pytest.approx(min(1.0, 5 * ref.pvalue))
    assert bonferroni([0.01, 0.3]) == [0.02, 0.6]
    with pytest.raises(ValueError):
        one_way_anova([1.0])
