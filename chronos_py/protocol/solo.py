"""Natural frequencies from Solo trials, and the CA-RC / CA-RF choice of the replaced participant.

Pure numpy (no I/O): phases and times are passed in.
"""

from __future__ import annotations

import numpy as np

from chronos_py.core.angles import wrap


def mean_frequency(theta: np.ndarray, t_ns: np.ndarray) -> np.ndarray:
    """Mean angular frequency (rad/s) of each column of ``theta``.

    theta: (T, n) wrapped phases (rad) sampled at times ``t_ns`` (T,) integer ns, increasing.
    The phase is unwrapped step by step (``wrap(diff)``, so steps must be < pi, true at 40 Hz for
    |omega| < 125 rad/s) and the slope fitted by least squares. NaN samples are skipped per
    column; a column with fewer than 3 finite samples gives NaN. Returns (n,).
    """
    theta = np.asarray(theta, dtype=float)
    if theta.ndim == 1:
        theta = theta[:, None]
    t = (np.asarray(t_ns, dtype=np.int64) - int(np.asarray(t_ns)[0])) / 1e9 if len(t_ns) else np.zeros(0)
    out = np.full(theta.shape[1], np.nan)
    for j in range(theta.shape[1]):
        ok = np.isfinite(theta[:, j])
        if ok.sum() < 3:
            continue
        th, tt = theta[ok, j], t[ok]
        unwrapped = th[0] + np.concatenate([[0.0], np.cumsum(wrap(np.diff(th)))])
        tc = tt - tt.mean()
        denom = float((tc * tc).sum())
        if denom <= 0:
            continue
        out[j] = float((tc * (unwrapped - unwrapped.mean())).sum() / denom)
    return out


def choose_replaced(frequencies: dict[int, float], rule: str) -> tuple[int, float]:
    """The participant whose frequency is ``closest`` to / ``farthest`` from the group mean.

    frequencies: participant id -> rad/s (finite values only are used). Ties go to the smaller id.
    Returns (participant id, group mean rad/s). ValueError if no finite frequency.
    """
    finite = {p: float(w) for p, w in frequencies.items() if np.isfinite(w)}
    if not finite:
        raise ValueError("no finite Solo frequency to choose from")
    mean = float(np.mean(list(finite.values())))
    dist = sorted(((abs(w - mean), p) for p, w in finite.items()))
    if rule == "closest":
        return dist[0][1], mean
    if rule == "farthest":
        far = max(d for d, _ in dist)
        return min(p for d, p in dist if d == far), mean
    raise ValueError(f"unknown replacement rule {rule!r} (closest, farthest)")
