"""Estimating the coupling strength c of a group from recorded phases (docs/model.md §10).

The paper estimates c "following the methodology in calabrese2021spontaneous" without describing
it. This module is a documented stand-in, not that method: a least-squares fit of the Kuramoto
model to the measured phase increments, with one natural frequency (intercept) per participant
shared across all the trials in which they appear, and a single c for the group.

Model (per human i, per window of L samples starting at sample t)::

    theta_i(t + L) - theta_i(t) = omega_i * L dt + c * dt * sum_{s=t}^{t+L-1} sum_j G_ij sin(theta_j(s) - theta_i(s)) + e

with ``G = coupling_matrix(A, 1, normalization)`` (the per-edge gain for c = 1, so c is on the same
scale as the simulation's) and the phases unwrapped in time. Increments over windows, rather than
sample-to-sample velocities, average out the phase-estimation noise; the windows do not overlap.
With a perception lag tau (people see the balls late), the neighbours' phases enter at
t - tau: sin(theta_j(s - tau) - theta_i(s)); :func:`estimate_coupling_and_lag` scans tau and keeps
the best fit (ignoring a real lag biases c low by about cos(omega tau)).
Solo trials (no edges) contribute only to the intercepts, which is what makes c identifiable when
the group locks (the coupling term is then nearly constant per participant and would otherwise be
confounded with omega_i). The avatar's phase enters as a neighbour j, but the avatar is not fitted.

The residuals also give the per-step frequency jitter of a Gaussian-frequency model: with
omega_i(k) = omega_i + sigma * N(0, 1) drawn each Euler step of ``sim_dt`` seconds, the increment
over a window of duration D has variance sigma^2 * sim_dt * D, plus the phase-measurement error
(which does not grow with D). So sigma^2 = (v(D2) - v(D1)) / ((D2 - D1) sim_dt), with v the robust
(1.4826 * MAD)^2 variance of the residuals at two window lengths (``jitter_windows_s``). Measured
on simulated data: exact on true phases; about +30 % on Hilbert phases of noisy positions; useless
(x5) on Algorithm-1 phases, whose errors are correlated over cycles - hence the analysis fits on
Hilbert phases by default.

Shapes: ``theta`` (T, n) per segment, time on axis 0; ``G`` (n, n); rad, s, rad/s.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class CouplingSegment:
    """One stretch of recorded phases with the interaction it ran under.

    ``theta`` (T, n) phases (rad, any wrapping), sampled every ``dt`` s; ``gains`` (n, n) per-edge
    gains for c = 1 (``G[i, j] > 0``: j influences i); ``node_ids`` (n,) labels shared across
    segments (the same participant id -> the same intercept omega_i); ``fit`` (n,) bool: the nodes
    whose dynamics are fitted (the humans; not the avatar, nor a replaced participant).
    """

    theta: np.ndarray
    gains: np.ndarray
    node_ids: Sequence[str]
    fit: np.ndarray
    dt: float
    label: str = ""


@dataclass
class CouplingEstimate:
    """Result of :func:`estimate_coupling`. ``omega`` maps node id -> natural frequency (rad/s)."""

    c: float
    c_stderr: float
    omega: dict[str, float]
    jitter_std: float  # sigma of per-step Gaussian frequencies at ``sim_dt`` (rad/s)
    sim_dt: float
    window_s: float
    n_windows: int
    r_squared: float
    identifiable: bool
    method: str = ("least squares of windowed phase increments on sum_j G_ij sin(theta_j - theta_i) "
                   "with per-participant intercepts (stand-in for calabrese2021spontaneous)")
    notes: list[str] = field(default_factory=list)
    lag_s: float = 0.0  # perception lag the fit assumed (s)
    residual_ms: float = float("nan")  # mean squared residual of the increments (rad^2)

    def to_dict(self) -> dict:
        return asdict(self)


def _design(seg: CouplingSegment, L: int, lag: int = 0) -> tuple[np.ndarray, np.ndarray, list[str]]:
    th = np.unwrap(np.asarray(seg.theta, dtype=float), axis=0)
    T, n = th.shape
    G = np.asarray(seg.gains, dtype=float)
    if G.shape != (n, n):
        raise ValueError(f"segment {seg.label!r}: gains {G.shape} do not match {n} nodes")
    if not np.all(np.isfinite(th)):
        raise ValueError(f"segment {seg.label!r}: non-finite phases")
    lag = int(lag)
    if lag < 0:
        raise ValueError(f"coupling lag must be >= 0 samples, got {lag}")
    cur, past = th[lag:], th[:T - lag]  # human i at t, what it sees of j at t - lag
    n_win = (cur.shape[0] - 1) // L
    if n_win < 1:
        return np.zeros((0,)), np.zeros((0,)), []
    th = cur
    # coupling_i(t) = sum_j G_ij sin(past_j - cur_i) = cos(cur_i) (G sin past)_i - sin(cur_i) (G cos past)_i
    coup = np.cos(cur) * (np.sin(past) @ G.T) - np.sin(cur) * (np.cos(past) @ G.T)  # (T - lag, n)
    starts = np.arange(n_win) * L
    cs = np.concatenate([np.zeros((1, n)), np.cumsum(coup, axis=0)], axis=0)
    integ = (cs[starts + L] - cs[starts]) * seg.dt  # (n_win, n)
    incr = th[starts + L] - th[starts]  # (n_win, n)
    fit = np.asarray(seg.fit, dtype=bool)
    ids = [str(seg.node_ids[i]) for i in range(n) if fit[i]]
    return incr[:, fit], integ[:, fit], ids


def _robust_var(r: np.ndarray) -> float:
    if r.size == 0:
        return float("nan")
    return float((1.4826 * np.median(np.abs(r - np.median(r)))) ** 2)


def _residuals(segments: Sequence[CouplingSegment], window_s: float, c: float,
               omega: dict[str, float], lag_s: float = 0.0) -> np.ndarray:
    out = []
    for seg in segments:
        L = max(1, int(round(window_s / seg.dt)))
        y, x, ids = _design(seg, L, int(round(lag_s / seg.dt)))
        if not ids or y.size == 0:
            continue
        pred = np.array([omega[i] for i in ids])[None, :] * (L * seg.dt) + c * x
        out.append((y - pred).ravel())
    return np.concatenate(out) if out else np.zeros(0)


def estimate_jitter(segments: Sequence[CouplingSegment], c: float, omega: dict[str, float],
                    sim_dt: float = 0.01, windows_s: tuple[float, float] = (1.0, 4.0),
                    lag_s: float = 0.0) -> float:
    """Per-step Gaussian frequency jitter sigma (rad/s at steps of ``sim_dt``), see the module doc."""
    d1, d2 = float(windows_s[0]), float(windows_s[1])
    if not d2 > d1 > 0:
        raise ValueError(f"jitter windows must satisfy 0 < D1 < D2, got {windows_s}")
    v1 = _robust_var(_residuals(segments, d1, c, omega, lag_s))
    v2 = _robust_var(_residuals(segments, d2, c, omega, lag_s))
    if not (np.isfinite(v1) and np.isfinite(v2)):
        return float("nan")
    return float(np.sqrt(max(v2 - v1, 0.0) / ((d2 - d1) * sim_dt)))


def estimate_coupling(segments: Sequence[CouplingSegment], window_s: float = 0.5,
                      sim_dt: float = 0.01,
                      jitter_windows_s: tuple[float, float] = (1.0, 4.0),
                      lag_s: float = 0.0) -> CouplingEstimate:
    """Fit c and one omega_i per participant to all ``segments`` (see the module docstring).

    ``lag_s``: the humans are modelled as seeing the others ``lag_s`` seconds late
    (sin(theta_j(t - lag) - theta_i(t))); see :func:`estimate_coupling_and_lag`.
    """
    if not segments:
        raise ValueError("estimate_coupling needs at least one segment")
    rows_y, rows_x, rows_id, Ls = [], [], [], []
    for seg in segments:
        L = max(1, int(round(window_s / seg.dt)))
        y, x, ids = _design(seg, L, int(round(lag_s / seg.dt)))
        if not ids or y.size == 0:
            continue
        n_win = y.shape[0]
        rows_y.append(y.T.reshape(-1))
        rows_x.append(x.T.reshape(-1))
        rows_id.extend([i for i in ids for _ in range(n_win)])
        Ls.append(np.full(y.size, L * seg.dt))
    if not rows_y:
        raise ValueError("no segment is long enough for one window of "
                         f"{window_s} s")
    y = np.concatenate(rows_y)
    xc = np.concatenate(rows_x)
    span = np.concatenate(Ls)  # window duration (s) per row
    names = sorted(set(rows_id))
    col = {name: k for k, name in enumerate(names)}
    X = np.zeros((y.size, len(names) + 1))
    X[np.arange(y.size), [col[i] for i in rows_id]] = span
    X[:, -1] = xc
    notes: list[str] = []
    identifiable = bool(np.ptp(xc) > 0 or np.any(xc != 0))
    if not identifiable:
        notes.append("no coupling signal (no edges in any segment): c is not identifiable")
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    resid = y - X @ beta
    dof = max(1, y.size - X.shape[1])
    s2 = float(resid @ resid) / dof
    try:
        cov = s2 * np.linalg.inv(X.T @ X)
        c_se = float(np.sqrt(max(cov[-1, -1], 0.0)))
    except np.linalg.LinAlgError:
        c_se = float("inf")
        identifiable = False
        notes.append("design matrix is singular: c is not identifiable")
    ss_tot = float(((y - y.mean()) ** 2).sum())
    r2 = 1.0 - float(resid @ resid) / ss_tot if ss_tot > 0 else float("nan")
    omega = {name: float(beta[col[name]]) for name in names}
    c_hat = float(beta[-1]) if identifiable else 0.0
    try:
        jitter = estimate_jitter(segments, c_hat, omega, sim_dt, jitter_windows_s, lag_s)
    except ValueError as exc:
        jitter = float("nan")
        notes.append(f"jitter not estimated: {exc}")
    if not np.isfinite(jitter):
        notes.append("segments too short for the jitter windows: jitter not estimated")
    return CouplingEstimate(c=float(beta[-1]) if identifiable else float("nan"), c_stderr=c_se,
                            omega=omega,
                            jitter_std=jitter, sim_dt=sim_dt, window_s=float(window_s),
                            n_windows=int(y.size), r_squared=r2, identifiable=identifiable,
                            notes=notes, lag_s=float(lag_s), residual_ms=float(resid @ resid) / y.size)


def estimate_coupling_and_lag(segments: Sequence[CouplingSegment], lags_s: Sequence[float],
                              **kwargs) -> tuple[CouplingEstimate, dict[float, tuple[float, float]]]:
    """Fit at every perception lag of ``lags_s`` and keep the one with the smallest mean squared
    residual (people see the balls with a visuomotor delay; fitting without it biases c low by
    about cos(omega tau)). Returns (best estimate, {lag: (c, residual mean square)})."""
    scan: dict[float, tuple[float, float]] = {}
    best = None
    for lag in lags_s:
        est = estimate_coupling(segments, lag_s=float(lag), **kwargs)
        scan[float(lag)] = (est.c, est.residual_ms)
        if est.identifiable and (best is None or est.residual_ms < best.residual_ms):
            best = est
    if best is None:
        best = estimate_coupling(segments, lag_s=float(lags_s[0]), **kwargs)
    return best, scan


__all__ = ["CouplingSegment", "CouplingEstimate", "estimate_coupling", "estimate_jitter",
           "estimate_coupling_and_lag"]


def cycle_durations(x: np.ndarray, dt: float) -> np.ndarray:
    """Durations (s) between successive upward zero crossings of a position signal ``x`` (T,),
    centred on its mean, crossing times interpolated linearly between samples."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if x.size < 3:
        return np.zeros(0)
    x = x - x.mean()
    k = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    if k.size < 2:
        return np.zeros(0)
    t = (k + (-x[k]) / (x[k + 1] - x[k])) * dt
    return np.diff(t)


