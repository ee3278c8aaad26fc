"""Batched runs of one participant profile under many avatar conditions (one simulate_group call).

A *condition* is an avatar (a CA, the naive avatar) or a sweep of fixed frequencies; each has
``n_variants`` (1, or the number of swept frequencies) x ``reps`` rows in the batch. All rows of
repetition r share their mean frequencies and their per-step noise, and so does repetition r of
the no-avatar baseline (common random numbers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from chronos_py.core.order import group_sync_index
from chronos_py.core.simulation import simulate_group
from chronos_py.profiles import Profile

from .common import DT, Avatar, MultiController, RowFixedController, SharedNoiseFrequencies, progress_bar


@dataclass
class Condition:
    label: str
    kind: str  # ca | naive | fixed
    avatar: Avatar | None = None
    omegas: np.ndarray | None = None  # fixed: the swept frequencies (rad/s)

    @property
    def n_variants(self) -> int:
        return 1 if self.omegas is None else len(self.omegas)


def ca_conditions(avatars: list[Avatar]) -> list[Condition]:
    return [Condition(a.label, a.kind, avatar=a) for a in avatars]


def fixed_condition(omegas, label: str = "fixed") -> Condition:
    return Condition(label, "fixed", omegas=np.asarray(omegas, float))


@dataclass
class ConditionResult:
    """Per-condition arrays, shaped (n_variants, reps); stored series (S, n_variants, reps[, n])."""

    label: str
    kind: str
    r_net: np.ndarray
    r_tot: np.ndarray
    omegas: np.ndarray | None = None
    theta: np.ndarray | None = None
    omega_a: np.ndarray | None = None
    rho_net: np.ndarray | None = None
    rho_tot: np.ndarray | None = None


@dataclass
class GroupRun:
    profile: str
    reps: int
    T: float
    dt: float
    store_dt: float | None
    baseline: ConditionResult
    conditions: dict[str, ConditionResult] = field(default_factory=dict)


def _rho(theta: np.ndarray, dt: float, window_s: float, mask: np.ndarray | None) -> np.ndarray:
    """<rho> over t in [T_w, T] for stored phases (S, B, n) -> (B,)."""
    return group_sync_index(theta, dt, window_s, mask).mean(axis=0)


def run_group(profile: Profile, conditions: list[Condition], reps: int, T: float, seed: int,
              jitter_std: float | None = None, store_every: int | None = None,
              window_s: float | None = None, delay_s: float = 0.0, dt: float = DT,
              c: float | None = None, desc: str = "", progress: bool = True) -> GroupRun:
    """Simulate ``profile`` without avatar and under every condition (avatar connected to all,
    bidirectional, each edge carrying the profile's per-edge gain), ``reps`` repetitions each.

    ``store_every`` (steps) keeps the phases for the group synchronization index with window
    ``window_s``; ``delay_s`` is every human's reaction delay (the avatar sees current phases).
    """
    n_steps = int(round(T / dt))
    n = profile.n_humans
    std = profile.frequency_jitter_std if jitter_std is None else float(jitter_std)
    means = profile.mean_frequencies(np.random.default_rng(seed), reps)  # (reps, n)
    delay_steps = np.full(n, int(round(delay_s / dt))) if delay_s > 0 else None
    store = store_every is not None
    se = int(store_every or 1)

    def noise(rows_rep, bar):
        return SharedNoiseFrequencies(means[rows_rep], std, rows_rep, reps,
                                      np.random.default_rng(seed + 1), bar)

    # --- no avatar
    rep0 = np.arange(reps)
    bar = progress_bar(n_steps, f"{desc} none", progress)
    try:
        res0 = simulate_group(profile.coupling_matrix(avatar=False, c=c),
                              profile.initial_theta(np.random.default_rng(seed + 2), reps),
                              noise(rep0, bar), n_steps, dt, delay_steps=delay_steps, store=store,
                              store_every=se)
    finally:
        bar.close()
    base = ConditionResult("none", "none", res0.mean_r_net[None], res0.mean_r_tot[None])
    if store:
        base.theta = res0.theta[:, None]  # (S, 1, reps, n)
    if store and window_s:
        base.rho_net = _rho(res0.theta, dt * se, window_s, None)[None]
        base.rho_tot = base.rho_net.copy()
    run = GroupRun(profile.name, reps, T, dt, dt * se if store else None, base)
    if not conditions:
        return run

    # --- every avatar condition in one batch
    parts, rows_rep, spans = [], [], []
    start = 0
    for cond in conditions:
        rows = cond.n_variants * reps
        if cond.kind == "fixed":
            ctrl = RowFixedController(np.repeat(cond.omegas, reps))
        else:
            ctrl = cond.avatar.make()
        parts.append((ctrl, rows))
        rows_rep.append(np.tile(rep0, cond.n_variants))
        spans.append(slice(start, start + rows))
        start += rows
    rows_rep = np.concatenate(rows_rep)
    B = start
    K = profile.coupling_matrix(avatar=True, c=c)
    observes = np.r_[np.ones(n, bool), False]
    theta0 = profile.initial_theta(np.random.default_rng(seed + 2), reps, avatar=True)[rows_rep]
    bar = progress_bar(n_steps, f"{desc} avatars (B={B})", progress)
    try:
        res = simulate_group(K, theta0, noise(rows_rep, bar), n_steps, dt, MultiController(parts),
                             avatar_observes=observes, delay_steps=delay_steps, store=store,
                             store_every=se)
    finally:
        bar.close()
    mask_h = np.r_[np.ones(n, bool), False]
    for cond, sl in zip(conditions, spans):
        shape = (cond.n_variants, reps)
        cr = ConditionResult(cond.label, cond.kind, res.mean_r_net[sl].reshape(shape),
                             res.mean_r_tot[sl].reshape(shape), omegas=cond.omegas)
        if store:
            S = res.theta.shape[0]
            cr.theta = res.theta[:, sl].reshape(S, *shape, n + 1)
            cr.omega_a = res.omega_a[:, sl].reshape(S, *shape)
            if window_s and cond.kind != "fixed":
                cr.rho_net = _rho(res.theta[:, sl], dt * se, window_s, mask_h).reshape(shape)
                cr.rho_tot = _rho(res.theta[:, sl], dt * se, window_s, None).reshape(shape)
        run.conditions[cond.label] = cr
    return run


def best_fixed(cr: ConditionResult) -> tuple[int, float]:
    """Index and frequency of the swept fixed frequency with the largest mean <r_net>."""
    i = int(np.argmax(cr.r_net.mean(axis=1)))
    return i, float(cr.omegas[i])


def fixed_rho(run: GroupRun, label: str, index: int, window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """<rho_net>, <rho_tot> (reps,) of variant ``index`` of a fixed sweep (needs stored phases)."""
    cr = run.conditions[label]
    th = cr.theta[:, index]  # (S, reps, n + 1)
    mask_h = np.r_[np.ones(th.shape[-1] - 1, bool), False]
    return (_rho(th, run.store_dt, window_s, mask_h), _rho(th, run.store_dt, window_s, None))


def rho_of(theta: np.ndarray, store_dt: float, window_s: float, has_avatar: bool) -> tuple[float, float]:
    """Mean over repetitions of <rho_net>, <rho_tot> for stored phases (S, reps, n)."""
    mask = np.r_[np.ones(theta.shape[-1] - 1, bool), False] if has_avatar else None
    rn = _rho(theta, store_dt, window_s, mask)
    rt = _rho(theta, store_dt, window_s, None) if has_avatar else rn
    return float(rn.mean()), float(rt.mean())


def mean_std(x: np.ndarray) -> tuple[float, float]:
    x = np.asarray(x, float).ravel()
    return float(x.mean()), float(x.std(ddof=1)) if x.size > 1 else 0.0


def isfinite(x) -> bool:
    return x is not None and math.isfinite(x)


@dataclass(frozen=True)
class EstimatedObservationSpec:
    """The avatars see Algorithm 1's 40 Hz estimates from positions A± cos(theta) + noise.

    ``amp_pos``/``amp_neg``: one value per human (screen units; repeated cyclically if shorter);
    ``motor_noise_std``: position noise std (screen units)."""

    amp_pos: tuple
    amp_neg: tuple
    motor_noise_std: float

    @classmethod
    def from_profile(cls, name: str, motor_noise_std: float | None = None) -> "EstimatedObservationSpec":
        """The amplitudes (and, unless given, the largest motor noise) of a profile's ``humans``."""
        from chronos_py.profiles import load_profile

        humans = load_profile(name).humans
        if not humans:
            raise ValueError(f"profile {name!r} has no per-human traits (amplitudes)")
        noise = max(h.motor_noise_std for h in humans) if motor_noise_std is None else motor_noise_std
        return cls(tuple(h.amplitude_pos for h in humans), tuple(h.amplitude_neg for h in humans), float(noise))

    def wrap(self, ctrl, n: int, rep_of_row: np.ndarray, reps: int, seed: int):
        from chronos_py.core.observation import EstimatedObservation

        ap = np.resize(np.asarray(self.amp_pos, float), n)
        an = np.resize(np.asarray(self.amp_neg, float), n)
        return EstimatedObservation(ctrl, np.tile(ap, (reps, 1)), np.tile(an, (reps, 1)),
                                    np.full(reps, float(self.motor_noise_std)),
                                    np.random.default_rng([seed, 5]), group_of_row=rep_of_row)


def run_group_delays(profile: Profile, conditions: list[Condition], reps: int, T: float, seed: int,
                     taus, jitter_std: float | None = None, dt: float = DT, desc: str = "",
                     progress: bool = True, observation: "EstimatedObservationSpec | None" = None
                     ) -> dict[float, GroupRun]:
    """:func:`run_group` for every reaction delay in ``taus`` (s) at once: one batch without avatar
    and one with every condition, each row with its own delay (the same human delay for everyone
    in a row). Rows of one condition stay together, so each policy runs once per step on all its
    rows. Repetition r sees the same noise in every condition and at every delay, so the results
    equal separate :func:`run_group` calls with ``delay_s = tau``.

    ``observation``: None, the avatars see the humans' true phases; else every observing avatar
    (CA, naive; not the fixed-frequency sweep) sees them as the server would give them
    (:class:`chronos_py.core.observation.EstimatedObservation`), repetition r with the same motor
    noise in every condition."""
    taus = [float(t) for t in taus]
    L = len(taus)
    n_steps = int(round(T / dt))
    n = profile.n_humans
    std = profile.frequency_jitter_std if jitter_std is None else float(jitter_std)
    means = profile.mean_frequencies(np.random.default_rng(seed), reps)
    tau_steps = np.array([int(round(t / dt)) for t in taus])

    def noise(rows_rep, bar):
        return SharedNoiseFrequencies(means[rows_rep], std, rows_rep, reps,
                                      np.random.default_rng(seed + 1), bar)

    # --- no avatar: rows (tau, rep)
    rep0 = np.tile(np.arange(reps), L)
    d0 = np.repeat(tau_steps, reps)[:, None] * np.ones((1, n), np.int64)
    th0 = profile.initial_theta(np.random.default_rng(seed + 2), reps)[rep0]
    bar = progress_bar(n_steps, f"{desc} none", progress)
    try:
        res0 = simulate_group(profile.coupling_matrix(avatar=False), th0, noise(rep0, bar), n_steps, dt,
                              delay_steps=d0 if tau_steps.any() else None)
    finally:
        bar.close()
    runs = {}
    for li, t in enumerate(taus):
        sl = slice(li * reps, (li + 1) * reps)
        base = ConditionResult("none", "none", res0.mean_r_net[sl][None], res0.mean_r_tot[sl][None])
        runs[t] = GroupRun(profile.name, reps, T, dt, None, base)
    # --- avatars: rows (condition, tau, variant, rep)
    parts, reps_idx, delay_rows, spans, start = [], [], [], [], 0
    for cond in conditions:
        rows = L * cond.n_variants * reps
        if cond.kind == "fixed":
            ctrl = RowFixedController(np.tile(np.repeat(cond.omegas, reps), L))
        else:
            ctrl = cond.avatar.make()
        rep_of_row = np.tile(np.arange(reps), L * cond.n_variants)
        if observation is not None and cond.kind != "fixed":
            ctrl = observation.wrap(ctrl, n, rep_of_row, reps, seed)
        parts.append((ctrl, rows))
        reps_idx.append(rep_of_row)
        delay_rows.append(np.repeat(tau_steps, cond.n_variants * reps))
        spans.append(slice(start, start + rows))
        start += rows
    reps_idx = np.concatenate(reps_idx)
    dsteps = np.concatenate(delay_rows)[:, None] * np.ones((1, n), np.int64)
    theta0 = profile.initial_theta(np.random.default_rng(seed + 2), reps, avatar=True)[reps_idx]
    bar = progress_bar(n_steps, f"{desc} avatars (B={start})", progress)
    try:
        res = simulate_group(profile.coupling_matrix(avatar=True), theta0, noise(reps_idx, bar), n_steps,
                             dt, MultiController(parts), avatar_observes=np.r_[np.ones(n, bool), False],
                             delay_steps=dsteps if tau_steps.any() else None)
    finally:
        bar.close()
    for cond, sp in zip(conditions, spans):
        shape = (L, cond.n_variants, reps)
        rn = res.mean_r_net[sp].reshape(shape)
        rt = res.mean_r_tot[sp].reshape(shape)
        for li, t in enumerate(taus):
            runs[t].conditions[cond.label] = ConditionResult(cond.label, cond.kind, rn[li], rt[li],
                                                             omegas=cond.omegas)
    return runs
