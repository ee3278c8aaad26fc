"""Theorem 1 of the paper (n = 3: two humans, one avatar, complete graph), with the paper's errata
corrected (docs/model.md §6).

chi = 2 acos((-1 + sqrt 33) / 8), nu = sin chi + sin(chi / 2). If |(w1 - w2) / (2c)| < nu and
w_a = (w1 + w2) / 2, the configuration theta_12 in (-chi, chi), theta_1a = theta_12 / 2 is
phase-locked; it solves 2 sin theta_12 + 2 sin(theta_12 / 2) = (w1 - w2) / c.
Coupling here is c on every edge (normalization ``none``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CHI: float = float(2.0 * np.arccos((-1.0 + np.sqrt(33.0)) / 8.0))
NU: float = float(np.sin(CHI) + np.sin(CHI / 2.0))


def lock_exists(omega1: float, omega2: float, c: float) -> bool:
    """Theorem 1's (strict) existence condition |(w1 - w2) / (2c)| < nu."""
    if c <= 0:
        return False
    return bool(abs((omega1 - omega2) / (2.0 * c)) < NU)


def locked_theta12(omega1: float, omega2: float, c: float, tol: float = 1e-13) -> float:
    """The locked theta_1 - theta_2 (rad) in (-chi, chi), by bisection (the left side is monotone)."""
    if not lock_exists(omega1, omega2, c):
        raise ValueError(
            f"no phase lock: |(omega1 - omega2) / (2c)| = {abs((omega1 - omega2) / (2 * c)):.6g}"
            f" must be < nu = {NU:.6f}")
    target = (omega1 - omega2) / (2.0 * c)
    lo, hi = -CHI, CHI
    f = lambda x: np.sin(x) + np.sin(x / 2.0) - target  # noqa: E731
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if f(mid) > 0:
            hi = mid
        else:
            lo = mid
    return float(0.5 * (lo + hi))


def jacobian(theta12: float, theta1a: float, c: float) -> np.ndarray:
    """Jacobian (2, 2) of (d theta_12/dt, d theta_1a/dt) at (theta_12, theta_1a)."""
    x, y = theta12, theta1a
    return c * np.array([
        [-2 * np.cos(x) - np.cos(x - y), -np.cos(y) + np.cos(x - y)],
        [-np.cos(x) + np.cos(x - y), -2 * np.cos(y) - np.cos(x - y)],
    ])


@dataclass(frozen=True)
class TheoremResult:
    chi: float
    nu: float
    theta12: float | None = None
    theta1a: float | None = None
    eigenvalues: tuple[float, ...] | None = None
    locks: bool | None = None

    def as_dict(self) -> dict:
        d = {"chi": self.chi, "nu": self.nu}
        if self.locks is not None:
            d["locks"] = self.locks
        if self.theta12 is not None:
            d.update(theta12=self.theta12, theta1a=self.theta1a,
                     eigenvalues=list(self.eigenvalues or ()))
        return d


def analyse(omega1: float | None = None, omega2: float | None = None,
            c: float | None = None) -> TheoremResult:
    """chi, nu, and when (omega1, omega2, c) are given the locked state and its stability."""
    if omega1 is None or omega2 is None or c is None:
        return TheoremResult(CHI, NU)
    if not lock_exists(omega1, omega2, c):
        return TheoremResult(CHI, NU, locks=False)
    t12 = locked_theta12(omega1, omega2, c)
    ev = np.linalg.eigvals(jacobian(t12, t12 / 2.0, c))
    ev = tuple(float(v) for v in np.sort(ev.real))
    return TheoremResult(CHI, NU, t12, t12 / 2.0, ev, locks=bool(max(ev) < 0))
