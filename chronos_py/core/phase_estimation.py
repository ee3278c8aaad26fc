"""Online phase and amplitude estimation (paper Algorithm 1), the offline Hilbert phase, and the
avatar's phase -> position map.

Algorithm 1 runs one sample at a time, vectorized over P participants, with its state explicit
(:class:`PhaseEstimatorState`). Velocity is the finite difference of position. Amplitudes start at
1 and are floored (``amplitude_floor``, 0.2 in the original, in position units) to avoid dividing
by ~0. The signal must oscillate around 0: optional *centring* subtracts an exponential moving
average of the position with time constant ``centre_time_constant_s`` (None = the positions are
already centred, as screen coordinates of a ball are). Phase convention: ``atan2(-v_norm,
p_norm)``, which agrees with the Hilbert phase of ``p`` (cos -> 0 at the right extreme).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .angles import wrap


@dataclass(frozen=True)
class PhaseEstimatorParams:
    amplitude_floor: float = 0.2
    centre_time_constant_s: float | None = None
    initial_amplitude: float = 1.0


@dataclass(frozen=True)
class PhaseEstimatorState:
    """State for P participants; every array has shape (P,)."""

    p_prev: np.ndarray
    v_prev: np.ndarray
    amp_p_pos: np.ndarray
    amp_p_neg: np.ndarray
    amp_v_pos: np.ndarray
    amp_v_neg: np.ndarray
    centre: np.ndarray
    theta: np.ndarray
    n_samples: np.ndarray  # int, samples seen per participant


def init_state(n: int, params: PhaseEstimatorParams = PhaseEstimatorParams()) -> PhaseEstimatorState:
    a = np.full(n, float(params.initial_amplitude))
    z = np.zeros(n)
    return PhaseEstimatorState(z.copy(), z.copy(), a.copy(), a.copy(), a.copy(), a.copy(),
                               z.copy(), z.copy(), np.zeros(n, dtype=np.int64))


def estimator_step(state: PhaseEstimatorState, position: np.ndarray, dt: float,
                   params: PhaseEstimatorParams = PhaseEstimatorParams(),
                   active: np.ndarray | None = None) -> PhaseEstimatorState:
    """Feed one position sample per participant (P,) taken ``dt`` s after the previous one.

    ``active`` (P,) bool: participants without a new sample keep their state. Non-finite
    positions are treated as missing. Returns the new state; ``state.theta`` is the phase (rad).
    """
    p_raw = np.asarray(position, dtype=float)
    ok = np.isfinite(p_raw) if active is None else (np.asarray(active, bool) & np.isfinite(p_raw))
    p_raw = np.where(ok, p_raw, 0.0)
    first = state.n_samples == 0

    if params.centre_time_constant_s:
        alpha = min(1.0, dt / params.centre_time_constant_s)
        centre = np.where(first, p_raw, state.centre + alpha * (p_raw - state.centre))
    else:
        centre = state.centre
    p = p_raw - centre
    v = np.where(first, 0.0, (p - state.p_prev) / dt)
    p_prev, v_prev = np.where(first, p, state.p_prev), np.where(first, v, state.v_prev)

    floor = params.amplitude_floor
    amp_v_pos = np.where((p_prev < 0) & (p >= 0), np.maximum(np.abs(v), floor), state.amp_v_pos)
    amp_v_neg = np.where((p_prev >= 0) & (p < 0), np.maximum(np.abs(v), floor), state.amp_v_neg)
    amp_p_pos = np.where((v_prev >= 0) & (v < 0), np.maximum(np.abs(p), floor), state.amp_p_pos)
    amp_p_neg = np.where((v_prev < 0) & (v >= 0), np.maximum(np.abs(p), floor), state.amp_p_neg)

    p_norm = np.where(p >= 0, p / amp_p_pos, p / amp_p_neg)
    v_norm = np.where(v >= 0, v / amp_v_pos, v / amp_v_neg)
    theta = wrap(np.arctan2(-v_norm, p_norm))

    new = PhaseEstimatorState(p, v, amp_p_pos, amp_p_neg, amp_v_pos, amp_v_neg, centre, theta,
                              state.n_samples + 1)
    if np.all(ok):
        return new
    # Keep the old state where no valid sample arrived.
    return PhaseEstimatorState(*(np.where(ok, getattr(new, f), getattr(state, f))
                                 for f in PhaseEstimatorState.__dataclass_fields__))


def estimate_phases(positions: np.ndarray, dt: float,
                    params: PhaseEstimatorParams = PhaseEstimatorParams()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run Algorithm 1 over a whole signal ``positions`` (T, P).

    Returns (theta (T, P), A^{p>0} (T, P), A^{p<0} (T, P)).
    """
    positions = np.asarray(positions, dtype=float)
    if positions.ndim == 1:
        positions = positions[:, None]
    T, P = positions.shape
    state = init_state(P, params)
    theta = np.empty((T, P))
    a_pos = np.empty((T, P))
    a_neg = np.empty((T, P))
    for t in range(T):
        state = estimator_step(state, positions[t], dt, params)
        theta[t], a_pos[t], a_neg[t] = state.theta, state.amp_p_pos, state.amp_p_neg
    return theta, a_pos, a_neg


def hilbert_phase(positions: np.ndarray, axis: int = 0, centre: bool = True) -> np.ndarray:
    """Offline phase (rad, (-pi, pi]) from the analytic signal (FFT Hilbert transform) along ``axis``."""
    x = np.asarray(positions, dtype=float)
    if centre:
        x = x - x.mean(axis=axis, keepdims=True)
    N = x.shape[axis]
    X = np.fft.fft(x, axis=axis)
    h = np.zeros(N)
    if N % 2 == 0:
        h[0] = h[N // 2] = 1.0
        h[1:N // 2] = 2.0
    else:
        h[0] = 1.0
        h[1:(N + 1) // 2] = 2.0
    shape = [1] * x.ndim
    shape[axis] = N
    analytic = np.fft.ifft(X * h.reshape(shape), axis=axis)
    return wrap(np.angle(analytic))


def averaged_amplitudes(amp_p_pos: np.ndarray, amp_p_neg: np.ndarray,
                        mask: np.ndarray | None = None) -> tuple[float, float]:
    """Mean over (masked) participants of A^{p>0} and A^{p<0}: the avatar's half-cycle amplitudes."""
    a_pos, a_neg = np.asarray(amp_p_pos, float), np.asarray(amp_p_neg, float)
    if mask is not None:
        m = np.asarray(mask, bool)
        if not m.any():
            return 1.0, 1.0
        a_pos, a_neg = a_pos[m], a_neg[m]
    return float(a_pos.mean()), float(a_neg.mean())


def phase_to_position(theta: np.ndarray, amp_pos: np.ndarray | float, amp_neg: np.ndarray | float,
                      limit: float | None = None) -> np.ndarray:
    """Avatar position p = A cos(theta), A = A^{p>0} for theta in [-pi/2, pi/2], else A^{p<0}.

    ``limit`` clips the result to [-limit, limit] (the screen range).
    """
    theta = wrap(theta)
    amp = np.where(np.abs(theta) <= np.pi / 2, amp_pos, amp_neg)
    p = amp * np.cos(theta)
    return np.clip(p, -limit, limit) if limit is not None else p


__all__ = [
    "PhaseEstimatorParams", "PhaseEstimatorState", "init_state", "estimator_step",
    "estimate_phases", "hilbert_phase", "averaged_amplitudes", "phase_to_position", "replace",
]
