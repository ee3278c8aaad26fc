"""Kuramoto network, forward Euler, batched over B simulations.

Model (paper eq. (1) with the spurious ``theta_i +`` dropped, docs/model.md §1)::

    dtheta_i/dt = omega_i + sum_j K_ij sin(theta_j - theta_i)

with ``K = gain * A`` (``A[i, j] = 1``: j influences i). The gain follows one of three
normalizations (docs/model.md §1): ``none`` (c on every edge, eq. (1)), ``group_size`` (c / N on
every edge, N the number of humans, as the authors' literature simulations), ``degree``
(c / in-degree of i, as the deployed avatar).

Shapes: ``theta`` and ``omega`` are (B, n); ``K`` is (n, n) or (B, n, n).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np

from .angles import wrap

Normalization = Literal["none", "group_size", "degree"]
NORMALIZATIONS: tuple[str, ...] = ("none", "group_size", "degree")


def coupling_matrix(A: np.ndarray, c: float, normalization: Normalization = "none",
                    group_size: int | None = None) -> np.ndarray:
    """Per-edge gains ``K`` (n, n) from adjacency ``A`` and coupling ``c``.

    ``group_size`` is N for ``normalization="group_size"`` (default: n, the number of nodes).
    """
    A = np.asarray(A, dtype=float)
    if normalization == "none":
        return c * A
    if normalization == "group_size":
        N = A.shape[-1] if group_size is None else group_size
        if N <= 0:
            raise ValueError("group_size must be positive")
        return (c / N) * A
    if normalization == "degree":
        deg = A.sum(axis=-1, keepdims=True)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(deg > 0, c * A / np.where(deg > 0, deg, 1.0), 0.0)
    raise ValueError(f"unknown coupling normalization {normalization!r} (none, group_size, degree)")


# numpy evaluates float32 sin/cos with SIMD, float64 without (docs/performance.md); their error (~1e-7)
# is far below the model's frequency noise. Phases themselves stay float64.
TRIG_DTYPE = np.float32


def _sincos(theta: np.ndarray, exact: bool) -> tuple[np.ndarray, np.ndarray]:
    t = theta if exact else theta.astype(TRIG_DTYPE)
    return np.sin(t), np.cos(t)


def coupling_term(theta: np.ndarray, K: np.ndarray, exact: bool = False) -> np.ndarray:
    """``sum_j K_ij sin(theta_j - theta_i)`` for theta (B, n); returns (B, n) float64.

    Uses sin(a - b) = sin a cos b - cos a sin b so the cost is two matrix products. ``exact``
    evaluates the trigonometry in float64 (default: float32, see ``TRIG_DTYPE``).
    """
    s, co = _sincos(theta, exact)
    K = K.astype(s.dtype, copy=False)
    if K.ndim == 2:
        ks, kc = s @ K.T, co @ K.T
    else:
        ks = np.einsum("bij,bj->bi", K, s)
        kc = np.einsum("bij,bj->bi", K, co)
    return (co * ks - s * kc).astype(np.float64)


def delayed_coupling_term(theta: np.ndarray, theta_seen: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Coupling where node i sees ``theta_seen[i]`` (B, n) instead of the current phases.

    ``theta_seen`` has shape (n, B, n): row i is what node i perceives of everybody (e.g. the
    phases some steps ago for a human with a reaction delay). ``K`` is (n, n) or (B, n, n).
    Returns (B, n).
    """
    s, co = _sincos(theta, False)
    ss, cs = _sincos(theta_seen, False)
    K = K.astype(s.dtype, copy=False)
    spec = "ibj,ij->bi" if K.ndim == 2 else "ibj,bij->bi"
    ks = np.einsum(spec, ss, K)
    kc = np.einsum(spec, cs, K)
    return (co * ks - s * kc).astype(np.float64)


def kuramoto_rhs(theta: np.ndarray, omega: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Right-hand side dtheta/dt (rad/s), shape (B, n)."""
    return omega + coupling_term(theta, K)


def rewrap(theta: np.ndarray) -> np.ndarray:
    """Wrap to (-pi, pi] phases that moved by less than 2 pi from a wrapped value (one Euler step).

    Two comparisons instead of a modulo; falls back to :func:`wrap` for larger excursions.
    """
    x = np.where(theta > np.pi, theta - 2 * np.pi, theta)
    x = np.where(x <= -np.pi, x + 2 * np.pi, x)
    if x.size and (x.max() > np.pi or x.min() <= -np.pi):
        return wrap(x)
    return x


def euler_step(theta: np.ndarray, omega: np.ndarray, K: np.ndarray, dt: float) -> np.ndarray:
    """One forward-Euler step; returns wrapped phases (B, n)."""
    return rewrap(theta + dt * kuramoto_rhs(theta, omega, K))


class FrequencySource(Protocol):
    def __call__(self, k: int) -> np.ndarray:  # (B, n_humans)
        ...


@dataclass
class GaussianFrequencies:
    """Natural frequencies ``omega_i(k) = mean_i + std_i * N(0, 1)`` drawn afresh each step.

    ``mean`` is (B, n) (one row per simulation, e.g. drawn uniformly per simulation) or (n,).
    ``std`` is a scalar or (n,); ``std = 0`` gives constant frequencies. Seeded by ``rng``.
    """

    mean: np.ndarray
    std: float | np.ndarray = 0.0
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))

    def __post_init__(self) -> None:
        self.mean = np.atleast_2d(np.asarray(self.mean, dtype=float))
        self.std = np.asarray(self.std, dtype=float)
        if np.any(self.std < 0):
            raise ValueError("frequency standard deviation must be >= 0")

    def __call__(self, k: int) -> np.ndarray:
        if not np.any(self.std):
            return self.mean
        return self.mean + self.std * self.rng.standard_normal(self.mean.shape)


def uniform_frequencies(rng: np.random.Generator, batch: int, n: int, low: float,
                        high: float) -> np.ndarray:
    """Natural frequencies drawn once per simulation, U[low, high], shape (batch, n)."""
    return rng.uniform(low, high, size=(batch, n))
