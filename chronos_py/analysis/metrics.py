"""Per-trial synchronization metrics: <r_net>, <r_tot>, <rho_net>, <rho_tot>, from three phase sources.

* ``recorded``: the phases the server estimated online (Algorithm 1) and the avatar's own phase;
* ``alg1``: Algorithm 1 re-run offline on the raw hand samples resampled on the tick grid;
* ``hilbert``: the offline Hilbert phase of the same positions (the avatar's shown position too).

The order parameters come from :mod:`chronos_py.core.order`: r_tot over every node of the trial's
network (the avatar included), r_net over its humans. rho uses a window ``window_s`` (T_w, which
the paper never gives, docs/model.md §2); a trial shorter than T_w gets rho = NaN.

The paper's metric per condition (its "experiment results" figure): r_net when an avatar is added
to the group (CA, NA), r_tot otherwise (P - where r_tot = r_net -, CA-RC, CA-RF, in which the
avatar takes a human's place and so is part of the group).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from chronos_py.core.order import humans_mask, rho_net, rho_tot
from chronos_py.core.phase_estimation import hilbert_phase

from .session import TrialData

SOURCES: tuple[str, ...] = ("recorded", "alg1", "hilbert")
METRICS: tuple[str, ...] = ("r_net", "r_tot", "rho_net", "rho_tot")
DEFAULT_WINDOW_S = 5.0

#: The paper's metric for its named conditions; lab-defined conditions follow the same rule.
PAPER_METRIC = {"CA": "r_net", "NA": "r_net", "P": "r_tot", "CA-RC": "r_tot", "CA-RF": "r_tot"}


def paper_metric(trial: TrialData) -> str:
    """``r_net`` if the trial adds an avatar to the group, else ``r_tot``."""
    if trial.condition in PAPER_METRIC:
        return PAPER_METRIC[trial.condition]
    return "r_net" if trial.adds_avatar else "r_tot"


@dataclass(frozen=True)
class TrialMetrics:
    r_net: float
    r_tot: float
    rho_net: float
    rho_tot: float

    def to_dict(self) -> dict:
        return asdict(self)


def order_series(theta: np.ndarray, has_avatar: bool) -> tuple[np.ndarray, np.ndarray]:
    """r_net(t), r_tot(t) (T,) over the nodes whose phase is known at t (NaN = a participant out
    at that tick, as the server leaves out a stale one); NaN where no human is known."""
    theta = np.asarray(theta, dtype=float)
    known = np.isfinite(theta)
    z = np.where(known, np.exp(1j * np.where(known, theta, 0.0)), 0.0)
    h = humans_mask(theta.shape[1], has_avatar)
    n_net = known[:, h].sum(axis=1)
    n_tot = known.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rn = np.where(n_net > 0, np.abs(z[:, h].sum(axis=1)) / np.maximum(n_net, 1), np.nan)
        rt = np.where(n_net > 0, np.abs(z.sum(axis=1)) / np.maximum(n_tot, 1), np.nan)
    return np.clip(rn, 0.0, 1.0), np.clip(rt, 0.0, 1.0)


def order_metrics(theta: np.ndarray, has_avatar: bool, dt: float,
                  window_s: float = DEFAULT_WINDOW_S) -> TrialMetrics:
    """Time averages of r and rho over a trial's phases ``theta`` (T, n), avatar last if any.

    A NaN phase leaves that node out of r at that tick; rho (a windowed index) uses the ticks
    where every phase is known.
    """
    theta = np.asarray(theta, dtype=float)
    r_n, r_t = order_series(theta, has_avatar)
    if not np.isfinite(r_n).any():
        nan = float("nan")
        return TrialMetrics(nan, nan, nan, nan)
    rn, rt = float(np.nanmean(r_n)), float(np.nanmean(r_t))
    th = theta[np.all(np.isfinite(theta), axis=1)]
    W = int(round(window_s / dt))
    if 1 <= W <= th.shape[0]:
        pn = float(rho_net(th, dt, window_s, has_avatar).mean())
        pt = float(rho_tot(th, dt, window_s).mean())
    else:
        pn = pt = float("nan")
    return TrialMetrics(rn, rt, pn, pt)


def trial_phases(trial: TrialData, source: str, mask_stale: bool = True) -> np.ndarray:
    """The (T, n) phases of ``trial`` from ``source`` (recorded | alg1 | hilbert); with
    ``mask_stale`` NaN where the participant had sent nothing for STALE_AFTER_S (``trial.live``)."""
    th = _phases(trial, source)
    if mask_stale and not trial.live.all():
        th = np.where(trial.live, th, np.nan)
    return th


def _phases(trial: TrialData, source: str) -> np.ndarray:
    if source == "recorded":
        return trial.theta
    if source == "alg1":
        return trial.theta_alg1
    if source == "hilbert":
        x = trial.x_raw
        out = np.full(x.shape, np.nan)
        for k in range(x.shape[1]):
            col = x[:, k]
            ok = np.isfinite(col)
            if ok.sum() >= 4:
                # holes (a lost participant) are held at the last value for the transform
                filled = np.interp(np.arange(len(col)), np.flatnonzero(ok), col[ok])
                out[:, k] = hilbert_phase(filled)
                out[~ok, k] = np.nan
        return out
    raise ValueError(f"unknown phase source {source!r} ({', '.join(SOURCES)})")


def trial_metrics(trial: TrialData, window_s: float = DEFAULT_WINDOW_S) -> dict[str, TrialMetrics]:
    """Metrics of one trial from every phase source."""
    return {s: order_metrics(trial_phases(trial, s), trial.has_avatar, trial.dt, window_s)
            for s in SOURCES}


def online_means(trial: TrialData) -> tuple[float, float]:
    """The server's own per-tick r_net, r_tot averaged over the trial (NaN ticks left out)."""
    return float(np.nanmean(trial.online_r_net)), float(np.nanmean(trial.online_r_tot))


__all__ = ["SOURCES", "METRICS", "PAPER_METRIC", "paper_metric", "TrialMetrics", "order_metrics",
           "order_series",
           "trial_phases", "trial_metrics", "online_means", "DEFAULT_WINDOW_S"]