def jitter_from_cycles(signals: Sequence[tuple[np.ndarray, float]], sim_dt: float = 0.01,
                       min_cycles: int = 10) -> tuple[float, int]:
    """Per-step frequency jitter sigma (rad/s at steps of ``sim_dt``) from the variability of cycle
    durations of uncoupled (Solo) movement, independently of any phase estimator.

    ``signals``: (x (T,), dt) per participant (all that participant's Solo samples may be passed as
    separate signals of the same participant: pass one list per participant, see below). With
    omega(k) = omega + sigma N(0, 1) per Euler step, a cycle of mean duration Tbar has duration
    variance sigma^2 sim_dt Tbar / omegabar^2, so sigma^2 = omegabar^2 Var(T) / (sim_dt Tbar),
    pooled over the signals (weighted by their number of cycles). Returns (sigma, cycles used);
    NaN if fewer than ``min_cycles`` cycles.
    """
    num, cycles = 0.0, 0
    for x, dt in signals:
        T = cycle_durations(x, dt)
        T = T[T > 0]
        if T.size < 2:
            continue
        tbar = float(T.mean())
        w = 2 * np.pi / tbar
        num += (T.size - 1) * w * w * float(T.var(ddof=1)) / (sim_dt * tbar)
        cycles += T.size - 1
    if cycles < min_cycles:
        return float("nan"), cycles
    return float(np.sqrt(num / cycles)), cycles


__all__ += ["cycle_durations", "jitter_from_cycles"]
