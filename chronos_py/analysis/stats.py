"""Statistics of a session: exact Wilcoxon signed-rank tests, z-tests of questionnaire answers,
one-way ANOVA with Bonferroni correction.

Pure numpy (scipy.special only for the F distribution). Every test returns a small frozen
dataclass with the statistic, the p-value and what it was computed from, so the report and the JSON
carry the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Literal, Sequence

import numpy as np

Alternative = Literal["greater", "less", "two-sided"]

#: The exact distribution is enumerated (2^n sign patterns) up to this many non-zero differences;
#: above it the normal approximation with tie correction is used (and said so in ``method``).
EXACT_MAX_N = 20


def _midranks(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n of ``x`` with ties given their mean rank."""
    order = np.argsort(x, kind="mergesort")
    ranks = np.empty(len(x), dtype=float)
    xs = x[order]
    i = 0
    while i < len(xs):
        j = i
        while j + 1 < len(xs) and xs[j + 1] == xs[i]:
            j += 1
        ranks[order[i:j + 1]] = 0.5 * (i + j) + 1.0
        i = j + 1
    return ranks


@dataclass(frozen=True)
class WilcoxonResult:
    """One-sample / paired Wilcoxon signed-rank test of the differences d = x - y.

    ``statistic`` is W+ (the sum of the ranks of the positive differences). ``n`` counts the
    non-zero differences used (zeros are dropped, Wilcoxon's convention; ``n_zero`` says how many).
    """

    statistic: float
    pvalue: float
    n: int
    n_zero: int
    alternative: str
    method: str  # "exact" or "normal"
    median_difference: float

    def to_dict(self) -> dict:
        return asdict(self)


def wilcoxon_signed_rank(x: Sequence[float], y: Sequence[float] | None = None,
                         alternative: Alternative = "greater") -> WilcoxonResult:
    """Wilcoxon signed-rank test of ``x - y`` (or ``x`` alone) against a zero median.

    ``alternative="greater"``: H1 says x tends to exceed y. The p-value is exact (enumeration of
    all 2^n sign assignments of the mid-ranks, so ties are handled exactly) for n <= EXACT_MAX_N
    non-zero differences: with n = 5 all positive it is 1/32 = 0.03125, the smallest one-sided
    p-value five paired trials can give, the value the paper reports. With no non-zero difference,
    p = 1.
    """
    d = np.asarray(x, dtype=float)
    if y is not None:
        yy = np.asarray(y, dtype=float)
        if yy.shape != d.shape:
            raise ValueError(f"paired samples differ in length: {d.shape[0]} vs {yy.shape[0]}")
        d = d - yy
    if d.ndim != 1:
        raise ValueError("wilcoxon_signed_rank needs 1-D samples")
    if not np.all(np.isfinite(d)):
        raise ValueError("wilcoxon_signed_rank: non-finite differences")
    med = float(np.median(d)) if d.size else float("nan")
    nz = d[d != 0]
    n, n_zero = int(nz.size), int(d.size - nz.size)
    if n == 0:
        return WilcoxonResult(0.0, 1.0, 0, n_zero, alternative, "exact", med)
    ranks = _midranks(np.abs(nz))
    w_plus = float(ranks[nz > 0].sum())
    total = float(ranks.sum())
    if n <= EXACT_MAX_N:
        # Distribution of W+ under H0: every rank's sign is + or - with probability 1/2.
        # Work in half-ranks (integers) so ties stay exact.
        r2 = np.rint(2 * ranks).astype(np.int64)
        dist = np.zeros(int(r2.sum()) + 1)
        dist[0] = 1.0
        for r in r2:
            shifted = np.zeros_like(dist)
            shifted[r:] = dist[:len(dist) - r]
            dist = 0.5 * (dist + shifted)
        w2 = int(round(2 * w_plus))
        p_ge = float(dist[w2:].sum())
        p_le = float(dist[:w2 + 1].sum())
        method = "exact"
    else:
        mean = total / 2.0
        _, counts = np.unique(np.abs(nz), return_counts=True)
        var = n * (n + 1) * (2 * n + 1) / 24.0 - float((counts ** 3 - counts).sum()) / 48.0
        sd = math.sqrt(var) if var > 0 else float("inf")
        p_ge = _norm_sf((w_plus - mean - 0.5) / sd)
        p_le = _norm_cdf((w_plus - mean + 0.5) / sd)
        method = "normal"
    if alternative == "greater":
        p = p_ge
    elif alternative == "less":
        p = p_le
    elif alternative == "two-sided":
        p = min(1.0, 2.0 * min(p_ge, p_le))
    else:
        raise ValueError(f"unknown alternative {alternative!r} (greater, less, two-sided)")
    return WilcoxonResult(w_plus, min(1.0, p), n, n_zero, alternative, method, med)


