"""Human perception model: visuomotor reaction delay and limited attention.

A human perceives the others' phases ``delay`` seconds late (per human; optionally jittered from
step to step) and may attend to only a subset of the balls at a time. These objects are used by
the simulator (:func:`chronos_py.core.simulation.simulate_group`), the training env and the
synthetic humans alike. Time is counted in steps of ``dt`` seconds; nothing here reads a clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class ReactionDelayParams:
    """Reaction delay of each human: ``mean_s`` (scalar or (n,)), per-step Gaussian ``jitter_s``,
    clipped to [0, ``max_s``] (default: mean + 3 jitter)."""

    mean_s: float | tuple[float, ...] = 0.0
    jitter_s: float = 0.0
    max_s: float | None = None

    def bound_s(self) -> float:
        m = float(np.max(self.mean_s))
        return float(self.max_s) if self.max_s is not None else m + 3.0 * self.jitter_s


@dataclass
class DelaySchedule:
    """Delays in steps, shape (B, n), for every step k: ``schedule(k)``. ``max_steps`` bounds them."""

    base_steps: np.ndarray  # (B, n) float, mean delay in steps
    jitter_steps: float
    max_steps: int
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))

    def __call__(self, k: int) -> np.ndarray:
        d = self.base_steps
        if self.jitter_steps > 0:
            d = d + self.jitter_steps * self.rng.standard_normal(d.shape)
        return np.clip(np.rint(d), 0, self.max_steps).astype(np.int64)


def delay_schedule(params: ReactionDelayParams, batch: int, n: int, dt: float,
                   rng: np.random.Generator | None = None) -> DelaySchedule:
    """Per-human delays for ``batch`` groups of ``n`` humans, in steps of ``dt``."""
    mean = np.broadcast_to(np.asarray(params.mean_s, dtype=float), (n,))
    if np.any(mean < 0) or params.jitter_s < 0:
        raise ValueError("reaction delays and their jitter must be >= 0")
    base = np.broadcast_to(mean / dt, (batch, n)).astype(float)
    return DelaySchedule(base, params.jitter_s / dt, int(np.ceil(params.bound_s() / dt)),
                         rng if rng is not None else np.random.default_rng(0))


def random_delay_schedule(batch: int, n: int, dt: float, low_s: float, high_s: float,
                          rng: np.random.Generator, jitter_s: float = 0.0) -> DelaySchedule:
    """Delays drawn once per human and group from U[low_s, high_s] (domain randomization)."""
    base = rng.uniform(low_s, high_s, size=(batch, n)) / dt
    max_steps = int(np.ceil((high_s + 3 * jitter_s) / dt))
    return DelaySchedule(base, jitter_s / dt, max_steps, rng)


class DelayLine:
    """A ring buffer of the last ``capacity`` samples of a vector (n,), for streaming use.

    ``push(x)`` stores the newest sample; ``read(delay_steps)`` returns, per component, the
    sample ``delay_steps`` pushes ago (0 = newest; clipped to what is stored).
    """

    def __init__(self, n: int, capacity: int, initial: np.ndarray | float = 0.0):
        if capacity < 1:
            raise ValueError("capacity must be >= 1")
        self._buf = np.empty((capacity, n))
        self._buf[:] = initial
        self._head = 0
        self._count = 0
        self.capacity = capacity

    def push(self, x: np.ndarray) -> None:
        self._head = (self._head + 1) % self.capacity
        self._buf[self._head] = x
        self._count = min(self._count + 1, self.capacity)

    def read(self, delay_steps: np.ndarray | int) -> np.ndarray:
        n = self._buf.shape[1]
        d = np.broadcast_to(np.asarray(delay_steps, dtype=np.int64), (n,))
        d = np.clip(d, 0, max(self._count - 1, 0))
        return self._buf[(self._head - d) % self.capacity, np.arange(n)]


@dataclass
class LimitedAttention:
    """Each human attends to at most ``n_attended`` of its neighbours, re-chosen every
    ``switch_every_steps`` steps (uniformly at random, seeded). ``mask(k, A)`` -> (B, n, n) 0/1."""

    n_attended: int
    switch_every_steps: int
    batch: int
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    _mask: np.ndarray | None = None

    def __call__(self, k: int, A: np.ndarray) -> np.ndarray:
        if self._mask is None or k % self.switch_every_steps == 0:
            n = A.shape[0]
            scores = self.rng.random((self.batch, n, n)) + (A[None] == 0) * 2.0  # non-edges last
            order = np.argsort(scores, axis=-1)
            m = np.zeros((self.batch, n, n))
            np.put_along_axis(m, order[..., : self.n_attended], 1.0, axis=-1)
            self._mask = m * (A[None] > 0)
        return self._mask