def _norm_sf(z: float) -> float:
    return 0.5 * math.erfc(z / math.sqrt(2.0))


def _norm_cdf(z: float) -> float:
    return 0.5 * math.erfc(-z / math.sqrt(2.0))


@dataclass(frozen=True)
class ZTestResult:
    """z-test of a count of correct answers against chance.

    With answers k = 1..n each correct with probability ``p0_k`` under random guessing (the
    recorded chance level 1 / options shown), X = number correct has mean sum p0_k and variance
    sum p0_k (1 - p0_k); z = (X - mean) / sd. ``pvalue`` is for the chosen alternative (default
    "greater": identified more often than chance); ``pvalue_two_sided`` is given too.
    """

    n: int
    correct: int
    proportion: float
    chance: float  # mean chance level over the answers
    z: float
    pvalue: float
    pvalue_two_sided: float
    alternative: str

    def to_dict(self) -> dict:
        return asdict(self)


def z_test_answers(correct: Sequence[bool], chance: Sequence[float] | float,
                   alternative: Alternative = "greater") -> ZTestResult:
    """z-test of questionnaire answers (``correct`` per answer) against per-answer chance levels."""
    c = np.asarray(correct, dtype=bool)
    n = int(c.size)
    p0 = np.broadcast_to(np.asarray(chance, dtype=float), c.shape).astype(float)
    if n == 0:
        return ZTestResult(0, 0, float("nan"), float("nan"), float("nan"), 1.0, 1.0, alternative)
    if np.any((p0 <= 0) | (p0 >= 1)):
        raise ValueError(f"chance levels must be in (0, 1), got {sorted(set(p0.tolist()))}")
    x = int(c.sum())
    mean, var = float(p0.sum()), float((p0 * (1 - p0)).sum())
    z = (x - mean) / math.sqrt(var)
    p_g, p_l = _norm_sf(z), _norm_cdf(z)
    p = {"greater": p_g, "less": p_l, "two-sided": min(1.0, 2 * min(p_g, p_l))}.get(alternative)
    if p is None:
        raise ValueError(f"unknown alternative {alternative!r}")
    return ZTestResult(n, x, x / n, float(p0.mean()), float(z), float(p),
                       float(min(1.0, 2 * min(p_g, p_l))), alternative)


@dataclass(frozen=True)
class AnovaResult:
    """One-way ANOVA of k groups; ``pvalue_bonferroni`` = min(1, m * pvalue) for m tests."""

    f: float
    pvalue: float
    pvalue_bonferroni: float
    m_tests: int
    df_between: int
    df_within: int
    group_means: list[float]
    group_sizes: list[int]

    def to_dict(self) -> dict:
        return asdict(self)


def one_way_anova(*groups: Sequence[float], m_tests: int = 1) -> AnovaResult:
    """F test of equal means across ``groups`` (each a 1-D sample), Bonferroni-corrected for m tests."""
    from scipy.special import betainc  # scipy.stats is far slower to import

    gs = [np.asarray(g, dtype=float) for g in groups]
    if len(gs) < 2 or any(g.size < 1 for g in gs):
        raise ValueError("one_way_anova needs at least two non-empty groups")
    N, k = sum(g.size for g in gs), len(gs)
    grand = np.concatenate(gs).mean()
    ssb = float(sum(g.size * (g.mean() - grand) ** 2 for g in gs))
    ssw = float(sum(((g - g.mean()) ** 2).sum() for g in gs))
    dfb, dfw = k - 1, N - k
    if dfw <= 0:
        raise ValueError("one_way_anova needs more observations than groups")
    if ssw == 0.0:
        f = float("inf") if ssb > 0 else float("nan")
        p = 0.0 if ssb > 0 else 1.0
    else:
        f = (ssb / dfb) / (ssw / dfw)
        p = float(betainc(dfw / 2.0, dfb / 2.0, dfw / (dfw + dfb * f)))  # F survival function
    return AnovaResult(float(f), p, min(1.0, p * m_tests), int(m_tests), dfb, dfw,
                       [float(g.mean()) for g in gs], [int(g.size) for g in gs])


def bonferroni(pvalues: Sequence[float]) -> list[float]:
    """Bonferroni-corrected p-values min(1, m p) for m = len(pvalues)."""
    m = len(pvalues)
    return [min(1.0, m * float(p)) for p in pvalues]


__all__ = ["WilcoxonResult", "wilcoxon_signed_rank", "ZTestResult", "z_test_answers",
           "AnovaResult", "one_way_anova", "bonferroni", "EXACT_MAX_N"]
